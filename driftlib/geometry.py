"""Tip angle from two markers: the paper's Eq. 1.

The camera sees two markers on the finger tip. The vector ``a`` from the
first marker to the second rotates with the tip; ``b`` is the same vector
in the rest pose. The bending angle is the angle between them::

    theta = arccos( a . b / (|a| |b|) )                       (Eq. 1)

Example
-------
>>> import numpy as np
>>> round(float(tip_angle_deg(np.array([[0.0, 0.0]]), np.array([[0.0, 10.0]]),
...                           rest_vector_px=(10.0, 0.0))[0]), 6)
90.0
"""
from __future__ import annotations

import numpy as np

__all__ = ["tip_angle_deg", "marker_positions_px"]


def tip_angle_deg(marker_a_px: np.ndarray, marker_b_px: np.ndarray,
                  rest_vector_px) -> np.ndarray:
    """Eq. 1 for arrays of marker centroids of shape (n, 2), in pixels.

    Rows where a marker is missing (NaN) give NaN, never a made-up angle.
    """
    a = np.asarray(marker_b_px, float) - np.asarray(marker_a_px, float)  # (n, 2)
    b = np.asarray(rest_vector_px, float)
    cos = (a @ b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b))
    # Rounding can push |cos| a hair past 1 at 0 or 180 degrees.
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def marker_positions_px(angle_deg: np.ndarray, origin_px=(160.0, 60.0),
                        finger_length_px: float = 160.0,
                        marker_separation_px: float = 40.0):
    """Centroids of the two tip markers for a finger bent by ``angle_deg``.

    The finger hangs from ``origin_px`` pointing down the image (+y) at
    rest and bends about the origin; the markers lie along the tip.
    Returns ``(marker_a, marker_b)``, each of shape (n, 2).
    """
    phi = np.radians(np.asarray(angle_deg, float))
    direction = np.stack([np.sin(phi), np.cos(phi)], axis=-1)  # (n, 2), +y is down
    origin = np.asarray(origin_px, float)
    a = origin + (finger_length_px - marker_separation_px) * direction
    b = origin + finger_length_px * direction
    return a, b

"""Camera marker tracker: two coloured markers on the tip, the angle by Eq. 1.

Each frame is converted to HSV and thresholded per marker colour
(``cv2.inRange``; red wraps around hue 0 and needs two ranges); the
marker's centroid comes from the image moments of its mask. The angle is
the angle between the marker vector and the rest-pose vector, taken as the
median marker vector of the first ``rest_frames`` frames (the paper's
"normal vector computed from the finger's initial configuration").

A frame where a marker is missing (too few pixels) gives NaN and a flag,
never a made-up angle.

Example
-------
>>> import numpy as np
>>> from driftlib.camera import MarkerTracker
>>> from driftlib.emulator import draw_finger
>>> tracker = MarkerTracker()
>>> angles = [tracker.update(draw_finger(a)).angle_deg for a in (0, 0, 0, 0, 0, 30)]
>>> round(angles[-1])
30
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from .geometry import tip_angle_deg

__all__ = ["TrackerConfig", "MarkerTracker", "Observation", "VideoSource", "mask_preview", "COLOR_RANGES"]

#: HSV ranges (OpenCV: H 0-179, S and V 0-255) per colour; red needs two.
COLOR_RANGES = {
    "yellow": (((20, 90, 90), (35, 255, 255)),),
    "blue": (((100, 120, 60), (130, 255, 255)),),
    "green": (((45, 80, 60), (80, 255, 255)),),
    "red": (((0, 120, 70), (10, 255, 255)), ((170, 120, 70), (179, 255, 255))),
}


@dataclass(frozen=True)
class TrackerConfig:
    """Marker colours (HSV ranges), the smallest marker blob, the rest-pose frames."""

    marker_a_hsv: tuple = COLOR_RANGES["yellow"]   # the marker nearer the finger's base
    marker_b_hsv: tuple = COLOR_RANGES["blue"]     # the marker at the tip
    min_area_px: int = 20                           # fewer mask pixels: marker missing
    rest_frames: int = 5                            # frames that define the rest pose
    open_kernel_px: int = 3                         # morphological opening against speckle


@dataclass(frozen=True)
class Observation:
    """One frame: both centroids (px, NaN if missing), the angle (deg, NaN if unknown)."""

    marker_a_px: tuple
    marker_b_px: tuple
    angle_deg: float
    missing: bool


class MarkerTracker:
    """Feed frames with :meth:`update`; the first ``rest_frames`` good ones fix the rest pose."""

    def __init__(self, config: TrackerConfig = TrackerConfig()):
        self.config = config
        self._rest_samples: list[np.ndarray] = []
        self.rest_vector_px: np.ndarray | None = None
        self._kernel = np.ones((config.open_kernel_px,) * 2, np.uint8)

    def mask(self, frame_bgr: np.ndarray, ranges) -> np.ndarray:
        hsv = cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2HSV)
        mask = np.zeros(hsv.shape[:2], np.uint8)
        for lo, hi in ranges:
            mask |= cv2.inRange(hsv, np.array(lo, np.uint8), np.array(hi, np.uint8))
        return cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._kernel)

    def centroid(self, frame_bgr: np.ndarray, ranges) -> np.ndarray:
        m = cv2.moments(self.mask(frame_bgr, ranges), binaryImage=True)
        if m["m00"] < self.config.min_area_px:
            return np.array([np.nan, np.nan])
        return np.array([m["m10"] / m["m00"], m["m01"] / m["m00"]])

    def update(self, frame_bgr: np.ndarray) -> Observation:
        a = self.centroid(frame_bgr, self.config.marker_a_hsv)
        b = self.centroid(frame_bgr, self.config.marker_b_hsv)
        missing = bool(np.isnan(a).any() or np.isnan(b).any())
        angle = np.nan
        if not missing:
            if self.rest_vector_px is None:
                self._rest_samples.append(b - a)
                if len(self._rest_samples) >= self.config.rest_frames:
                    self.rest_vector_px = np.median(self._rest_samples, axis=0)
            if self.rest_vector_px is not None:
                angle = float(tip_angle_deg(a[None], b[None], self.rest_vector_px)[0])
        return Observation(tuple(a), tuple(b), angle, missing)


class VideoSource:
    """Frames from a camera index or a video file, each with its time (s).

    A file's frames are timed by their index and its frame rate (s from its
    first frame); a live camera's by ``time.monotonic()`` when read, so a
    recorder can put them on its own clock.
    """

    def __init__(self, source, fps: float | None = None):
        self.live = isinstance(source, int) or (isinstance(source, str) and source.isdigit())
        if not self.live and not Path(source).is_file():
            raise FileNotFoundError(f"video file {source} does not exist")
        level = cv2.utils.logging.getLogLevel()
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)  # our message, not OpenCV's warnings
        try:
            self.capture = cv2.VideoCapture(int(source) if self.live else str(source))
        finally:
            cv2.utils.logging.setLogLevel(level)
        if not self.capture.isOpened():
            what = f"camera {source}: no such camera, or it is in use" if self.live else f"video {source}: OpenCV cannot read it"
            raise OSError(f"cannot open {what}")
        self.fps = fps or self.capture.get(cv2.CAP_PROP_FPS) or 30.0
        self.index = 0

    def read(self):
        """``(time_s, frame)``, or None at the end of a file."""
        ok, frame = self.capture.read()
        if not ok:
            return None
        t = time.monotonic() if self.live else self.index / self.fps
        self.index += 1
        return t, frame

    def close(self):
        self.capture.release()


def mask_preview(frame_bgr: np.ndarray, config: TrackerConfig = TrackerConfig(),
                 path: str | Path | None = None) -> np.ndarray:
    """Frame and both colour masks side by side, to tune the HSV ranges; saved if ``path``."""
    tracker = MarkerTracker(config)
    masks = [cv2.cvtColor(tracker.mask(frame_bgr, r), cv2.COLOR_GRAY2BGR)
             for r in (config.marker_a_hsv, config.marker_b_hsv)]
    preview = np.hstack([frame_bgr] + masks)
    if path is not None:
        cv2.imwrite(str(path), preview)
    return preview

"""Pulse peaks at least ``distance`` samples apart, the same on every CPU.

``scipy.signal.find_peaks(x, distance=d)`` keeps the highest local maxima
and drops every other one within ``d`` samples of a kept one. Of two *equal*
maxima it keeps the one ``np.argsort`` puts last, and numpy's sort leaves
equal values in an order that depends on the code it runs: its AVX-512 and
AVX2 sorts (taken for arrays longer than a few hundred values) order them
differently, and so may another CPU's or another numpy release's.
Quantised recordings have such ties often: an ADC reads a pulse's top as
a run of equal codes with noise between them. On Berkeley
2.27 one session's pulse period came out 648 samples on an AVX-512 CPU and
652 on AVX2 ones, and an expert was then started from another session's.

:func:`separated_peaks` applies scipy's rule with ties settled by
position. Equal maxima closer than ``distance`` to the next form one *top*
(a pulse's flat top, read through quantisation noise), and of a top's
maxima the one nearest its middle is kept first, as scipy keeps the middle
sample of a top that is exactly flat; of two equally near, the later.
Everything else is scipy's: the local maxima, the ``distance`` rule, then
the prominence test, in ``find_peaks``'s order. Where no two candidate
maxima within ``distance`` are equal, the result is ``find_peaks``'s
exactly. Keeping a top's end instead (what a stable sort gives) would split
a top wider than ``distance`` into two pulses.

Example
-------
>>> import numpy as np
>>> x = np.array([0, 1, 0.9, 1, 0.9, 1, 0, 0, 0, 2, 0, 0.0])
>>> separated_peaks(x, distance=3).tolist()  # one top of three equal maxima (1, 3, 5): its middle
[3, 9]
>>> separated_peaks(x, distance=3, prominence=1.5).tolist()
[9]
"""
from __future__ import annotations

import numpy as np
from scipy.signal import find_peaks, peak_prominences

__all__ = ["separated_peaks"]


def separated_peaks(x, distance: float, prominence: float | None = None) -> np.ndarray:
    """Indices of the local maxima of ``x`` at least ``distance`` samples apart, of at least ``prominence``.

    ``find_peaks(x, distance=distance, prominence=prominence)`` with its
    ties settled by position (module docstring). ``distance`` is rounded up
    to whole samples, as scipy does.
    """
    x = np.asarray(x, float)
    if distance < 1:
        raise ValueError(f"distance must be at least 1 sample, got {distance!r}")
    candidates, _ = find_peaks(x)
    if len(candidates) == 0:  # a flat or monotonic stretch (a silent sensor, a still finger): no pulse
        return candidates
    spacing = int(np.ceil(distance))
    height = x[candidates]
    # The tops: runs of equal heights, each maximum closer than ``spacing`` to the next of its height.
    by_height = np.lexsort((candidates, height))
    h, pos = height[by_height], candidates[by_height]
    starts = np.flatnonzero(np.r_[True, (h[1:] != h[:-1]) | (np.diff(pos) >= spacing)])
    top = np.repeat(np.arange(len(starts)), np.diff(np.r_[starts, len(pos)]))
    middle = (pos[starts] + pos[np.r_[starts[1:], len(pos)] - 1])[top] / 2.0
    off_middle = np.empty(len(candidates))
    off_middle[by_height] = np.abs(pos - middle)
    # Highest first; within a top, nearest its middle first; then the later (lexsort's last key sorts first).
    order = np.lexsort((-candidates, off_middle, -height))
    dropped = np.zeros(len(candidates), bool)
    for i in order:
        if dropped[i]:
            continue
        lo = np.searchsorted(candidates, candidates[i] - spacing, side="right")
        hi = np.searchsorted(candidates, candidates[i] + spacing, side="left")
        dropped[lo:hi] = True
        dropped[i] = False
    kept = candidates[~dropped]
    if prominence is not None and len(kept):
        kept = kept[peak_prominences(x, kept)[0] >= prominence]
    return kept

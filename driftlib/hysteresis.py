"""Hysteresis of the sensor: loop areas, per-cycle areas, up/down gap, base choice.

The paper picks as its base signal the experiment with the lowest "area
under the hysteresis curve". The authors computed it as the trapezoidal
integral of voltage with respect to angle over the whole record,
``A = integral V d(theta)`` (V*deg). For counter-clockwise loops (voltage
leading the angle) it is positive and equals the area enclosed by the
loops, plus whatever the record leaves open between its ends.

Two robustness checks sit beside it: the absolute shoelace area of each
pulse cycle (split at the angle minima between pulses), and the largest
gap between the loading and unloading voltage at the same angle, in
percent of the voltage span.

Example
-------
A unit circle run counter-clockwise in the (V, theta) plane encloses pi:

>>> import numpy as np
>>> s = np.linspace(0, 2 * np.pi, 2001)
>>> round(loop_area_v_deg(np.cos(s), np.sin(s)), 4)
3.1416
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from .peaks import separated_peaks
from .study import PAPER_SAMPLE_RATE_HZ, samples_at_rate

__all__ = ["loop_area_v_deg", "shoelace_area", "split_cycles", "cycle_areas_v_deg",
           "max_gap_percent", "select_base", "ensure_base", "hysteresis_table"]


def loop_area_v_deg(voltage_v, angle_deg) -> float:
    """The authors' hysteresis measure: ``trapz(V, x=theta)`` over the record (V*deg)."""
    return float(np.trapezoid(np.asarray(voltage_v, float), x=np.asarray(angle_deg, float)))


def shoelace_area(x, y) -> float:
    """Absolute area of the closed polygon through the points (x, y)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


#: The closest two pulse peaks may be, in samples at 30 Hz (1.3 s; the twin's and the authors'
#: pulses come every 4.7-6.7 s).
MIN_PULSE_SPACING_SAMPLES = 40


def split_cycles(angle_deg, min_prominence_deg: float = 3.0,
                 min_distance_samples: int = MIN_PULSE_SPACING_SAMPLES) -> list[tuple[int, int]]:
    """(start, stop) index pairs, one per pulse, split at the angle minima between peaks.

    ``min_distance_samples``: the closest two peaks may be (the default is
    for 30 Hz; :func:`hysteresis_table` scales it to the study's rate).
    """
    angle = np.asarray(angle_deg, float)
    peaks = separated_peaks(angle, min_distance_samples, min_prominence_deg)
    if len(peaks) == 0:
        return []
    bounds = [0] + [int(a + np.argmin(angle[a:b])) for a, b in zip(peaks[:-1], peaks[1:])] + [len(angle)]
    return list(zip(bounds[:-1], bounds[1:]))


def cycle_areas_v_deg(voltage_v, angle_deg, **split_kwargs) -> np.ndarray:
    """Absolute shoelace area of every pulse cycle (V*deg)."""
    v, a = np.asarray(voltage_v, float), np.asarray(angle_deg, float)
    return np.array([shoelace_area(v[s:e], a[s:e]) for s, e in split_cycles(a, **split_kwargs)])


def max_gap_percent(voltage_v, angle_deg, n_grid: int = 50, **split_kwargs) -> float:
    """Largest loading/unloading voltage gap at equal angle, in % of the voltage span.

    Each cycle's loading branch (up to its peak) and unloading branch are
    interpolated onto a common angle grid inside the range both cover.
    """
    v, a = np.asarray(voltage_v, float), np.asarray(angle_deg, float)
    span = np.ptp(v)
    if span == 0:
        return 0.0
    gaps = []
    for s, e in split_cycles(a, **split_kwargs):
        peak = s + int(np.argmax(a[s:e]))
        up_a, up_v = a[s:peak + 1], v[s:peak + 1]
        down_a, down_v = a[peak:e][::-1], v[peak:e][::-1]
        if len(up_a) < 3 or len(down_a) < 3:
            continue
        lo, hi = max(up_a.min(), down_a.min()), min(up_a.max(), down_a.max())
        if hi <= lo:
            continue
        grid = np.linspace(lo, hi, n_grid)
        # np.interp needs increasing x: sort each branch by angle (noise makes it non-monotone).
        iu, idn = np.argsort(up_a, kind="stable"), np.argsort(down_a, kind="stable")
        gap = np.abs(np.interp(grid, up_a[iu], up_v[iu]) - np.interp(grid, down_a[idn], down_v[idn]))
        gaps.append(gap.max())
    return float(100.0 * max(gaps) / span) if gaps else 0.0


def select_base(recordings: dict[str, pd.DataFrame]) -> str:
    """Id of the experiment with the smallest loop area in magnitude: the paper's base signal.

    The magnitude, because a sensor whose voltage falls as it bends draws
    its loops the other way round and so has a negative ``integral V dtheta``;
    the least hysteretic experiment is the one closest to zero either way.
    """
    areas = {e: abs(loop_area_v_deg(df["voltage_v"], df["angle_deg"])) for e, df in recordings.items()}
    return min(areas, key=areas.get)


def ensure_base(study) -> str:
    """The study's base: the one ``study.json`` names, else the least hysteretic (set on the study)."""
    if study.meta.base is None:
        study.meta.base = select_base(study.train)
    return study.meta.base


def hysteresis_table(recordings: dict[str, pd.DataFrame],
                     sample_rate_hz: float = PAPER_SAMPLE_RATE_HZ) -> pd.DataFrame:
    """One row per experiment: loop area, per-cycle areas, max gap and the base flag.

    ``sample_rate_hz``: the recordings' rate, at which :func:`split_cycles`'
    pulse spacing keeps its 1.3 s (40 samples at 30 Hz, 8 at 6 Hz).
    """
    split = {"min_distance_samples": samples_at_rate(MIN_PULSE_SPACING_SAMPLES, sample_rate_hz)}
    rows = []
    for exp_id, df in recordings.items():
        v, a = df["voltage_v"].to_numpy(), df["angle_deg"].to_numpy()
        cycles = cycle_areas_v_deg(v, a, **split)
        rows.append({"experiment": exp_id, "loop_area_v_deg": loop_area_v_deg(v, a),
                     "cycles": len(cycles),
                     "cycle_area_mean_v_deg": float(cycles.mean()) if len(cycles) else np.nan,
                     "cycle_area_sum_v_deg": float(cycles.sum()),
                     "max_gap_percent": max_gap_percent(v, a, **split)})
    table = pd.DataFrame(rows)
    table["is_base"] = table["experiment"] == select_base(recordings)
    return table

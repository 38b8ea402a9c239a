"""The twin against the published recordings: statistics side by side.

``PUBLISHED`` holds what the paper's figures show of the real recordings
(``shared/spec/digital-twin.md``): a range per statistic over the nine
experiments. ``ACCEPTED`` widens each range where nine real experiments
cannot pin the spread of unseen restarts; the twin is tested against
``ACCEPTED`` for seeds nobody tuned on, and the notebook prints both.

Where the authors' digitised Fig. 5 is available, :func:`reference_statistics`
measures pulse counts, peak angles and resting angles from it directly.

Durations are counted in samples *at the paper's 30 Hz*
(:data:`~driftlib.study.PAPER_SAMPLE_RATE_HZ`), the unit the published
targets are read in ("rise about 55 samples"): a recording at another rate
is analysed at its own rate (the pulse-finding distances scaled to it) and
its rise, fall, rest, period and lead converted, so that a 90 Hz recording
of the same finger gives the same numbers. The rate is the study's nominal
``sample_rate_hz`` (default 30 Hz); where a recording's ``time_s`` clock
says otherwise by more than 5 %, a warning says so (:func:`clock_rate_hz`).
The clock itself is not used: it jitters (the twin's reads 29.99 Hz), and
counts that sit on a band's edge would move across it.

Example
-------
>>> from driftlib.twin import TwinConfig, simulate_study
>>> meta, train, test = simulate_study(TwinConfig(n_experiments=2), seed=3)
>>> stats = recording_statistics(test["0"])
>>> 8 <= stats["pulses"] <= 11
True
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .hysteresis import loop_area_v_deg, split_cycles
from .peaks import separated_peaks
from .study import PAPER_SAMPLE_RATE_HZ, checked_sample_rate_hz, samples_at_rate

__all__ = ["PUBLISHED", "ACCEPTED", "PUBLISHED_NAIVE", "recording_statistics", "study_statistics",
           "reference_statistics", "comparison_table", "out_of_range", "naive_reading", "clock_rate_hz",
           "ShapeTarget", "SHAPE_TARGETS", "pulse_shapes", "shape_statistics", "restart_spread",
           "shape_summary", "shape_table", "shape_misses", "SPREAD_TARGETS", "shape_target_rates"]

ADC_STEP_V = 3.3 / 4096

#: (low, high) per statistic, as read from the published figures.
PUBLISHED = {
    "voltage_max_v": (0.32, 0.60),       # the voltage figure's highest pulses reach 0.60 V
    "voltage_median_v": (0.06, 0.10),
    # Undershoot "down to about -0.05 V" after large pulses; 3 of 9 experiments
    # never go below about -0.006 V (the second look, "Shape targets").
    "voltage_min_v": (-0.05, -0.006),
    "voltage_step_v": (0.0008, 0.0008),
    "pulses": (8, 11),
    "peak_min_deg": (9, 24),       # the irregular programme of Exp0 never goes below 24
    "peak_max_deg": (47, 111),
    "rest_angle_deg": (0.6, 10.0),
    "loop_area_v_deg": (29, 101),
}
#: The ranges the twin must stay inside, for any seed.
ACCEPTED = {
    "voltage_max_v": (0.30, 0.66),
    "voltage_median_v": (0.025, 0.20),
    "voltage_min_v": (-0.08, 0.015),
    "voltage_step_v": (ADC_STEP_V * 0.999, ADC_STEP_V * 1.001),
    "pulses": (8, 11),
    "peak_min_deg": (5, 30),
    "peak_max_deg": (40, 122),
    "rest_angle_deg": (0.0, 11.0),
    "loop_area_v_deg": (10, 170),
}


#: How the paper's naive model reads the drifted test recordings (Table I, digitised Fig. 5).
PUBLISHED_NAIVE = {"rmse_deg": (5.5, 17.8), "peak_ratio": (0.55, 0.80), "rest_reading_deg": (8.0, 12.0)}


def naive_reading(truth_deg, pred_deg, sample_rate_hz: float = PAPER_SAMPLE_RATE_HZ) -> dict:
    """RMSE, median predicted/true peak ratio and median reading at rest of a model."""
    truth, pred = np.asarray(truth_deg, float), np.asarray(pred_deg, float)
    peaks = _pulse_peaks(truth, sample_rate_hz)
    rest = truth <= np.percentile(truth, 20)
    return {"rmse_deg": float(np.sqrt(np.mean((pred - truth) ** 2))),
            "peak_ratio": float(np.median(pred[peaks] / truth[peaks])) if len(peaks) else np.nan,
            "rest_reading_deg": float(np.median(pred[rest])), "rest_truth_deg": float(np.median(truth[rest]))}


#: Angle peaks closer than this are one pulse: samples at 30 Hz (2 s; the programme's pulses are
#: 4.7 s or 6.7 s apart).
MIN_PULSE_SPACING_SAMPLES = 60


#: A recording whose clock differs from the rate it is analysed at by more than this is warned about.
RATE_MISMATCH = 0.05


def clock_rate_hz(frame: pd.DataFrame) -> float | None:
    """One over the median step of a recording's ``time_s`` column (None without a clock that advances).

    >>> round(clock_rate_hz(pd.DataFrame({"time_s": np.arange(10) / 90.0})), 6)
    90.0
    """
    if "time_s" not in frame or len(frame) < 2:
        return None
    step_s = float(np.median(np.diff(frame["time_s"].to_numpy(float))))
    return 1.0 / step_s if step_s > 0 else None


def _analysis_rate_hz(frame: pd.DataFrame, sample_rate_hz: float) -> float:
    """``sample_rate_hz``, checked, with a warning where the recording's clock disagrees with it."""
    sample_rate_hz = checked_sample_rate_hz(sample_rate_hz)
    clock = clock_rate_hz(frame)
    if clock is not None and abs(clock / sample_rate_hz - 1.0) > RATE_MISMATCH:
        warnings.warn(f"the recording's time_s says {clock:.4g} Hz, but it is analysed at {sample_rate_hz:g} Hz: "
                      "pass the study's sample_rate_hz, or its durations in samples are off by the ratio",
                      stacklevel=3)
    return sample_rate_hz


def _pulse_peaks(angle_deg: np.ndarray, sample_rate_hz: float = PAPER_SAMPLE_RATE_HZ) -> np.ndarray:
    spacing = samples_at_rate(MIN_PULSE_SPACING_SAMPLES, sample_rate_hz)
    return separated_peaks(angle_deg, spacing, 4.0)


def recording_statistics(frame: pd.DataFrame, sample_rate_hz: float = PAPER_SAMPLE_RATE_HZ) -> dict:
    """Statistics of one recording that the published figures let us compare."""
    v = frame["voltage_v"].to_numpy()
    a = frame["angle_deg"].to_numpy()
    peaks = _pulse_peaks(a, _analysis_rate_hz(frame, sample_rate_hz))
    troughs = [a[s:e].min() for s, e in zip(peaks[:-1], peaks[1:])]
    steps = np.diff(np.unique(v))
    return {
        "voltage_min_v": float(v.min()),
        "voltage_median_v": float(np.median(v)),
        "voltage_max_v": float(v.max()),
        "voltage_step_v": float(steps.min()) if len(steps) else np.nan,
        "pulses": int(len(peaks)),
        "peak_min_deg": float(a[peaks].min()) if len(peaks) else np.nan,
        "peak_max_deg": float(a[peaks].max()) if len(peaks) else np.nan,
        "peaks_deg": " ".join(f"{p:.0f}" for p in a[peaks]),
        "rest_angle_deg": float(np.median(troughs)) if troughs else np.nan,
        "loop_area_v_deg": loop_area_v_deg(v, a),
    }


def study_statistics(recordings: dict[str, pd.DataFrame], sample_rate_hz: float = PAPER_SAMPLE_RATE_HZ) -> pd.DataFrame:
    """One row of :func:`recording_statistics` per experiment, plus the base flag."""
    table = pd.DataFrame([{"experiment": e, **recording_statistics(df, sample_rate_hz)}
                          for e, df in recordings.items()])
    table["lowest_area"] = table["loop_area_v_deg"] == table["loop_area_v_deg"].min()
    return table


def reference_statistics(reference_dir: str | Path) -> pd.DataFrame:
    """Pulse counts, peaks and resting angles of the authors' digitised Fig. 5."""
    fig5 = pd.read_csv(Path(reference_dir) / "digitized_fig5_test_angles.csv")
    rows = []
    for exp, g in fig5.groupby("experiment"):
        a = g["ground_truth_deg"].to_numpy()
        peaks = _pulse_peaks(a)
        troughs = [a[s:e].min() for s, e in zip(peaks[:-1], peaks[1:])]
        rows.append({"experiment": int(exp) - 1, "pulses": len(peaks),
                     "peak_min_deg": a[peaks].min(), "peak_max_deg": a[peaks].max(),
                     "peaks_deg": " ".join(f"{p:.0f}" for p in a[peaks]),
                     "rest_angle_deg": float(np.median(troughs))})
    return pd.DataFrame(rows)


def comparison_table(stats: pd.DataFrame) -> pd.DataFrame:
    """Twin's range over experiments beside the published and accepted ranges."""
    rows = []
    for key, (lo, hi) in PUBLISHED.items():
        col = stats[key]
        alo, ahi = ACCEPTED[key]
        rows.append({"statistic": key, "published_low": lo, "published_high": hi,
                     "twin_low": col.min(), "twin_median": col.median(), "twin_high": col.max(),
                     "accepted_low": alo, "accepted_high": ahi,
                     "inside_accepted": bool(col.min() >= alo and col.max() <= ahi)})
    return pd.DataFrame(rows)


def out_of_range(stats: pd.DataFrame) -> list[str]:
    """Every (experiment, statistic) outside ``ACCEPTED``, described in words."""
    problems = []
    for key, (lo, hi) in ACCEPTED.items():
        for exp, value in zip(stats["experiment"], stats[key]):
            if not lo <= value <= hi:
                problems.append(f"experiment {exp}: {key} = {value:.4g}, accepted [{lo}, {hi}]")
    return problems


# ---------------------------------------------------------------------------
# Shape targets: the second, closer look at the authors' figures
# (``shared/spec/digital-twin.md``, section "Shape targets").
# ---------------------------------------------------------------------------

#: Pulses lower than this (deg above rest) are too small for a shape to be read.
MIN_PULSE_HEIGHT_DEG = 15.0
#: The voltage counts as released once it is this close to its resting level.
RELEASE_BAND_V = 0.01


def _crossing(x: np.ndarray, y: np.ndarray, level: float, rising: bool) -> float:
    """``y`` at the first point where ``x`` crosses ``level`` (linear between samples)."""
    hit = np.flatnonzero(x >= level) if rising else np.flatnonzero(x <= level)
    if len(hit) == 0:
        return np.nan
    i = int(hit[0])
    if i == 0:
        return float(y[0])
    x0, x1 = x[i - 1], x[i]
    w = 0.0 if x1 == x0 else (level - x0) / (x1 - x0)
    return float(y[i - 1] + w * (y[i] - y[i - 1]))


def pulse_shapes(frame: pd.DataFrame, sample_rate_hz: float = PAPER_SAMPLE_RATE_HZ) -> pd.DataFrame:
    """One row per complete angle pulse: its timing, voltage peak and loop widths.

    A pulse runs from one angle minimum to the next (as in the hysteresis
    analysis); only pulses that rise and fall by at least
    :data:`MIN_PULSE_HEIGHT_DEG` are kept, and the record's first and last
    stretches are left out, since a recording starts and ends mid-pulse.
    The rest level is the lower of the two minima. Columns:

    - ``peak_deg``, ``height_deg``, ``peak_v`` (the pulse's highest voltage);
    - ``rise_samples`` / ``fall_samples``: 10-90 % of the height on the way
      up and down; ``rest_samples``: samples within 10 % of the height above rest
      (these and the lead in samples at 30 Hz, whatever the recording's rate;
      see the module's docstring);
    - ``width_25`` / ``width_50`` / ``width_75``: loading minus unloading
      voltage at 25/50/75 % of the height, over ``peak_v``;
    - ``lead_at_peak_samples``: the angle's peak minus the voltage's peak;
    - ``release_deg``: the angle above rest when the voltage first comes back
      within :data:`RELEASE_BAND_V` of its resting level after the peak;
    - ``load_v_20`` / ``load_v_30`` / ``load_v_45``: the loading branch's
      voltage at 20/30/45 deg (NaN where the pulse does not reach it).

    Example
    -------
    >>> from driftlib.twin import TwinConfig, simulate_study
    >>> _, train, _ = simulate_study(TwinConfig(n_experiments=2), seed=3)
    >>> shapes = pulse_shapes(train["0"])
    >>> bool((shapes.width_50 > 0).all())
    True
    """
    return _pulse_shapes(frame, _analysis_rate_hz(frame, sample_rate_hz))


def _pulse_shapes(frame: pd.DataFrame, rate_hz: float) -> pd.DataFrame:
    v = frame["voltage_v"].to_numpy(float)
    a = frame["angle_deg"].to_numpy(float)
    per_paper_sample = PAPER_SAMPLE_RATE_HZ / rate_hz  # this recording's samples -> samples at 30 Hz
    cycles = split_cycles(a, min_prominence_deg=4.0,
                          min_distance_samples=samples_at_rate(MIN_PULSE_SPACING_SAMPLES, rate_hz))
    rows = []
    for s, e in cycles[1:-1] if len(cycles) > 2 else []:
        seg_a, seg_v = a[s:e + 1], v[s:e + 1]
        p = int(np.argmax(seg_a))
        rest = min(seg_a[0], seg_a[-1])
        height = seg_a[p] - rest
        if height < MIN_PULSE_HEIGHT_DEG or seg_a[0] - rest > 0.1 * height or seg_a[-1] - rest > 0.1 * height:
            continue
        up_a, up_v, down_a, down_v = seg_a[:p + 1], seg_v[:p + 1], seg_a[p:], seg_v[p:]
        idx_up, idx_down = np.arange(p + 1, dtype=float), np.arange(p, len(seg_a), dtype=float)
        level = lambda f: rest + f * height  # noqa: E731
        # Loading branch read upwards from its last point below 10 %, so a wobble at rest does not count.
        start = int(np.flatnonzero(up_a < level(0.1))[-1]) if (up_a < level(0.1)).any() else 0
        up_a, up_v, idx_up = up_a[start:], up_v[start:], idx_up[start:]
        rise = _crossing(up_a, idx_up, level(0.9), True) - _crossing(up_a, idx_up, level(0.1), True)
        fall = _crossing(down_a, idx_down, level(0.1), False) - _crossing(down_a, idx_down, level(0.9), False)
        peak_v = float(seg_v.max())
        at_rest = seg_a <= level(0.1)
        rest_v = float(np.median(seg_v[at_rest]))
        widths = {f"width_{int(f * 100)}": (_crossing(up_a, up_v, level(f), True)
                                            - _crossing(down_a, down_v, level(f), False)) / peak_v
                  for f in (0.25, 0.5, 0.75)}
        pv = int(np.argmax(seg_v))
        after = np.flatnonzero(np.abs(seg_v[pv:] - rest_v) <= RELEASE_BAND_V)
        release = float(seg_a[pv + after[0]] - rest) if len(after) else np.nan
        loads = {f"load_v_{d}": (_crossing(up_a, up_v, float(d), True) if up_a.max() >= d else np.nan)
                 for d in (20, 30, 45)}
        rows.append({"start": s, "peak_deg": float(seg_a[p]), "height_deg": float(height), "peak_v": peak_v,
                     "rise_samples": rise * per_paper_sample, "fall_samples": fall * per_paper_sample,
                     "rest_samples": int(at_rest.sum()) * per_paper_sample, **widths,
                     "lead_at_peak_samples": (p - pv) * per_paper_sample, "release_deg": release, **loads})
    return pd.DataFrame(rows)


def _hinge_slopes(peak_deg: np.ndarray, peak_v: np.ndarray, knee_deg: float = 50.0):
    """Slopes (V/deg) of peak voltage against peak angle below and above ``knee_deg``."""
    below, above = peak_deg <= knee_deg, peak_deg > knee_deg
    if below.sum() < 2 or above.sum() < 1 or np.ptp(peak_deg[below]) < 8:
        return np.nan, np.nan
    X = np.column_stack([np.ones_like(peak_deg), np.minimum(peak_deg, knee_deg),
                         np.maximum(peak_deg - knee_deg, 0.0)])
    coef, *_ = np.linalg.lstsq(X, peak_v, rcond=None)
    return float(coef[1]), float(coef[2])


#: The longest voltage lead looked for: samples at 30 Hz (2 s).
MAX_LEAD_SAMPLES = 60


def _lead_by_xcorr(v: np.ndarray, a: np.ndarray, max_lag: int) -> int:
    """Lag (samples) by which the voltage leads the angle, by cross-correlation."""
    v, a = v - v.mean(), a - a.mean()
    lags = np.arange(0, max_lag + 1)
    corr = [np.dot(v[: len(v) - k], a[k:]) for k in lags]
    return int(lags[int(np.argmax(corr))])


def shape_statistics(frame: pd.DataFrame, sample_rate_hz: float = PAPER_SAMPLE_RATE_HZ) -> dict:
    """The shape statistics of one recording (medians over its pulses; durations in samples at 30 Hz).

    ``slope_below_mv_per_deg`` / ``slope_above_mv_per_deg`` are the slopes of
    a pulse's peak voltage against its peak angle below and above 50 deg (a
    hinge fit; NaN unless the recording has pulses on both sides), and
    ``slope_ratio`` their ratio: 1 for a wire that stays linear, near 0 for
    one that saturates.
    """
    v = frame["voltage_v"].to_numpy(float)
    a = frame["angle_deg"].to_numpy(float)
    rate_hz = _analysis_rate_hz(frame, sample_rate_hz)
    per_paper_sample = PAPER_SAMPLE_RATE_HZ / rate_hz
    shapes = _pulse_shapes(frame, rate_hz)
    peaks_all = split_cycles(a, min_prominence_deg=4.0,
                             min_distance_samples=samples_at_rate(MIN_PULSE_SPACING_SAMPLES, rate_hz))
    peak_idx = np.array([s + int(np.argmax(a[s:e])) for s, e in peaks_all])
    peak_v = np.array([v[s:e].max() for s, e in peaks_all])
    below, above = _hinge_slopes(a[peak_idx], peak_v) if len(peak_idx) else (np.nan, np.nan)
    med = lambda col: float(shapes[col].median()) if len(shapes) else np.nan  # noqa: E731
    return {
        "slope_below_mv_per_deg": 1e3 * below, "slope_above_mv_per_deg": 1e3 * above,
        "slope_ratio": above / below if below and np.isfinite(below) else np.nan,
        "width_25": med("width_25"), "width_50": med("width_50"), "width_75": med("width_75"),
        "rise_samples": med("rise_samples"), "fall_samples": med("fall_samples"),
        "rest_samples": med("rest_samples"),
        "period_samples": float(np.median(np.diff(peak_idx))) * per_paper_sample if len(peak_idx) > 1 else np.nan,
        "voltage_q1_v": float(np.percentile(v, 25)),
        "lead_xcorr_samples": _lead_by_xcorr(v, a, samples_at_rate(MAX_LEAD_SAMPLES, rate_hz)) * per_paper_sample,
        "lead_at_peak_samples": med("lead_at_peak_samples"),
        "release_deg": med("release_deg"),
        "peak_angle_voltage_corr": float(np.corrcoef(a[peak_idx], peak_v)[0, 1]) if len(peak_idx) > 2 else np.nan,
        "load_v_20": med("load_v_20"), "load_v_30": med("load_v_30"), "load_v_45": med("load_v_45"),
    }


def restart_spread(stats: pd.DataFrame) -> dict:
    """How much the loading branch's voltage at 20/30/45 deg changes from restart to restart.

    The coefficient of variation (%) and max/min over the experiments, per
    angle, then the median over the three angles.
    """
    cvs, ratios = [], []
    for col in ("load_v_20", "load_v_30", "load_v_45"):
        x = stats[col].dropna().to_numpy()
        if len(x) >= 3 and (x > 0).all():
            cvs.append(100 * x.std(ddof=1) / x.mean())
            ratios.append(x.max() / x.min())
    return {"restart_cv_percent": float(np.median(cvs)) if cvs else np.nan,
            "restart_max_over_min": float(np.median(ratios)) if ratios else np.nan}


@dataclass(frozen=True)
class ShapeTarget:
    """One row of the "Shape targets" table: what the authors show and what the twin must meet.

    ``summary`` is the study-level number compared (see :func:`shape_summary`);
    ``published`` says in words what the figures show; ``low``/``high`` is
    the accepted band, wider than the published value by the figures'
    reading error and the spread nine restarts cannot pin.
    """

    summary: str
    published: str
    low: float
    high: float


SHAPE_TARGETS = (
    ShapeTarget("slope_below_mv_per_deg", "about 6.3 mV/deg", 4.0, 9.0),
    ShapeTarget("slope_above_mv_per_deg", "about 4.3 mV/deg", 3.0, 6.5),
    ShapeTarget("slope_ratio", "0.6-0.8 (nearly linear up to ~110 deg)", 0.5, 0.9),
    ShapeTarget("width_25", "0.46", 0.30, 0.62),
    ShapeTarget("width_50", "0.56", 0.40, 0.72),
    ShapeTarget("width_75", "0.54", 0.38, 0.70),
    ShapeTarget("rise_samples", "~55 (symmetric triangles)", 40, 70),
    ShapeTarget("fall_samples", "~55 (symmetric triangles)", 40, 70),
    ShapeTarget("rise_over_fall", "~1", 0.75, 1.33),
    ShapeTarget("rest_samples", "20-30 per pulse", 12, 40),
    ShapeTarget("period_samples_low", "~140 or ~200", 125, 215),
    ShapeTarget("period_samples_high", "~140 or ~200", 125, 215),
    ShapeTarget("peak_angle_voltage_corr", "sharp peaks that follow the angle's height", 0.9, 1.0),
    ShapeTarget("voltage_min_v", "-0.05 V at the deepest", -0.075, -0.025),
    ShapeTarget("shallow_fraction", "3 of 9 never below about -0.006 V", 0.1, 0.6),
    ShapeTarget("q1_nonnegative_fraction", "6 of 9 have a first quartile >= 0", 0.4, 0.95),
    ShapeTarget("voltage_q1_low_v", "-0.008 V", -0.025, 0.0),
    ShapeTarget("voltage_q1_high_v", "+0.040 V", 0.0, 0.06),
    ShapeTarget("voltage_median_v", "0.063-0.103 V", 0.05, 0.12),
    ShapeTarget("lead_xcorr_samples", "10-23 samples", 8, 26),
    ShapeTarget("lead_at_peak_samples", "4-10 samples", 2, 12),
    ShapeTarget("release_deg", "12-43 deg", 8, 48),
    ShapeTarget("rest_angle_deg", "0.7-3.8 deg in most experiments (median)", 0.5, 4.5),
    ShapeTarget("base_rest_angle_deg", "about 8 deg", 5.0, 10.5),
    ShapeTarget("loop_area_low_v_deg", "29 V*deg", 15, 50),
    ShapeTarget("loop_area_high_v_deg", "101 V*deg", 70, 125),
    ShapeTarget("loop_area_median_v_deg", "~62 V*deg", 40, 85),
    ShapeTarget("restart_cv_percent", "4-9 %", 3.0, 11.0),
    ShapeTarget("restart_max_over_min", "1.17-1.32", 1.08, 1.45),
)


def shape_summary(recordings: dict[str, pd.DataFrame], base: str | None = None,
                  sample_rate_hz: float = PAPER_SAMPLE_RATE_HZ) -> dict:
    """The study-level numbers of :data:`SHAPE_TARGETS` for any study, twin or recorded.

    Per-recording statistics are summarised by their median over the
    experiments, except where a target is about the spread (lowest/highest
    period, quartile and loop area), the deepest minimum, or a count
    ("shallow": never below -0.006 V; first quartile >= 0). ``base`` is the
    base experiment, whose resting angle is reported on its own. Durations
    are in samples at 30 Hz whatever the study's ``sample_rate_hz``.
    """
    rows = {e: {**shape_statistics(df, sample_rate_hz), **recording_statistics(df, sample_rate_hz)}
            for e, df in recordings.items()}
    table = pd.DataFrame.from_dict(rows, orient="index")
    med = lambda col: float(table[col].median())  # noqa: E731
    out = {key: med(key) for key in ("slope_below_mv_per_deg", "slope_above_mv_per_deg", "slope_ratio",
                                     "width_25", "width_50", "width_75", "rise_samples", "fall_samples",
                                     "rest_samples", "peak_angle_voltage_corr", "voltage_median_v",
                                     "lead_xcorr_samples", "lead_at_peak_samples", "release_deg")}
    out["rise_over_fall"] = out["rise_samples"] / out["fall_samples"]
    out["period_samples_low"], out["period_samples_high"] = table.period_samples.min(), table.period_samples.max()
    out["voltage_min_v"] = float(table.voltage_min_v.min())
    out["shallow_fraction"] = float((table.voltage_min_v >= -0.006).mean())
    out["q1_nonnegative_fraction"] = float((table.voltage_q1_v >= 0).mean())
    out["voltage_q1_low_v"], out["voltage_q1_high_v"] = table.voltage_q1_v.min(), table.voltage_q1_v.max()
    out["rest_angle_deg"] = float(table.rest_angle_deg.median())
    out["base_rest_angle_deg"] = float(table.rest_angle_deg[base]) if base in table.index else np.nan
    areas = table.loop_area_v_deg.abs()
    out["loop_area_low_v_deg"], out["loop_area_high_v_deg"] = float(areas.min()), float(areas.max())
    out["loop_area_median_v_deg"] = float(areas.median())
    out.update(restart_spread(table))
    return out


def shape_table(recordings: dict[str, pd.DataFrame], base: str | None = None,
                sample_rate_hz: float = PAPER_SAMPLE_RATE_HZ) -> pd.DataFrame:
    """:func:`shape_summary` beside the published value and the accepted band, one row per target.

    Example
    -------
    >>> from driftlib.twin import TwinConfig, simulate_study
    >>> meta, train, _ = simulate_study(TwinConfig(), seed=0)
    >>> list(shape_table(train, meta.base).columns)
    ['statistic', 'published', 'study', 'accepted_low', 'accepted_high', 'met']
    """
    summary = shape_summary(recordings, base, sample_rate_hz)
    return pd.DataFrame([{"statistic": t.summary, "published": t.published, "study": summary[t.summary],
                          "accepted_low": t.low, "accepted_high": t.high,
                          "met": bool(t.low <= summary[t.summary] <= t.high)} for t in SHAPE_TARGETS])


def shape_misses(recordings: dict[str, pd.DataFrame], base: str | None = None,
                 sample_rate_hz: float = PAPER_SAMPLE_RATE_HZ) -> list[str]:
    """Every shape target a study misses, in words (empty when all are met).

    A statistic the recordings do not allow (NaN: e.g. both slopes when no
    pulse passes 50 deg, the widths when no pulse reaches 15 deg, the base's
    resting angle without a ``base``) is said to be not measurable, not given
    as a value outside its band.

    Example
    -------
    >>> import numpy as np, pandas as pd
    >>> t = np.arange(1600)
    >>> flat = pd.DataFrame({"time_s": t / 30, "angle_deg": np.zeros(1600), "voltage_v": np.zeros(1600)})
    >>> shape_misses({"0": flat})[0]
    'slope_below_mv_per_deg: not measurable on these recordings (published about 6.3 mV/deg)'
    """
    table = shape_table(recordings, base, sample_rate_hz)
    return [f"{r.statistic}: not measurable on these recordings (published {r.published})" if np.isnan(r.study)
            else f"{r.statistic} = {r.study:.4g}, accepted [{r.accepted_low}, {r.accepted_high}] "
                 f"(published {r.published})"
            for r in table.itertuples() if not r.met]


#: Targets about the extremes or counts of nine restarts rather than the
#: shape of a typical pulse: nine draws move them, so they are judged as a
#: rate over many seeds, not per study.
SPREAD_TARGETS = ("voltage_min_v", "shallow_fraction", "q1_nonnegative_fraction", "voltage_q1_low_v",
                  "voltage_q1_high_v", "base_rest_angle_deg", "loop_area_low_v_deg", "loop_area_high_v_deg",
                  "loop_area_median_v_deg", "restart_cv_percent", "restart_max_over_min",
                  "period_samples_low", "period_samples_high")


def shape_target_rates(studies) -> pd.DataFrame:
    """Fraction of studies meeting each shape target, for ``(recordings, base)`` pairs.

    Example
    -------
    >>> from driftlib.twin import TwinConfig, simulate_study
    >>> runs = [simulate_study(TwinConfig(), seed=s) for s in (1, 2)]
    >>> rates = shape_target_rates((train, meta.base) for meta, train, _ in runs)
    >>> list(rates.columns)
    ['statistic', 'kind', 'published', 'met_fraction', 'studies']
    """
    tables = [shape_table(recordings, base) for recordings, base in studies]
    met = pd.concat([t.set_index("statistic").met for t in tables], axis=1)
    published = tables[0].set_index("statistic").published
    return pd.DataFrame({"statistic": met.index,
                         "kind": ["spread" if s in SPREAD_TARGETS else "shape" for s in met.index],
                         "published": published.to_numpy(),
                         "met_fraction": met.mean(axis=1).to_numpy(), "studies": met.shape[1]})

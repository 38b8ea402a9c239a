"""The twin against the published recordings: statistics side by side.

``PUBLISHED`` holds what the paper's figures show of the real recordings
(``shared/spec/digital-twin.md``): a range per statistic over the nine
experiments. ``ACCEPTED`` widens each range where nine real experiments
cannot pin the spread of unseen restarts; the twin is tested against
``ACCEPTED`` for seeds nobody tuned on, and the notebook prints both.

Where the authors' digitised Fig. 5 is available, :func:`reference_statistics`
measures pulse counts, peak angles and resting angles from it directly.

Example
-------
>>> from driftlib.twin import TwinConfig, simulate_study
>>> meta, train, test = simulate_study(TwinConfig(n_experiments=2), seed=3)
>>> stats = recording_statistics(test["0"])
>>> 8 <= stats["pulses"] <= 11
True
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from scipy.signal import find_peaks

from .hysteresis import loop_area_v_deg

__all__ = ["PUBLISHED", "ACCEPTED", "PUBLISHED_NAIVE", "recording_statistics", "study_statistics",
           "reference_statistics", "comparison_table", "out_of_range", "naive_reading"]

ADC_STEP_V = 3.3 / 4096

#: (low, high) per statistic, as read from the published figures.
PUBLISHED = {
    "voltage_max_v": (0.32, 0.57),
    "voltage_median_v": (0.06, 0.10),
    "voltage_min_v": (-0.10, -0.03),     # undershoot "down to about -0.05 V"; violins reach -0.1
    "voltage_step_v": (0.0008, 0.0008),
    "pulses": (8, 11),
    "peak_min_deg": (9, 24),       # the irregular programme of Exp0 never goes below 24
    "peak_max_deg": (47, 111),
    "rest_angle_deg": (0.6, 10.0),
    "loop_area_v_deg": (29, 101),
}
#: The ranges the twin must stay inside, for any seed.
ACCEPTED = {
    "voltage_max_v": (0.30, 0.60),
    "voltage_median_v": (0.025, 0.20),
    "voltage_min_v": (-0.13, -0.01),
    "voltage_step_v": (ADC_STEP_V * 0.999, ADC_STEP_V * 1.001),
    "pulses": (8, 11),
    "peak_min_deg": (5, 30),
    "peak_max_deg": (40, 122),
    "rest_angle_deg": (0.0, 11.0),
    "loop_area_v_deg": (10, 170),
}


#: How the paper's naive model reads the drifted test recordings (Table I, digitised Fig. 5).
PUBLISHED_NAIVE = {"rmse_deg": (5.5, 17.8), "peak_ratio": (0.55, 0.80), "rest_reading_deg": (8.0, 12.0)}


def naive_reading(truth_deg, pred_deg) -> dict:
    """RMSE, median predicted/true peak ratio and median reading at rest of a model."""
    truth, pred = np.asarray(truth_deg, float), np.asarray(pred_deg, float)
    peaks = _pulse_peaks(truth)
    rest = truth <= np.percentile(truth, 20)
    return {"rmse_deg": float(np.sqrt(np.mean((pred - truth) ** 2))),
            "peak_ratio": float(np.median(pred[peaks] / truth[peaks])) if len(peaks) else np.nan,
            "rest_reading_deg": float(np.median(pred[rest])), "rest_truth_deg": float(np.median(truth[rest]))}


def _pulse_peaks(angle_deg: np.ndarray) -> np.ndarray:
    peaks, _ = find_peaks(angle_deg, prominence=4.0, distance=60)
    return peaks


def recording_statistics(frame: pd.DataFrame) -> dict:
    """Statistics of one recording that the published figures let us compare."""
    v = frame["voltage_v"].to_numpy()
    a = frame["angle_deg"].to_numpy()
    peaks = _pulse_peaks(a)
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


def study_statistics(recordings: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """One row of :func:`recording_statistics` per experiment, plus the base flag."""
    table = pd.DataFrame([{"experiment": e, **recording_statistics(df)}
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

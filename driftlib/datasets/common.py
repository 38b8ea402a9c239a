"""What the importers share: a safe output folder and the seven-column frame of a recording."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd

from ..study import COLUMNS, StudyFormatError

__all__ = ["prepare_output", "recording_frame", "split_halves"]


def prepare_output(out: str | Path, overwrite: bool = False) -> Path:
    """The study folder to write: refused when it holds anything, unless ``overwrite``."""
    root = Path(out)
    if root.exists() and not root.is_dir():
        raise StudyFormatError("the output is a file; expected a folder for the study", root)
    if root.is_dir() and any(root.iterdir()):
        if not overwrite:
            raise StudyFormatError("the output folder is not empty; choose another or pass --overwrite",
                                   root)
        for sub in ("train", "test"):
            shutil.rmtree(root / sub, ignore_errors=True)
        (root / "study.json").unlink(missing_ok=True)
    return root


def recording_frame(voltage_v, angle_deg, sample_rate_hz: float, angle_extra_deg=None,
                    extra: dict | None = None) -> pd.DataFrame:
    """The seven columns of a recording without time or pressure channels of its own.

    Time is the sample index over ``sample_rate_hz``; the integrated voltage
    is the running trapezoidal integral of ``voltage_v`` (as in the authors'
    files); pressure columns are 0 (not measured). ``extra`` adds further
    input channels after the seven.
    """
    v = np.asarray(voltage_v, float)
    t = np.arange(len(v)) / sample_rate_hz
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    frame = pd.DataFrame({"time_s": t, "pressure_bar": 0.0, "integrated_voltage_vs": integral,
                          "voltage_v": v, "angle_deg": np.asarray(angle_deg, float),
                          "angle_extra_deg": 0.0 if angle_extra_deg is None else angle_extra_deg,
                          "pressure_extra_bar": 0.0})
    for name, values in (extra or {}).items():
        frame[name] = np.asarray(values, float)
    return frame[list(COLUMNS) + list(extra or {})]


def split_halves(frame: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """First half (training) and second half (test) of a session, each timed from 0."""
    half = len(frame) // 2
    train, test = frame.iloc[:half].reset_index(drop=True), frame.iloc[half:].reset_index(drop=True)
    test = test.assign(time_s=test.time_s - test.time_s.iloc[0])
    return train, test

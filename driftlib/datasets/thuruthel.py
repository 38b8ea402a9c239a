"""The Thuruthel et al. seven-sensor pneumatic actuator (``tomraven1/Disjoint-Sensors``, RA-L 2021).

One MATLAB file with one variable ``x`` of shape (N, 8): column 0 is the
target (triangular ramps of random amplitude, units not documented),
columns 1-7 the voltages of seven soft strain sensors. It is one continuous
session that drifts over time, so consecutive segments serve as tasks: the
session is cut into ``segments`` equal parts, each split into a first half
(training) and a second half (test). The seven channels are the model's
inputs (``voltage_v``, ``voltage_2_v`` ... ``voltage_7_v``).

Assumptions, all written into ``study.json``: the sample rate (not in the
file), the target's unit (written to ``angle_deg`` as it is), and the split.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..study import UNITS, StudyFormatError, StudyMeta, write_study
from .common import prepare_output, recording_frame, split_halves

__all__ = ["ThuruthelConfig", "import_thuruthel"]


@dataclass(frozen=True)
class ThuruthelConfig:
    """How the session is cut, and what the file does not say."""

    segments: int = 5            # consecutive parts of the session, one task each
    sample_rate_hz: float = 30.0  # not recorded in the file (assumed)
    variable: str = "x"          # the MATLAB variable holding target and sensors

    def __post_init__(self):
        if isinstance(self.segments, bool) or not isinstance(self.segments, int) or self.segments < 2:
            raise ValueError(f"ThuruthelConfig.segments must be an integer >= 2, got {self.segments!r}")
        if not isinstance(self.sample_rate_hz, (int, float)) or not math.isfinite(self.sample_rate_hz) \
                or self.sample_rate_hz <= 0:
            raise ValueError(f"ThuruthelConfig.sample_rate_hz must be a finite number > 0, "
                             f"got {self.sample_rate_hz!r}")


def _load(path: Path, variable: str) -> np.ndarray:
    from scipy.io import loadmat

    if not path.is_file():
        raise StudyFormatError("MATLAB file is missing", path)
    try:
        content = loadmat(path)
    except Exception as err:  # scipy raises several types for a file that is not a .mat
        raise StudyFormatError(f"not a readable MATLAB file ({err})", path) from None
    if variable not in content:
        found = sorted(k for k in content if not k.startswith("__"))
        raise StudyFormatError(f"expected a variable {variable!r}; found {found}", path)
    data = np.asarray(content[variable], float)
    if data.ndim != 2 or data.shape[1] < 2:
        raise StudyFormatError(f"expected a 2-D array (samples, target + sensors), got shape "
                               f"{data.shape}", path)
    bad = np.argwhere(~np.isfinite(data))
    if len(bad):
        row, col = bad[0]
        raise StudyFormatError(f"non-finite value {data[row, col]!r} in {variable}[{row}, {col}]", path)
    return data


def import_thuruthel(source: str | Path, out: str | Path, config: ThuruthelConfig = ThuruthelConfig(),
                     overwrite: bool = False) -> StudyMeta:
    """Write the session in ``source`` (``7sensors.mat``) as a study of ``config.segments`` tasks."""
    path = Path(source)
    data = _load(path, config.variable)
    n_sensors = data.shape[1] - 1
    names = ["voltage_v"] + [f"voltage_{k}_v" for k in range(2, n_sensors + 1)]
    edges = np.linspace(0, len(data), config.segments + 1).round().astype(int)
    ids = [f"segment_{k}" for k in range(config.segments)]
    train, test, segments = {}, {}, {}
    for exp_id, start, stop in zip(ids, edges[:-1], edges[1:]):
        part = data[start:stop]
        frame = recording_frame(part[:, 1], part[:, 0], config.sample_rate_hz,
                                extra={n: part[:, k + 1] for k, n in enumerate(names) if k > 0})
        train[exp_id], test[exp_id] = split_halves(frame)
        segments[exp_id] = {"rows": [int(start), int(stop)], "train_rows": int(len(train[exp_id])),
                            "test_rows": int(len(test[exp_id]))}
    root = prepare_output(out, overwrite)
    provenance = {
        "source": "Thuruthel et al., seven soft sensors in a pneumatic actuator (tomraven1/Disjoint-Sensors)",
        "importer": "driftlib.datasets.thuruthel", "file": path.name, **asdict(config),
        "assumptions": [
            f"angle_deg = column 0 of {config.variable} as it is (the target; its unit is not documented)",
            f"voltage_v, voltage_2_v ... = columns 1..{n_sensors} (sensor voltages, V)",
            f"time_s = sample index / {config.sample_rate_hz} Hz (the file has no time column)",
            f"{config.segments} consecutive equal segments are the tasks; "
            "train = first half of a segment, test = second half",
            "pressure columns = 0 (not measured)",
        ],
        "segments": segments}
    units = {**UNITS, "angle_deg": "undocumented (target of the source)",
             **{n: "V" for n in names[1:]}}
    meta = StudyMeta(experiments=ids, base=None, sample_rate_hz=config.sample_rate_hz,
                     source="recorded", name="thuruthel-7-sensors", units=units,
                     input_columns=names, provenance=provenance)
    write_study(root, meta, train, test)
    return meta

"""The Berkeley liquid-metal strain-sensor sessions (``neuralengatberkeley/Strain-Sensor-``).

A strain gauge on a servo-driven finger hinge; one CSV file per session with
the header ``Theoretical Angle (deg), IMU Angle (deg), ADC Value, Rotary
Encoder``. In "reapplication" sessions the sensor was removed and stuck on
again: this field's version of a restart of the rig. Rows ``100,100,100,100``
separate blocks and are removed (counted in the provenance). The motion is a
quasi-static staircase 0 -> ~85 deg -> 0, five cycles per file, with no time
column.

Assumptions, all written into ``study.json``:

- angle (target) = flexion from the rotary encoder, positive when bending:
  ``(first count - count) * 320 / 1024`` deg (the encoder counts down as the
  hinge flexes); the IMU angle, sign-flipped the same way, goes to
  ``angle_extra_deg``; the servo command ("Theoretical Angle") is ignored;
- voltage = ADC count * ``volts_per_count`` (default ±3.3 V over 18 bits);
- one sample every 1 / ``sample_rate_hz`` s (not recorded by the authors);
- each session's first half is its training recording, the second half its test.

Example
-------
>>> import tempfile, pathlib
>>> src = pathlib.Path(tempfile.mkdtemp())
>>> rows = ["Theoretical Angle (deg),IMU Angle (deg),ADC Value,Rotary Encoder", "100,100,100,100"]
>>> rows += [f"0,{-k % 80},{-40 * (k % 80)},{516 - k % 80}" for k in range(400)]
>>> for name in ("s_static_v1.csv", "s_reapplication_v1.csv"):
...     _ = (src / name).write_text("\\n".join(rows) + "\\n")
>>> meta = import_berkeley(sorted(src.glob("*.csv")), src / "study")
>>> meta.experiments, meta.provenance["sessions"]["static"]["separator_rows_removed"]
(['reapplication', 'static'], 1)
"""
from __future__ import annotations

import csv
import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..study import UNITS, StudyFormatError, StudyMeta, write_study
from .common import prepare_output, recording_frame, split_halves

__all__ = ["BerkeleyConfig", "import_berkeley", "read_session", "HEADER"]

HEADER = ("Theoretical Angle (deg)", "IMU Angle (deg)", "ADC Value", "Rotary Encoder")
SEPARATOR = (100.0, 100.0, 100.0, 100.0)
ENCODER_DEG_PER_COUNT = 320.0 / 1024.0  # 10-bit reading of a 0-320 deg encoder


@dataclass(frozen=True)
class BerkeleyConfig:
    """The importer's assumptions (the source records none of them)."""

    volts_per_count: float = 3.3 / 2 ** 17   # ±3.3 V over an 18-bit signed range (assumed)
    sample_rate_hz: float = 30.0             # no time column in the source (assumed)

    def __post_init__(self):
        for name in ("volts_per_count", "sample_rate_hz"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"BerkeleyConfig.{name} must be a finite number > 0, got {value!r}")


def read_session(path: str | Path) -> tuple[np.ndarray, int]:
    """The rows of one session file as an (N, 4) array, and how many separator rows were removed."""
    path = Path(path)
    if not path.is_file():
        raise StudyFormatError("session file is missing", path)
    with path.open(newline="", encoding="utf-8-sig") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None or tuple(h.strip() for h in header) != HEADER:
            raise StudyFormatError(f"expected the header {', '.join(HEADER)}; found "
                                   f"{', '.join(header) if header else 'nothing'}", path, 1)
        rows, separators = [], 0
        for number, cells in enumerate(reader, start=2):
            if not cells or not any(c.strip() for c in cells):
                continue
            if len(cells) != len(HEADER):
                raise StudyFormatError(f"expected {len(HEADER)} comma-separated columns, found "
                                       f"{len(cells)}", path, number)
            values = []
            for col, cell in enumerate(cells, start=1):
                try:
                    value = float(cell)
                except ValueError:
                    value = math.nan
                if not math.isfinite(value):
                    raise StudyFormatError(f"expected a finite number in {HEADER[col - 1]!r}, found "
                                           f"{cell.strip()!r}", path, number, col)
                values.append(value)
            if tuple(values) == SEPARATOR:
                separators += 1
                continue
            rows.append(values)
    if not rows:
        raise StudyFormatError("no data rows after the header", path)
    return np.array(rows, float), separators


def _session_ids(paths: list[Path]) -> list[str]:
    """Short ids: the file stems without the prefix and suffix all of them share."""
    stems = [p.stem for p in paths]
    if len(stems) < 2:
        return stems
    prefix = os.path.commonprefix(stems)
    suffix = os.path.commonprefix([s[::-1] for s in stems])[::-1]
    ids = [s[len(prefix):len(s) - len(suffix)].strip("_-. ") for s in stems]
    return ids if all(ids) and len(set(ids)) == len(ids) else stems


def import_berkeley(sources, out: str | Path, config: BerkeleyConfig = BerkeleyConfig(),
                    base: str | None = None, overwrite: bool = False) -> StudyMeta:
    """Write the sessions ``sources`` (CSV paths, in acquisition order) as a study in ``out``.

    One session is one experiment; ``base`` names the base session (else the
    hysteresis analysis picks the least hysteretic one).
    """
    paths = [Path(p) for p in sources]
    for path in paths:  # a mistyped name first: "needs 2 sessions" would hide it
        if not path.is_file():
            raise StudyFormatError("session file is missing", path)
    if len(paths) < 2:
        raise StudyFormatError(f"a study needs at least 2 sessions, got {len(paths)}")
    ids = _session_ids(paths)
    sessions = {}
    train, test = {}, {}
    for exp_id, path in zip(ids, paths):
        data, separators = read_session(path)
        first = data[0, 3]
        angle = (first - data[:, 3]) * ENCODER_DEG_PER_COUNT
        frame = recording_frame(data[:, 2] * config.volts_per_count, angle, config.sample_rate_hz,
                                angle_extra_deg=-data[:, 1])
        train[exp_id], test[exp_id] = split_halves(frame)
        sessions[exp_id] = {"file": path.name, "rows": int(len(data)),
                            "separator_rows_removed": int(separators),
                            "train_rows": int(len(train[exp_id])), "test_rows": int(len(test[exp_id])),
                            "first_encoder_count": float(first)}
    if base is not None and base not in ids:
        raise StudyFormatError(f"base {base!r} is not one of the sessions {ids}")
    root = prepare_output(out, overwrite)
    provenance = {
        "source": "Berkeley strain-sensor sessions (neuralengatberkeley/Strain-Sensor-)",
        "importer": "driftlib.datasets.berkeley", **asdict(config),
        "assumptions": [
            "angle_deg = (first encoder count - count) * 320 / 1024 (flexion positive)",
            "angle_extra_deg = -IMU Angle (deg); the servo command is ignored",
            f"voltage_v = ADC Value * {config.volts_per_count:.6g} V/count (assumed full scale)",
            f"time_s = sample index / {config.sample_rate_hz} Hz (the source has no time column)",
            "pressure_bar and pressure_extra_bar = 0 (not measured)",
            "train = first half of each session, test = second half",
            "rows 100,100,100,100 (block separators) removed",
        ],
        "sessions": sessions}
    meta = StudyMeta(experiments=ids, base=base, sample_rate_hz=config.sample_rate_hz,
                     source="recorded", name="berkeley-strain-sensor",
                     units={**UNITS, "voltage_v": "V (from ADC counts)"},
                     provenance=provenance)
    write_study(root, meta, train, test)
    return meta

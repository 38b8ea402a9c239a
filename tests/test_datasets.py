"""Importers of public recordings: located errors on bad input, assumptions recorded, real files."""
import json
import subprocess
import sys

import numpy as np
import pytest

from driftlib.datasets import ThuruthelConfig, import_berkeley, import_thuruthel
from driftlib.hysteresis import ensure_base
from driftlib.strategies import Task
from driftlib.study import StudyFormatError, load_study
from tests.conftest import ROOT, SHARED

PUBLIC = SHARED / "data" / "public"
BERKELEY = PUBLIC / "berkeley_strain_sensor"
THURUTHEL = PUBLIC / "thuruthel_disjoint_sensors" / "7sensors.mat"
HEADER = "Theoretical Angle (deg),IMU Angle (deg),ADC Value,Rotary Encoder"


def _session(path, rows=400, body=None):
    lines = [HEADER, "100,100,100,100"]
    lines += body if body is not None else [f"0,{-(k % 80)},{-40 * (k % 80)},{516 - k % 80}" for k in range(rows)]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_berkeley_import_records_its_assumptions(tmp_path):
    files = [_session(tmp_path / f"x_{name}_v1.csv") for name in ("static", "reapplication")]
    meta = import_berkeley(files, tmp_path / "study")
    study = load_study(tmp_path / "study")
    assert study.meta.experiments == ["static", "reapplication"]
    sessions = study.meta.provenance["sessions"]
    assert sessions["static"]["separator_rows_removed"] == 1 and sessions["static"]["rows"] == 400
    assert len(study.train["static"]) + len(study.test["static"]) == 400
    assert any("320 / 1024" in a for a in study.meta.provenance["assumptions"])
    angle = study.train["static"].angle_deg.to_numpy()
    assert angle.min() == 0 and np.isclose(angle.max(), 79 * 320 / 1024)  # flexion positive
    assert meta.provenance["volts_per_count"] == study.meta.provenance["volts_per_count"]


@pytest.mark.parametrize("body, line, column, message", [
    (["0,1,2"], 3, None, "expected 4 comma-separated columns, found 3"),
    (["0,1,abc,4"], 3, 3, "expected a finite number in 'ADC Value', found 'abc'"),
    (["0,1,2,inf"], 3, 4, "found 'inf'"),
])
def test_berkeley_bad_rows_are_located(tmp_path, body, line, column, message):
    bad = _session(tmp_path / "a.csv", body=body)
    good = _session(tmp_path / "b.csv")
    with pytest.raises(StudyFormatError, match=message) as err:
        import_berkeley([good, bad], tmp_path / "study")
    assert (err.value.path, err.value.line, err.value.column) == (bad, line, column)
    assert not (tmp_path / "study").exists()  # nothing written from a failed import


def test_berkeley_wrong_header_and_non_empty_output_are_refused(tmp_path):
    bad = tmp_path / "a.csv"
    bad.write_text("angle,adc\n1,2\n")
    good = _session(tmp_path / "b.csv")
    with pytest.raises(StudyFormatError, match="expected the header") as err:
        import_berkeley([bad, good], tmp_path / "study")
    assert err.value.line == 1
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep.txt").write_text("mine")
    with pytest.raises(StudyFormatError, match="not empty"):
        import_berkeley([good, _session(tmp_path / "c.csv")], tmp_path / "full")
    assert (tmp_path / "full" / "keep.txt").read_text() == "mine"


def test_import_command_errors_are_one_line(tmp_path):
    def run(*args):
        return subprocess.run([sys.executable, "-m", "driftlib", "import", *map(str, args)],
                              cwd=ROOT, capture_output=True, text=True)
    missing = run("berkeley", tmp_path / "no.csv", tmp_path / "no2.csv", "--out", tmp_path / "s")
    assert missing.returncode == 1 and missing.stderr.count("\n") == 1 and "session file is missing" in missing.stderr
    alone = run("berkeley", tmp_path / "no.csv", "--out", tmp_path / "s")  # the file is named, not the count
    assert alone.returncode == 1 and "no.csv: session file is missing" in alone.stderr
    segments = run("thuruthel", tmp_path / "x.mat", "--out", tmp_path / "s", "--segments", "1")
    assert segments.returncode == 2 and "segments must be an integer >= 2" in segments.stderr
    assert "Traceback" not in missing.stderr + segments.stderr


@pytest.mark.skipif(not BERKELEY.is_dir(), reason=f"public Berkeley recordings not at {BERKELEY}")
def test_real_berkeley_sessions_become_a_study(tmp_path):
    files = sorted(BERKELEY.glob("2.27_*.csv"))
    files = [f for f in files if "static" in f.name] + [f for f in files if "static" not in f.name]
    import_berkeley(files, tmp_path / "b")
    study = load_study(tmp_path / "b")
    assert study.meta.experiments[0] == "static_v1" and len(study.meta.experiments) == 6
    removed = sum(s["separator_rows_removed"] for s in study.meta.provenance["sessions"].values())
    assert removed >= 6  # each file has one or two separator rows
    for df in study.train.values():
        assert 80 < df.angle_deg.max() < 90 and df.angle_deg.min() > -5
        assert np.corrcoef(df.voltage_v, df.angle_deg)[0, 1] > 0.9  # the reading rises as the hinge flexes
    ensure_base(study)
    assert study.tasks()[0] == study.meta.base


@pytest.mark.skipif(not THURUTHEL.is_file(), reason=f"public Thuruthel recording not at {THURUTHEL}")
def test_real_thuruthel_session_becomes_a_seven_channel_study(tmp_path):
    import_thuruthel(THURUTHEL, tmp_path / "t", ThuruthelConfig(segments=4))
    study = load_study(tmp_path / "t")
    assert study.meta.input_columns == ["voltage_v"] + [f"voltage_{k}_v" for k in range(2, 8)]
    assert len(study.meta.experiments) == 4
    tasks = Task.from_study(study)
    assert tasks[0].train_voltage_v.shape[1] == 7 and tasks[0].input_channels == 7
    total = sum(len(study.train[e]) + len(study.test[e]) for e in study.meta.experiments)
    assert total == 8850
    meta = json.loads((tmp_path / "t" / "study.json").read_text())
    assert "undocumented" in meta["units"]["angle_deg"]

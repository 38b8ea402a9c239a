"""End-to-end acquisition in emulation: board over a pty, synthetic camera, recorder."""
import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from driftlib.recorder import record_session
from driftlib.study import StudyMeta, load_study, read_experiment, write_meta
from tests.conftest import ROOT


def test_emulated_recording_loads_and_records_its_sidecar(tmp_path):
    out = tmp_path / "0.txt"
    summary = record_session(out, seconds=10, emulate=True, seed=3, speed=25, progress=False)
    frame = read_experiment(out)
    assert 280 <= len(frame) <= 300 and frame.time_s.max() < 10
    assert np.diff(frame.time_s).min() > 0
    side = json.loads((tmp_path / "0.txt.json").read_text())
    assert side["completed"] and side["firmware_version"] == "1.0.0-emulated" and side["rate_hz"] == 30
    assert side["samples_written"] == len(frame) == summary.samples_written
    assert side["samples_dropped"] == 0 and side["checksum_errors"] == 0
    # The first frames fix the rest pose, so the first samples have no angle: recorded, not hidden.
    assert side["samples_without_angle"] == sum(g[2] for g in side["angle_gaps"]) > 0


def test_long_camera_gap_is_left_out_and_recorded_short_one_interpolated(tmp_path):
    out = tmp_path / "0.txt"
    summary = record_session(out, seconds=6, emulate=True, seed=1, speed=25, progress=False,
                             occlude_frames=[60] + list(range(100, 110)))
    frame = read_experiment(out, min_samples=1)
    t = frame.time_s.to_numpy()
    # A 1-frame hole (frames 59 -> 61, 0.067 s) is bridged; a 10-frame hole is not.
    assert ((t > 59.5 / 30) & (t < 60.5 / 30)).sum() == 1
    assert not ((t > 100.5 / 30) & (t < 108.5 / 30)).any()
    long_gaps = [g for g in summary.angle_gaps if g[0] > 3.0]
    assert len(long_gaps) == 1 and long_gaps[0][2] >= 9
    assert summary.camera_frames_missing_marker == 11


def test_killed_recording_loads_up_to_its_last_line(tmp_path):
    out = tmp_path / "0.txt"
    proc = subprocess.Popen([sys.executable, "-m", "driftlib", "record", "--emulate", "--seconds", "30",
                             "--out", str(out)], cwd=ROOT, stderr=subprocess.DEVNULL)
    deadline = time.time() + 20
    while time.time() < deadline and (not out.exists() or out.stat().st_size < 2000):
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    frame = read_experiment(out, min_samples=1)
    assert len(frame) > 20
    side = json.loads((tmp_path / "0.txt.json").read_text())
    assert side["completed"] is False


@pytest.fixture(scope="module")
def recorded_study(tmp_path_factory):
    root = tmp_path_factory.mktemp("recorded")
    for exp in ("0", "1"):
        for split, seed in (("train", 10), ("test", 20)):
            record_session(root / split / f"{exp}.txt", seconds=10, emulate=True,
                           seed=seed + int(exp), speed=25, progress=False)
    write_meta(root, StudyMeta(experiments=["0", "1"], source="simulated", name="emulated"))
    return root


def test_hysteresis_notebook_analyses_a_recorded_study(recorded_study, tmp_path):
    study = load_study(recorded_study)
    assert len(study.train["0"]) > 250
    subprocess.run([sys.executable, "-m", "driftlib", "reproduce", "--only", "20", "--data",
                    str(recorded_study), "--out", str(tmp_path / "report")], check=True, cwd=ROOT)
    assert (tmp_path / "report" / "tables" / "hysteresis.csv").read_text().count("\n") == 3

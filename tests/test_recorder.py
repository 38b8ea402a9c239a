"""End-to-end acquisition in emulation: board over a pty, synthetic camera, recorder."""
import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from driftlib.emulator import emulated_rig
from driftlib.recorder import RecordingExists, record_session
from driftlib.study import StudyMeta, load_study, read_experiment, write_meta
from tests.conftest import ROOT


def _record(out, seconds, seed=0, speed=25, occlude_frames=(), restart_at_s=None, **kwargs):
    with emulated_rig(seconds, seed=seed, speed=speed, occlude_frames=occlude_frames,
                      restart_at_s=restart_at_s) as rig:
        return record_session(out, seconds, port=rig.port, camera=rig.camera, progress=False, **kwargs)


def test_emulated_recording_loads_and_records_its_sidecar(tmp_path):
    out = tmp_path / "0.txt"
    summary = _record(out, 10, seed=3)
    frame = read_experiment(out)
    assert 280 <= len(frame) <= 300 and frame.time_s.max() < 10
    assert np.diff(frame.time_s).min() > 0
    side = json.loads((tmp_path / "0.txt.json").read_text())
    assert side["completed"] and side["firmware_version"] == "2.0.0-emulated" and side["rate_hz"] == 30
    assert side["samples_written"] == len(frame) == summary.samples_written
    assert side["samples_dropped"] == 0 and side["checksum_errors"] == 0
    # The first frames fix the rest pose, so the first samples have no angle: recorded, not hidden.
    assert side["samples_without_angle"] == sum(g[2] for g in side["angle_gaps"]) > 0


def test_long_camera_gap_is_left_out_and_recorded_short_one_interpolated(tmp_path):
    out = tmp_path / "0.txt"
    summary = _record(out, 6, seed=1, occlude_frames=[60] + list(range(100, 110)))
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
    # The sidecar is rewritten with every progress line, so it is at most ~0.5 s behind the file.
    assert 0 < side["samples_written"] <= len(frame)


def test_board_restart_mid_recording_is_a_restart_and_recording_goes_on(tmp_path):
    """Before the fix: ~2^32 dropped samples and a 'completed' 4 s recording of 10."""
    out = tmp_path / "0.txt"
    summary = _record(out, 10, seed=2, restart_at_s=4.0)
    frame = read_experiment(out, min_samples=1)
    assert summary.completed and summary.ended == "duration reached"
    assert summary.samples_dropped == 0 and len(summary.restarts) == 1
    t_restart, last_seq, first_seq = summary.restarts[0]
    assert abs(t_restart - 4.0) < 0.05 and first_seq == 1 and last_seq == 120
    assert frame.time_s.max() > 9.8 and np.allclose(np.diff(frame.time_s), 1 / 30, atol=1e-4)


def test_existing_recording_is_kept_unless_overwrite(tmp_path):
    out = tmp_path / "0.txt"
    _record(out, 3, seed=1)
    before = out.read_bytes()
    with pytest.raises(RecordingExists, match="already exists"):
        _record(out, 3, seed=2)
    assert out.read_bytes() == before
    _record(out, 3, seed=2, overwrite=True)
    assert out.read_bytes() != before


def _cli(*args, env=None, **kwargs):
    return subprocess.run([sys.executable, "-m", "driftlib", *args], cwd=ROOT, capture_output=True,
                          text=True, env=env, **kwargs)


def test_record_leaves_no_temporary_files(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {**__import__("os").environ, "TMPDIR": str(tmp)}
    result = _cli("record", "--emulate", "--seconds", "2", "--speed", "20", "--out", str(tmp_path / "0.txt"), env=env)
    assert result.returncode == 0, result.stderr
    assert list(tmp.iterdir()) == []


def test_ctrl_c_gives_an_honest_sidecar_and_one_line(tmp_path):
    out = tmp_path / "0.txt"
    proc = subprocess.Popen([sys.executable, "-m", "driftlib", "record", "--emulate", "--seconds", "30",
                             "--out", str(out)], cwd=ROOT, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 20
    while time.time() < deadline and (not out.exists() or out.stat().st_size < 2000):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 130
    assert "Traceback" not in err and err.strip().splitlines()[-1].startswith("record: interrupted")
    frame = read_experiment(out, min_samples=1)
    side = json.loads((tmp_path / "0.txt.json").read_text())
    assert side["completed"] is False and side["ended"] == "interrupted"
    assert side["samples_written"] == len(frame) > 20


def test_silent_port_is_an_error_within_10_s(tmp_path):
    video = tmp_path / "v.avi"
    from driftlib.emulator import render_video
    render_video(np.zeros(60), video)
    start = time.time()
    result = _cli("record", "--port", "loop://", "--camera", str(video), "--seconds", "30",
                  "--out", str(tmp_path / "0.txt"), timeout=30)
    assert time.time() - start < 10
    assert result.returncode == 1 and "no valid frame for 5 s" in result.stderr.splitlines()[-1]
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "0.txt").exists()  # nothing recorded, nothing left to refuse the next try


@pytest.fixture(scope="module")
def recorded_study(tmp_path_factory):
    root = tmp_path_factory.mktemp("recorded")
    for exp in ("0", "1"):
        for split, seed in (("train", 10), ("test", 20)):
            _record(root / split / f"{exp}.txt", 10, seed=seed + int(exp))
    write_meta(root, StudyMeta(experiments=["0", "1"], source="simulated", name="emulated"))
    return root


def test_hysteresis_notebook_analyses_a_recorded_study(recorded_study, tmp_path):
    study = load_study(recorded_study)
    assert len(study.train["0"]) > 250
    subprocess.run([sys.executable, "-m", "driftlib", "reproduce", "--only", "20", "--data",
                    str(recorded_study), "--out", str(tmp_path / "report")], check=True, cwd=ROOT)
    assert (tmp_path / "report" / "tables" / "hysteresis.csv").read_text().count("\n") == 3


def test_recorder_live_and_camera_do_not_depend_on_the_emulation():
    """The emulated board and camera plug in as a port and a video source; nothing imports them."""
    import ast

    for module in ("recorder", "live", "camera", "serial_reader", "clock", "saved_model"):
        package = ROOT / "driftlib" / module
        files = sorted(package.glob("*.py")) if package.is_dir() else [package.with_suffix(".py")]
        assert files, module
        for path in files:
            tree = ast.parse(path.read_text())
            imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) and node.module}
            # `import x` and `from . import x` alike: every imported name
            imported |= {alias.name for node in ast.walk(tree) if isinstance(node, (ast.Import, ast.ImportFrom))
                         for alias in node.names}
            assert not any("emulator" in name for name in imported), path

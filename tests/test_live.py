"""Live use: per-sample estimates on the stream equal the offline prediction; gate, restarts, adaptation."""
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from driftlib.emulator import join_recordings, serve_recording
from driftlib.live import (LiveConfig, LiveSession, StreamGate, StreamingEstimator, StreamRouter, recording_rows,
                           replay_stream, run_live, session_report, stream_restarts)
from driftlib.saved_model import fit_model, load_model
from driftlib.strategies import TrainingConfig
from driftlib.study import load_study
from tests.conftest import ROOT

SMOKE = TrainingConfig().smoke()


@pytest.fixture(scope="module")
def model_dir(small_study, tmp_path_factory):
    folder = tmp_path_factory.mktemp("model") / "cl"
    fit_model(load_study(small_study), "cl", SMOKE, seed=0).save(folder)
    return folder


def test_step_by_step_equals_the_offline_prediction(small_study, model_dir):
    model = load_model(model_dir)
    voltage = load_study(small_study).test["1"].voltage_v.to_numpy()
    est = StreamingEstimator(model.net)
    stream = np.array([est.step(v) for v in voltage])
    offline = model.predict(voltage)
    scale = np.abs(offline).max()
    assert np.max(np.abs(stream - offline)) <= 1e-5 * scale + 1e-4


def _live(model, recording, tmp_path, restarts_at=(), camera=False, seconds=None, speed=40, **kwargs):
    with serve_recording(recording, 30.0, speed, restarts_at) as rig:
        return run_live(model, rig.port, tmp_path / "live.csv", LiveConfig(seconds=seconds, **kwargs),
                        camera=rig.camera if camera else None, progress=False)


def test_live_estimates_match_the_offline_prediction_of_the_same_recording(small_study, model_dir, tmp_path):
    model = load_model(model_dir)
    recording = load_study(small_study).test["2"]
    summary, out = _live(model, recording, tmp_path, seconds=len(recording) / 30.0 - 0.5)
    assert summary["ended"] == "duration reached" and summary["dropped_samples"] == 0
    assert len(out) == summary["samples"] >= len(recording) - 16
    offline = model.predict(out.voltage_v.to_numpy())  # the stream as received, one sequence
    np.testing.assert_allclose(out.angle_deg_estimate, offline, atol=1e-3 + 1e-5 * np.abs(offline).max())
    # Each row is the recording's sample the board numbered it as, to one ADC count; after the
    # first row received, no frame is missed.
    rows = recording_rows(out)
    assert np.all(np.diff(rows) == 1)
    assert np.max(np.abs(out.voltage_v - recording.voltage_v.to_numpy()[rows])) <= 3.3 / 4096


def test_a_restart_is_reported_and_the_model_adapts_without_stopping_the_stream(small_study, model_dir, tmp_path):
    model = load_model(model_dir)
    study = load_study(small_study)
    # After the restart, session 1's training and test recordings back to back: more samples than the
    # 400 of a session the model learnt, so that the camera's labels fill one (the first version of this
    # test played 400 and passed only because the Wasserstein gate false-alarmed before the restart).
    first = study.test[study.tasks()[0]]
    second = pd.concat([study.train[study.tasks()[1]], study.test[study.tasks()[1]]], ignore_index=True)
    recording, restarts_at = join_recordings([first, second])
    assert restarts_at == [len(first)]
    summary, out = _live(model, recording, tmp_path, restarts_at=restarts_at, camera=True,
                                  seconds=len(recording) / 30.0 - 0.5)
    assert summary["restarts"] == 1 and summary["ended"] == "duration reached"
    events = " | ".join(e for _, e in summary["events"])
    assert "the board restarted" in events and "adapting cl" in events
    assert "adapted in" in events or "found the new session known" in events
    assert len(out) == summary["samples"]  # one row per sample, the adaptation did not stop the stream
    assert np.isfinite(out.angle_deg_camera.iloc[len(first):]).mean() > 0.9


def test_the_session_report_matches_rows_to_the_truth_by_the_boards_counter(small_study, model_dir):
    """Frames the host missed (before it opened the port, around a reboot) do not shift the truth."""
    model = load_model(model_dir)
    study = load_study(small_study)
    recording, restarts_at = join_recordings([study.test[e] for e in study.tasks()[:2]])
    first = restarts_at[0]
    seq = np.concatenate([np.arange(1, first + 1), np.arange(1, len(recording) - first + 1)])
    kept = np.ones(len(recording), bool)
    kept[:12] = False                    # sent before the port was open
    kept[first:first + 3] = False        # sent while the host re-synchronised after the reboot
    kept[first + 40] = False             # one frame lost on the way
    truth = recording.angle_deg.to_numpy()
    # A perfect estimator: each row reads the true angle of the sample the board sent.
    stream = pd.DataFrame({"board_sample": seq[kept], "voltage_v": recording.voltage_v.to_numpy()[kept],
                           "angle_deg_estimate": truth[kept], "event": ""})
    np.testing.assert_array_equal(recording_rows(stream, restarts_at), np.nonzero(kept)[0])
    report = session_report(model, stream, truth, restarts_at)
    edge = int(kept[:first].sum())
    assert stream_restarts(stream) == [edge]
    assert report.samples.tolist() == [edge, int(kept.sum()) - edge]
    assert report.samples_missed.tolist() == [12, 4]
    assert report.rmse_deg.tolist() == [0.0, 0.0]
    by_position = np.sqrt(np.mean((truth[kept][:edge] - truth[:edge]) ** 2))
    assert by_position > 1.0  # what comparing rows with the truth by position gave
    with pytest.raises(ValueError, match="board restart"):
        recording_rows(stream, restarts_at=[])
    with pytest.raises(ValueError, match="no board_sample column"):
        session_report(model, stream.drop(columns="board_sample"), truth, restarts_at)


def test_a_host_that_opens_the_port_late_misses_frames_and_the_report_says_so(small_study, model_dir, tmp_path):
    model = load_model(model_dir)
    recording = load_study(small_study).test["2"]
    with serve_recording(recording, 30.0, 4.0) as rig:
        time.sleep(0.9)  # the board streams from 0.5 s on; pyserial empties what came before it opened
        # ~50 frames are gone by now: stop well before the recording's end (the clock starts at the
        # first frame read), so that a slow open still leaves enough of the stream.
        summary, out = run_live(model, rig.port, tmp_path / "late.csv", LiveConfig(seconds=(len(recording) - 250) / 30),
                                progress=False)
    report = session_report(model, out, recording.angle_deg.to_numpy())
    assert out.board_sample.iloc[0] > 1 and report.samples_missed[0] == out.board_sample.iloc[0] - 1
    rows = recording_rows(out)
    right = np.sqrt(np.mean((out.angle_deg_estimate - recording.angle_deg.to_numpy()[rows]) ** 2))
    assert report.rmse_deg[0] == pytest.approx(right)


def test_the_port_opens_before_the_sessions_set_up_so_no_frame_is_lost(small_study, model_dir, tmp_path,
                                                                       monkeypatch):
    calibrate = LiveSession._calibrate_gate

    def slow_calibrate(self):  # a routed model's gate calibration takes seconds
        time.sleep(1.0)
        calibrate(self)

    monkeypatch.setattr(LiveSession, "_calibrate_gate", slow_calibrate)
    model = load_model(model_dir)
    recording = load_study(small_study).test["2"]
    with serve_recording(recording, 30.0, 4.0) as rig:  # streams from 0.5 s on, 120 frames a second
        _, out = run_live(model, rig.port, tmp_path / "slow.csv", LiveConfig(seconds=(len(recording) - 250) / 30),
                          progress=False)
    assert out.board_sample.iloc[0] == 1 and np.all(np.diff(out.board_sample) == 1)


def test_stream_gate_stays_quiet_on_learnt_signals_and_alarms_on_a_moved_one(small_study):
    study = load_study(small_study)
    sessions = [study.train[e].voltage_v.to_numpy() for e in study.tasks()]
    gate = StreamGate([s[:200] for s in sessions])
    gate.threshold_v = gate.calibrate(sessions)
    for signal in sessions:
        gate.reset()
        for v in signal:
            gate.update(v)
            assert not gate.alarm
    gate.reset()
    alarms = []
    for v in sessions[0] + 0.3:  # the follower's offset moved by 0.3 V
        gate.update(v)
        alarms.append(gate.alarm)
    assert any(alarms) and alarms.index(True) <= 200 + 3 * 30


def test_live_command_runs_emulated_and_prints_its_rate(model_dir, tmp_path):
    out = tmp_path / "live.csv"
    result = subprocess.run([sys.executable, "-m", "driftlib", "live", "--model", str(model_dir), "--emulate",
                             "--seconds", "6", "--speed", "20", "--out", str(out)], cwd=ROOT,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "kHz per sample" in result.stdout and "1 board restart(s)" in result.stdout
    assert len(pd.read_csv(out)) > 150
    again = subprocess.run([sys.executable, "-m", "driftlib", "live", "--model", str(model_dir), "--emulate",
                            "--seconds", "2", "--out", str(out)], cwd=ROOT, capture_output=True, text=True)
    assert again.returncode == 1 and "already exists" in again.stderr and "Traceback" not in again.stderr
    bench = subprocess.run([sys.executable, "-m", "driftlib", "live", "--model", str(model_dir), "--benchmark",
                            "--samples", "2000"], cwd=ROOT, capture_output=True, text=True)
    assert bench.returncode == 0 and "kHz" in bench.stdout
    for args, words in ((["--model", str(tmp_path), "--emulate"], "no model.json"),
                        (["--model", str(model_dir)], "--port URL or --emulate")):
        bad = subprocess.run([sys.executable, "-m", "driftlib", "live", *args], cwd=ROOT, capture_output=True, text=True)
        assert bad.returncode in (1, 2) and words in bad.stderr and bad.stderr.count("\n") == 1


def test_a_model_that_does_not_adapt_says_so_and_the_stream_goes_on(small_study, tmp_path):
    model = fit_model(load_study(small_study), "baseline", SMOKE, seed=0)
    study = load_study(small_study)
    recording, restarts_at = join_recordings([study.test[e] for e in study.tasks()[:2]])
    summary, out = _live(model, recording, tmp_path, restarts_at=restarts_at, camera=True,
                         seconds=len(recording) / 30.0 - 0.5)
    events = " | ".join(e for _, e in summary["events"])
    assert "baseline does not adapt to new sessions" in events and len(out) == summary["samples"]


@pytest.fixture(scope="module")
def routed(small_study):
    study = load_study(small_study)
    return study, fit_model(study, "driftlib", SMOKE, seed=0)


def _live_and_replay(study, model, tmp_path, restarts: bool, **config):
    """A routed model live on two sessions' test recordings, and its offline replay of the same stream."""
    recording, restarts_at = join_recordings([study.test[e] for e in study.tasks()[:2]])
    restarts_at = restarts_at if restarts else []
    summary, out = _live(model, recording, tmp_path, restarts_at=restarts_at,
                         seconds=len(recording) / 30.0 - 0.5, **config)
    assert len(out) == summary["samples"]
    assert len(stream_restarts(out)) == len(restarts_at)
    offline, swaps = replay_stream(model, out.voltage_v.to_numpy(), LiveConfig(**config), stream_restarts(out))
    np.testing.assert_allclose(out.angle_deg_estimate, offline, atol=1e-3 + 1e-5 * np.abs(offline).max())
    routed = out.index[out.event.fillna("").str.startswith("routed:")].tolist()
    assert routed == [i for i, _ in swaps]
    for i, session in swaps:
        assert f"session {model.sessions[session].experiment!r}" in out.event[i]
    return summary, out, swaps, restarts_at


def test_a_routed_model_swaps_experts_on_the_stream_as_its_offline_replay_does(routed, tmp_path):
    study, model = routed
    _, out, swaps, _ = _live_and_replay(study, model, tmp_path, False, route_window_samples=300,
                                        route_patience=2)
    assert swaps
    # A swapped-in expert starts from its own state on the window, not the previous expert's.
    voltage = out.voltage_v.to_numpy()
    router = StreamRouter(model, 300, 30, 2)
    assert router.session == max(model.experts())
    estimator = StreamingEstimator(model.experts()[0])
    for v in voltage[:350]:
        estimator.step(v)
        router.update(v)
    router.net = model.experts()[1]
    router.warm(estimator)
    fresh = StreamingEstimator(model.experts()[1])
    for v in voltage[50:350]:
        fresh.step(v)
    np.testing.assert_allclose(estimator.h, fresh.h, atol=1e-6)


def test_after_a_restart_the_router_routes_only_on_the_new_session(routed, tmp_path):
    study, model = routed
    summary, _, swaps, restarts_at = _live_and_replay(study, model, tmp_path, True, route_window_samples=300,
                                                      route_patience=1)
    assert summary["restarts"] == 1
    # No route between the restart and a full window of the new session.
    assert not [i for i, _ in swaps if restarts_at[0] <= i < restarts_at[0] + 299]


def test_the_router_waits_for_min_samples_and_starts_again_after_a_restart(routed, monkeypatch):
    study, model = routed
    voltage = np.concatenate([study.test[e].voltage_v.to_numpy() for e in study.tasks()])
    router = StreamRouter(model, window_samples=600, check_every_samples=30, patience=1, min_samples=300)
    calls = []
    model_reader = model.reader
    monkeypatch.setattr(model, "reader", lambda window, partial: calls.append(len(window)) or model_reader(window, partial))
    for v in voltage[:450]:
        router.update(v)
    assert calls and min(calls) >= 300  # nothing is routed on fewer than min_samples
    router.restart()
    assert len(router.window) == 0
    calls.clear()
    for v in voltage[450:749]:
        router.update(v)
    assert not calls  # 299 samples of the new session: not yet routed
    with pytest.raises(ValueError, match="min_samples"):
        StreamRouter(model, window_samples=200, min_samples=300)


def test_a_live_session_keeps_its_windows_durations_at_the_models_sample_rate(model_dir, tmp_path):
    import dataclasses

    model = load_model(model_dir, input_channels=1)
    at_30 = LiveSession(model, reader=None, out=tmp_path / "a.csv", progress=False)
    at_90 = LiveSession(dataclasses.replace(model, sample_rate_hz=90.0), reader=None, out=tmp_path / "b.csv",
                        progress=False)
    assert at_30.config == LiveConfig() and at_30.gate.window_samples == 600  # the signature gate's 20 s
    assert at_90.config == LiveConfig().at_sample_rate(90.0) and at_90.gate.window_samples == 1800
    # Its signatures find pulses at least 1 s apart and count periods per 3.3 s, at either rate.
    assert at_90.gate.signature_config == at_30.gate.signature_config.at_sample_rate(90.0) != \
        at_30.gate.signature_config
    wasserstein = LiveConfig(drift_gate="wasserstein")
    at_30 = LiveSession(model, reader=None, out=tmp_path / "a.csv", config=wasserstein, progress=False)
    at_90 = LiveSession(dataclasses.replace(model, sample_rate_hz=90.0), reader=None, out=tmp_path / "b.csv",
                        config=wasserstein, progress=False)
    assert at_30.gate.window_samples == 200 and at_90.gate.window_samples == 600
    with pytest.raises(ValueError, match="drift_gate must be one of"):
        LiveConfig(drift_gate="adwin")


def test_the_held_out_gate_evaluation_takes_its_windows_at_the_studys_rate(tmp_path, monkeypatch):
    from driftlib.live import stream_gate
    from driftlib.twin import SCENARIOS, simulate_study, with_sample_rate

    simulate_study(with_sample_rate(SCENARIOS["small"], 90.0), seed=3, out=tmp_path)
    windows = []
    original = stream_gate.StreamGate
    monkeypatch.setattr(stream_gate, "StreamGate", lambda refs, window, every: windows.append((window, every))
                        or original(refs, window, every))
    stream_gate.evaluate_stream_gate(load_study(tmp_path), detector="wasserstein")
    assert set(windows) == {(600, 90)}  # 200 and 30 samples at 30 Hz
    signature_windows = []
    monkeypatch.setattr(stream_gate.SignatureGate, "calibrate",
                        lambda gate, sessions: signature_windows.append((gate.window_samples, gate.check_every_samples,
                                                                         gate.signature_config)) or 1.0)
    stream_gate.evaluate_stream_gate(load_study(tmp_path))  # the signature gate, live's default
    assert set(signature_windows) == {(1800, 90, stream_gate.SIGNATURE_GATE_CONFIG.at_sample_rate(90.0))}


def test_the_signature_gate_raises_an_alarm_when_the_finger_is_reseated_without_a_reboot(tmp_path):
    """The base session, then held-out session 8 with no board reboot (the finger reseated): an alarm after the
    change and none before it, with notebook 00's model (driftlib on every default session but 8)."""
    study = load_study(ROOT / "data" / "default")
    model = fit_model(study.without(["8"]), "driftlib", SMOKE, seed=0)
    assert all(model.learnt) and len(model.sessions) == 8  # the gate knows the eight sessions, not only the base
    recording, changed_at = join_recordings([study.test["1"].iloc[:900], study.test["8"].iloc[:1000]])
    summary, out = _live(model, recording, tmp_path, seconds=len(recording) / 30.0 - 0.5, speed=150)
    assert summary["restarts"] == 0 and summary["samples"] >= len(recording) - 30
    alarms = out.index[out.event.str.startswith("drift alarm (signature gate)")]
    assert len(alarms) == 1 and recording_rows(out)[alarms[0]] > changed_at[0], (summary["events"], changed_at)


def test_the_signature_gate_tells_the_restarts_of_the_default_study_apart():
    """Each session held out in turn (README, "The calibrated finger, live"): measured 7 of 8 detected, 0 false
    alarms on 64 learnt recordings; the paper's Wasserstein gate, 0 and 0."""
    from driftlib.live import evaluate_stream_gate

    study = load_study(ROOT / "data" / "default")
    signature = evaluate_stream_gate(study, detector="signature")
    assert signature["held_out_sessions"] == 8 and signature["learnt_recordings"] == 64
    assert signature["detected"] >= 6 and signature["false_alarms"] <= 2, signature
    wasserstein = evaluate_stream_gate(study, detector="wasserstein")
    assert wasserstein["detected"] <= 1, wasserstein
    with pytest.raises(ValueError, match="detector must be one of"):
        evaluate_stream_gate(study, detector="cusum")


def test_rivers_change_detectors_alarm_on_learnt_sessions_about_as_often_as_on_restarts():
    """README, "The calibrated finger, live": on the default study each of river's detectors, on samples or on
    their 20 s moving mean, alarms on a session that goes on (train, then test of one restart) about as often as
    after a restart into a held-out session; the signature gate tells the two apart. Measured: ADWIN 8/8 and
    64/64, its moving mean 8/8 and 57/64, Page-Hinkley 5/8 and 35/64, its moving mean 0/8 and 7/64, KSWIN 8/8
    and 64/64 either way; the signature gate 7/8 and 0/64."""
    from driftlib.live import evaluate_stream_gate
    from driftlib.live.change_detectors import CHANGE_DETECTORS

    study = load_study(ROOT / "data" / "default")

    def separation(detector):
        r = evaluate_stream_gate(study, detector=detector)
        return r["detected"] / r["held_out_sessions"] - r["false_alarms"] / r["learnt_recordings"]

    rivers = {name: separation(name) for name in CHANGE_DETECTORS}
    assert max(rivers.values()) <= 0.25, rivers
    assert separation("signature") >= 0.7


def test_a_change_detector_gate_is_seeded_and_refuses_an_unknown_detector():
    from driftlib.live.change_detectors import ChangeDetectorGate

    study = load_study(ROOT / "data" / "default")
    before, after = study.train["1"].voltage_v.to_numpy(), study.test["2"].voltage_v.to_numpy()

    def first_alarm(seed):
        gate = ChangeDetectorGate([before], "kswin", seed=seed)
        for i, v in enumerate(after):
            gate.update(v)
            if gate.alarm:
                return i
        return None

    assert first_alarm(0) is not None and first_alarm(0) == first_alarm(0)
    with pytest.raises(ValueError, match="detector must be one of"):
        ChangeDetectorGate([before], "cusum")


def test_a_signature_gate_whose_window_holds_under_two_pulses_says_so_before_the_stream(tmp_path, model_dir,
                                                                                         small_study):
    """A rig pulsed every 25 s (Berkeley's gauge: every 21 s) gives the 20 s window under one pulse; the session
    warns once, at its start. The small twin (pulses every 5-6.5 s) gives no warning."""
    from dataclasses import replace

    from driftlib.twin import SCENARIOS, simulate_study

    slow = SCENARIOS["small"]
    slow = replace(slow, n_samples=1600, programme=replace(slow.programme, pulse_periods_s=(25.0,),
                                                           period_probabilities=(1.0,)))
    simulate_study(slow, seed=3, out=tmp_path / "slow")
    study = load_study(tmp_path / "slow")
    model = fit_model(study, "tl", SMOKE, seed=0)
    (tmp_path / "slow_live").mkdir()
    summary, _ = _live(model, study.test["1"].iloc[:300], tmp_path / "slow_live", seconds=2.0)
    warnings = [text for t, text in summary["events"] if text.startswith("warning: the signature gate")]
    assert len(warnings) == 1 and "0.8 pulses" in warnings[0], summary["events"]
    summary, _ = _live(load_model(model_dir), load_study(small_study).test["1"], tmp_path, seconds=2.0)
    assert not any(text.startswith("warning") for _, text in summary["events"]), summary["events"]


def _excursions(mask, window):
    """Runs of True in ``mask`` that start after at least ``window`` Falses (or at the first True)."""
    count, inside = 0, None
    for beyond in mask:
        if not beyond:
            inside = None if inside is None else inside + 1
            continue
        count += inside is None or inside >= window
        inside = 0
    return count


def test_samples_beyond_the_learnt_voltages_are_marked_and_said_once_per_excursion(small_study, model_dir, tmp_path):
    """A stream whose pulses overshoot every voltage the model was trained on: each such row is marked,
    the first of each excursion is an event, and the session report counts them per segment."""
    model = load_model(model_dir)
    recording = load_study(small_study).test["2"].copy()
    recording["voltage_v"] *= 2.0
    config = LiveConfig()
    summary, out = _live(model, recording, tmp_path, seconds=len(recording) / 30.0 - 0.5)
    learnt = np.concatenate([s.train_voltage_v for s, ok in zip(model.sessions, model.learnt) if ok])
    margin = config.beyond_learnt_margin * (learnt.max() - learnt.min())
    low, high = learnt.min() - margin, learnt.max() + margin
    volts = out.voltage_v.to_numpy()
    clear = (np.abs(volts - low) > 1e-5) & (np.abs(volts - high) > 1e-5)  # the table keeps 6 decimals
    expected = (volts < low) | (volts > high)
    assert expected.sum() > 10
    np.testing.assert_array_equal(out.beyond_learnt.to_numpy()[clear] == 1, expected[clear])
    assert summary["samples_beyond_learnt"] == out.beyond_learnt.sum()
    said = [e for _, e in summary["events"] if e.startswith("beyond the learnt voltages")]
    assert len(said) == _excursions(out.beyond_learnt.to_numpy() == 1, config.signature_window_samples) >= 1
    assert f"outside the {low:.3f} to {high:.3f} V of the learnt sessions" in said[0]
    report = session_report(model, out, recording.angle_deg.to_numpy())
    assert report.samples_beyond_learnt.sum() == out.beyond_learnt.sum()
    # The same recording unscaled stays within what the model learnt (the test recording of a learnt session).
    (tmp_path / "again").mkdir()
    summary, out = _live(model, load_study(small_study).test["2"], tmp_path / "again", seconds=5.0)
    assert summary["samples_beyond_learnt"] == 0 == out.beyond_learnt.sum()


def test_a_routed_model_checks_the_voltages_of_the_expert_that_reads(routed, tmp_path):
    """For driftlib the range is the reading expert's session's, and it follows the router's swaps."""
    study, model = routed
    session = LiveSession(model, reader=None, out=tmp_path / "live.csv", progress=False)
    for k in (0, len(model.sessions) - 1):
        session.router.session = k
        low, high = session._reader_range_v()
        volts = model.sessions[k].train_voltage_v
        span = volts.max() - volts.min()
        assert (low, high) == pytest.approx((volts.min() - 0.05 * span, volts.max() + 0.05 * span))
    with pytest.raises(ValueError, match="beyond_learnt_margin must be >= 0"):
        LiveConfig(beyond_learnt_margin=-0.1)

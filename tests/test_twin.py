import filecmp
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from driftlib import twin
from driftlib.hysteresis import cycle_areas_v_deg, loop_area_v_deg, split_cycles
from driftlib.study import load_study
from tests.conftest import ROOT

QUIET = replace(
    twin.TwinConfig(),
    electronics=replace(twin.ElectronicsConfig(), noise_v=0.0, random_walk_v_per_sqrt_s=0.0,
                        pressure_noise_bar=0.0),
    camera=replace(twin.CameraConfig(), pixel_noise_px=0.0),
)
STILL = twin.Restart(offset_v=0.0, sensitivity_v_per_deg=0.0065, leak_time_constant_s=1200.0,
                     hysteresis_width_deg=4.0, release_lag_s=0.55, silicone_coupling=0.2,
                     drift_rate_v_per_s=0.0, rest_offset_deg=0.0)


def _files(folder):
    return sorted(p.relative_to(folder) for p in folder.rglob("*") if p.is_file())


def test_cli_same_seed_same_bytes_other_seed_other_study(tmp_path):
    for name, seed in (("a", 5), ("b", 5), ("c", 6)):
        subprocess.run([sys.executable, "-m", "driftlib", "twin", "--out", str(tmp_path / name),
                        "--seed", str(seed), "--experiments", "3"], check=True, cwd=ROOT)
    files = _files(tmp_path / "a")
    assert len(files) == 7  # study.json + 3 train + 3 test
    match, mismatch, errors = filecmp.cmpfiles(tmp_path / "a", tmp_path / "b", files, shallow=False)
    assert not mismatch and not errors
    assert (tmp_path / "a" / "train" / "0.txt").read_bytes() != (tmp_path / "c" / "train" / "0.txt").read_bytes()


def test_cli_simulates_the_rig_at_another_sample_rate(tmp_path):
    subprocess.run([sys.executable, "-m", "driftlib", "twin", "--out", str(tmp_path), "--scenario", "small",
                    "--sample-rate-hz", "90"], check=True, cwd=ROOT)
    study = load_study(tmp_path)
    assert study.meta.sample_rate_hz == 90.0
    times = study.train["0"].time_s.to_numpy()
    assert len(times) == 1200 and abs(np.median(np.diff(times)) - 1 / 90) < 1e-3  # 400 samples at 30 Hz: 13.3 s


def test_committed_default_study_regenerates_byte_for_byte(tmp_path):
    committed = ROOT / "data" / "default"
    subprocess.run([sys.executable, "-m", "driftlib", "twin", "--out", str(tmp_path), "--seed", "0"],
                   check=True, cwd=ROOT)
    files = _files(committed)
    assert files == _files(tmp_path) and len(files) == 19
    _, mismatch, errors = filecmp.cmpfiles(committed, tmp_path, files, shallow=False)
    assert not mismatch and not errors, mismatch


def test_rest_at_zero_pressure():
    rec = twin.simulate_recording(STILL, QUIET, rng_seed=1)
    at_rest = rec["pressure_extra_bar"].to_numpy() == 0.0
    # At zero pressure the tip settles at its rest pose plus the play that the
    # hysteresis leaves after unloading: the mean play radius, width / 4.
    assert at_rest.sum() > 100
    residual_deg = STILL.rest_offset_deg + STILL.hysteresis_width_deg / 4
    angle = rec["angle_deg"].to_numpy()
    assert angle[at_rest].min() == pytest.approx(residual_deg, abs=0.05)
    # Vented, the tip relaxes towards that pose without overshooting it or turning back.
    stretches = np.split(np.arange(len(angle)), np.flatnonzero(np.diff(at_rest.astype(int))) + 1)
    for idx in (s for s in stretches if at_rest[s[0]] and len(s) > 5):
        assert (np.diff(angle[idx]) <= 1e-6).all()
        assert angle[idx].min() >= residual_deg - 0.05


def test_undershoot_after_release():
    rec = twin.simulate_recording(STILL, QUIET, rng_seed=2)
    v, angle = rec["voltage_v"].to_numpy(), rec["angle_deg"].to_numpy()
    cycles = split_cycles(angle)
    assert len(cycles) >= 8
    checked = 0
    for start, stop in cycles[:-1]:  # the record may end in the middle of the last pulse
        peak = start + int(np.argmax(angle[start:stop]))
        if angle[peak] > 30:  # the dip scales with the pulse; small ones drown in a count
            assert v[peak:stop].min() < -0.005, "voltage should dip below zero after each release"
            checked += 1
    assert checked >= 3


def test_loops_run_counter_clockwise():
    rec = twin.simulate_recording(STILL, QUIET, rng_seed=3)
    v, angle = rec["voltage_v"].to_numpy(), rec["angle_deg"].to_numpy()
    assert loop_area_v_deg(v, angle) > 0
    signed = [np.trapezoid(v[s:e], x=angle[s:e]) for s, e in split_cycles(angle)]
    assert all(area > 0 for area in signed)
    assert (cycle_areas_v_deg(v, angle) > 0).all()


def test_more_hysteresis_gives_more_loop_area():
    areas = [loop_area_v_deg(*twin.simulate_recording(replace(STILL, hysteresis_width_deg=w), QUIET,
                                                      rng_seed=4)[["voltage_v", "angle_deg"]].T.to_numpy())
             for w in (1.0, 4.0, 8.0)]
    assert areas[0] < areas[1] < areas[2]


def test_quantisation_step_is_one_adc_count():
    meta, train, _ = twin.simulate_study(twin.SCENARIOS["small"], seed=1)
    lsb = 3.3 / 4096
    v = train["0"]["voltage_v"].to_numpy()
    counts = v / lsb
    assert np.allclose(counts, np.round(counts), atol=2e-3)  # written with 6 decimals
    assert np.diff(np.unique(np.round(counts))).min() == 1


def test_time_increases_and_sample_rate_is_about_30_hz():
    _, train, _ = twin.simulate_study(twin.SCENARIOS["small"], seed=2)
    dt = np.diff(train["1"]["time_s"].to_numpy())
    assert (dt > 0).all() and 1 / np.median(dt) == pytest.approx(30.0, rel=0.02)


def test_restarts_change_the_rig():
    ranges = twin.RestartRanges()
    states = [twin.draw_restart(twin.TwinConfig(), s) for s in range(40)]
    prebent = np.array([s.rest_offset_deg >= ranges.shifted_rest_offset_deg[0] for s in states])
    gain = np.where(prebent, ranges.pretension_sensitivity_gain, 1.0)
    sens = np.array([s.sensitivity_v_per_deg for s in states]) / gain
    lo, hi = ranges.sensitivity_v_per_deg
    assert ((sens >= lo) & (sens <= hi)).all() and np.ptp(sens) > 0.3 * (hi - lo)
    assert 0 < prebent.sum() < len(states)


def test_a_prebent_finger_has_narrower_play_and_a_quicker_release():
    ranges = twin.RestartRanges()
    states = [twin.draw_restart(twin.TwinConfig(), s) for s in range(200)]
    prebent = [s for s in states if s.rest_offset_deg >= ranges.shifted_rest_offset_deg[0]]
    k = ranges.pretension_hysteresis_factor
    assert prebent
    assert all(s.release_lag_s <= k * ranges.release_lag_s[1] for s in prebent)
    assert all(s.hysteresis_width_deg <= k * ranges.hysteresis_width_deg[1] for s in prebent)


def test_the_tip_returns_slower_than_it_bends():
    """Loading lag short, release lag long: the voltage is back near rest while the tip is still bent."""
    rec = twin.simulate_recording(replace(STILL, silicone_coupling=0.0), QUIET, rng_seed=5)
    v, angle = rec["voltage_v"].to_numpy(), rec["angle_deg"].to_numpy()
    checked = 0
    for start, stop in split_cycles(angle)[1:-1]:
        peak = start + int(np.argmax(angle[start:stop]))
        if angle[peak] < 40:
            continue
        checked += 1
        released = peak + int(np.flatnonzero(v[peak:stop] < 0.01)[0])
        assert angle[released] > 0.15 * angle[peak]
        # ... and on the way up the voltage follows the angle closely (a straight loading branch).
        up = slice(start, peak)
        assert np.corrcoef(v[up], angle[up])[0, 1] > 0.97
    assert checked >= 2


def test_fewer_than_two_experiments_is_refused():
    with pytest.raises(ValueError, match="at least 2"):
        twin.simulate_study(twin.TwinConfig(n_experiments=1))

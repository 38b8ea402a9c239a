"""The twin must stay inside the published ranges for seeds nobody tuned on."""
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from driftlib import calibration
from driftlib.twin import PiezoConfig, TwinConfig, simulate_study, with_sample_rate
from tests.conftest import SHARED

REFERENCE = SHARED / "reference"


@pytest.mark.parametrize("seed", [0, 101, 202, 303])
def test_twin_inside_accepted_ranges(seed):
    _, train, test = simulate_study(TwinConfig(), seed=seed)
    for recordings in (train, test):
        stats = calibration.study_statistics(recordings)
        assert calibration.out_of_range(stats) == []
        assert stats.lowest_area.sum() == 1


def test_published_ranges_sit_inside_accepted_ones():
    for key, (lo, hi) in calibration.PUBLISHED.items():
        alo, ahi = calibration.ACCEPTED[key]
        assert alo <= lo + 1e-4 and hi - 1e-4 <= ahi, key


@pytest.mark.skipif(not REFERENCE.is_dir(), reason=f"reference figures not found at {REFERENCE}")
def test_twin_programme_matches_the_digitised_fig5():
    reference = calibration.reference_statistics(REFERENCE)
    assert len(reference) == 9
    lo_pulses, hi_pulses = reference.pulses.min(), reference.pulses.max()
    assert (lo_pulses, hi_pulses) == calibration.PUBLISHED["pulses"]
    for seed in (11, 12, 13):
        _, _, test = simulate_study(TwinConfig(), seed=seed)
        stats = calibration.study_statistics(test)
        assert stats.pulses.between(lo_pulses, hi_pulses).all()
        # Peaks and resting angles within the figure's range, with 15 % slack.
        assert stats.peak_max_deg.max() <= 1.15 * reference.peak_max_deg.max()
        assert stats.peak_max_deg.min() >= 0.85 * reference.peak_max_deg.min()
        assert stats.rest_angle_deg.max() <= 1.15 * reference.rest_angle_deg.max()


def test_reference_check_reports_skip_reason_when_absent(tmp_path):
    with pytest.raises(FileNotFoundError):
        calibration.reference_statistics(tmp_path)


# --- shape targets ---------------------------------------------------------


def _triangles(rise=55, fall=55, rest=25, heights=(20, 40, 60, 80, 40, 20), lead_v=0.0):
    """Angle pulses of known shape; voltage proportional to a shifted copy of the angle."""
    angle = np.concatenate([np.concatenate([np.linspace(0, h, rise, endpoint=False),
                                            np.linspace(h, 0, fall, endpoint=False), np.zeros(rest)])
                            for h in heights]) + 1.0
    voltage = 0.006 * (angle - 1.0) + lead_v
    return pd.DataFrame({"angle_deg": angle, "voltage_v": voltage})


def test_pulse_shapes_measure_known_triangles():
    shapes = calibration.pulse_shapes(_triangles(rise=60, fall=40, rest=30))
    assert len(shapes) == 4  # the first and last pulses are cut by the record's ends
    assert np.allclose(shapes.rise_samples, 0.8 * 60, atol=1.5)
    assert np.allclose(shapes.fall_samples, 0.8 * 40, atol=1.5)
    # Voltage a function of the angle: no loop, no lead, and the release at rest.
    assert np.allclose(shapes[["width_25", "width_50", "width_75"]], 0.0, atol=0.01)
    assert (shapes.lead_at_peak_samples == 0).all()
    assert (shapes.release_deg < 2.5).all()


def test_shape_statistics_see_a_saturating_wire():
    frame = _triangles(heights=(20, 40, 60, 80, 100, 110, 40, 20))
    linear = calibration.shape_statistics(frame)
    assert 0.95 < linear["slope_ratio"] < 1.05
    frame["voltage_v"] = 0.3 * np.tanh(frame["voltage_v"] / 0.3)
    assert calibration.shape_statistics(frame)["slope_ratio"] < 0.8


def test_shape_durations_are_counted_at_30_hz_whatever_the_rate():
    """The same finger sampled at 90 Hz gives the 30 Hz numbers (its raw counts are three times as large)."""
    config = TwinConfig(n_experiments=3)
    meta, at_30_hz, _ = simulate_study(config, seed=11)
    _, at_90_hz, _ = simulate_study(with_sample_rate(config, 90.0), seed=11)
    slow = calibration.shape_summary(at_30_hz, meta.base)
    fast = calibration.shape_summary(at_90_hz, meta.base, sample_rate_hz=90.0)
    for key in ("rise_samples", "fall_samples", "rest_samples", "period_samples_low", "period_samples_high",
                "lead_xcorr_samples", "lead_at_peak_samples"):
        assert fast[key] == pytest.approx(slow[key], rel=0.15), key
    # Analysed at 30 Hz, a 90 Hz recording's counts are three times as large, and its clock says so.
    frame = at_90_hz["0"]
    with pytest.warns(UserWarning, match=r"time_s says 89\.\d+ Hz, but it is analysed at 30 Hz"):
        raw = calibration.shape_statistics(frame)["rise_samples"]
    assert raw == pytest.approx(3 * calibration.shape_statistics(at_30_hz["0"])["rise_samples"], rel=0.15)
    with pytest.raises(ValueError, match="sample_rate_hz must be a positive number, got 0"):
        calibration.pulse_shapes(frame, 0)


def test_the_old_saturating_wire_misses_the_slope_target():
    """The statistic catches the first calibration's wire, which flattened above 50 deg."""
    config = replace(TwinConfig(), piezo=PiezoConfig(strain_saturation_deg=50.0))
    meta, train, _ = simulate_study(config, seed=0)
    assert any(m.startswith("slope_ratio") for m in calibration.shape_misses(train, meta.base))


def test_a_statistic_the_recordings_do_not_allow_is_not_measurable_not_a_miss_by_value():
    """Pulses that never pass 50 deg have no slope above it: said so, not printed as 'nan, accepted [...]'."""
    low = {"0": _triangles(heights=(20, 30, 40, 45, 30, 20)), "1": _triangles(heights=(25, 35, 44, 30))}
    misses = calibration.shape_misses(low, base="0")
    assert "slope_above_mv_per_deg: not measurable on these recordings (published about 4.3 mV/deg)" in misses
    assert not any("nan" in m for m in misses), misses
    # A measured value outside its band is still given with the band (these loops have no width).
    assert any(m.startswith("width_50 = ") and "accepted [0.4, 0.72]" in m for m in misses), misses


def test_shape_table_has_every_target_and_the_published_value():
    meta, train, _ = simulate_study(TwinConfig(), seed=0)
    table = calibration.shape_table(train, meta.base)
    assert list(table.statistic) == [t.summary for t in calibration.SHAPE_TARGETS]
    assert table.published.str.len().gt(0).all()
    assert table.study.notna().all()


FRESH_SEEDS = (101, 202, 303, 404)  # chosen before the second calibration; never tuned on one by one


def _shape_misses(seed):
    meta, train, test = simulate_study(TwinConfig(), seed=seed)
    out = []
    for split, recordings in (("train", train), ("test", test)):
        table = calibration.shape_table(recordings, meta.base)
        out += [(split, s) for s in table.statistic[~table.met] if s not in calibration.SPREAD_TARGETS]
    return out


def test_default_study_meets_every_shape_target():
    assert _shape_misses(0) == []


@pytest.mark.parametrize("seed", FRESH_SEEDS)
def test_fresh_seeds_miss_at_most_three_shape_targets(seed):
    misses = _shape_misses(seed)
    assert sum(split == "train" for split, _ in misses) <= 3, misses
    assert sum(split == "test" for split, _ in misses) <= 3, misses


def test_shape_targets_hold_for_most_of_forty_seeds():
    """Rates over seeds 100-139, among the seeds the second calibration was tuned on (the README's
    rates on held-out seeds 700-739 are lower for some targets); the first calibration met
    slope_ratio, rest_samples, shallow_fraction and q1_nonnegative_fraction in none of them."""
    runs = (simulate_study(TwinConfig(), seed=s) for s in range(100, 140))
    rates = calibration.shape_target_rates((train, meta.base) for meta, train, _ in runs).set_index("statistic")
    base_rest = rates.loc["base_rest_angle_deg", "met_fraction"]
    rates = rates.drop(index="base_rest_angle_deg")
    low = rates[rates.met_fraction < np.where(rates.kind == "shape", 0.6, 0.75)]
    assert low.empty, low
    # The base rests pre-bent only when the least hysteretic restart is one seated pre-bent.
    assert base_rest >= 0.25

import numpy as np
import pytest

from driftlib import hysteresis


def _ellipse(a, b, turns=1, n=4001, clockwise=False):
    s = np.linspace(0, 2 * np.pi * turns, n)
    if clockwise:
        s = -s
    return a * np.cos(s), b * np.sin(s)


def test_loop_area_of_known_ellipses():
    v, theta = _ellipse(0.1, 30.0)
    assert hysteresis.loop_area_v_deg(v, theta) == pytest.approx(np.pi * 0.1 * 30.0, rel=1e-5)
    v, theta = _ellipse(0.1, 30.0, turns=3)
    assert hysteresis.loop_area_v_deg(v, theta) == pytest.approx(3 * np.pi * 3.0, rel=1e-5)
    # Clockwise loops (voltage lagging the angle) give a negative signed area.
    v, theta = _ellipse(0.1, 30.0, clockwise=True)
    assert hysteresis.loop_area_v_deg(v, theta) == pytest.approx(-np.pi * 3.0, rel=1e-5)


def test_shoelace_of_a_square():
    assert hysteresis.shoelace_area([0, 1, 1, 0], [0, 0, 2, 2]) == pytest.approx(2.0)


def _pulses(areas_scale=(1.0, 2.0, 3.0), n=200):
    """Angle pulses 0 -> 60*k -> 0 with a voltage that leads by a phase."""
    v, a = [], []
    for k in areas_scale:
        s = np.linspace(0, 2 * np.pi, n, endpoint=False)
        a.append(30 * k * (1 - np.cos(s)))
        v.append(0.1 * k * (1 - np.cos(s + 0.3)))
    return np.concatenate(v), np.concatenate(a)


def test_split_cycles_and_cycle_areas():
    v, a = _pulses()
    cycles = hysteresis.split_cycles(a)
    assert len(cycles) == 3
    areas = hysteresis.cycle_areas_v_deg(v, a)
    # Each loop is an ellipse-like curve scaling with k^2.
    assert areas[1] / areas[0] == pytest.approx(4.0, rel=0.05)
    assert areas[2] / areas[0] == pytest.approx(9.0, rel=0.05)


def test_max_gap_is_zero_without_hysteresis_and_positive_with_it():
    s = np.linspace(0, 2 * np.pi, 300, endpoint=False)
    a = np.tile(30 * (1 - np.cos(s)), 2)
    assert hysteresis.max_gap_percent(0.002 * a, a) == pytest.approx(0.0, abs=1e-9)
    v, a = _pulses((1.0, 1.0))
    assert 5 < hysteresis.max_gap_percent(v, a) < 60


def test_select_base_and_table(small_study):
    from driftlib.study import load_study

    study = load_study(small_study)
    table = hysteresis.hysteresis_table(study.train)
    base = table.loc[table.loop_area_v_deg.idxmin(), "experiment"]
    assert hysteresis.select_base(study.train) == base == study.meta.base
    assert table.is_base.sum() == 1
    assert (table.loop_area_v_deg > 0).all()  # counter-clockwise loops


def test_base_is_the_smallest_loop_in_magnitude_and_a_named_base_is_kept(small_study):
    import numpy as np
    import pandas as pd

    from driftlib import hysteresis
    from driftlib.study import load_study

    s = np.linspace(0, 2 * np.pi, 400)
    # A sensor whose voltage falls as it bends draws its loops clockwise: negative area.
    loops = {"small": (0.2 * np.cos(s), np.sin(s)), "large_clockwise": (-np.cos(s), np.sin(s))}
    recordings = {k: pd.DataFrame({"voltage_v": v, "angle_deg": a}) for k, (v, a) in loops.items()}
    assert hysteresis.loop_area_v_deg(*loops["large_clockwise"]) < 0
    assert hysteresis.select_base(recordings) == "small"
    study = load_study(small_study)
    study.meta.base = None
    assert hysteresis.ensure_base(study) == hysteresis.select_base(study.train)
    other = next(e for e in study.meta.experiments if e != study.meta.base)
    study.meta.base = other
    assert hysteresis.ensure_base(study) == other and study.tasks()[0] == other


def test_cycles_are_split_at_the_same_pulses_at_a_low_sample_rate(tmp_path):
    """Before: 40 samples between peaks at any rate, 6.7 s at 6 Hz, so about every other pulse was missed."""
    from driftlib.study import load_study
    from driftlib.twin import TwinConfig, simulate_study, with_sample_rate

    counts = {}
    for rate in (30.0, 6.0):
        simulate_study(with_sample_rate(TwinConfig(n_experiments=2, n_samples=1600), rate), seed=4,
                       out=tmp_path / str(rate))
        study = load_study(tmp_path / str(rate))
        counts[rate] = list(hysteresis.hysteresis_table(study.train, rate)["cycles"])
    assert counts[6.0] == counts[30.0] and min(counts[30.0]) >= 10

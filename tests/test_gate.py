import numpy as np
import pytest

from driftlib.gate import WassersteinGate, calibrate_threshold
from driftlib.study import load_study
from tests.conftest import ROOT


def test_gate_logs_every_decision():
    rng = np.random.default_rng(1)
    gate = WassersteinGate(threshold=0.001, window=100)
    a = rng.normal(0.0, 0.1, 300)
    gate.remember(a)
    gate.remember(a + 0.05)
    decision = gate.update(a[:100] + 0.0002)
    assert not decision.drift_detected and len(decision.distances) == 2
    assert decision.distances[0] < 0.001 < decision.distances[1]
    assert gate.update(a + 0.2).drift_detected and len(gate.log) == 2


def test_calibrated_threshold_is_near_the_authors_and_scales_with_units():
    study = load_study(ROOT / "data" / "default")
    volts = {e: study.train[e].voltage_v.to_numpy() for e in study.meta.experiments}
    threshold = calibrate_threshold(volts)
    assert threshold == pytest.approx(0.0005, rel=0.1)
    counts = {e: v * 4096 / 3.3 for e, v in volts.items()}
    assert calibrate_threshold(counts) == pytest.approx(threshold * 4096 / 3.3)
    # With it, every restart of the default study is adapted to.
    for e in study.meta.experiments:
        gate = WassersteinGate(threshold=threshold,
                               buffered=[v[:200] for x, v in volts.items() if x != e])
        assert gate.update(volts[e]).drift_detected


def test_calibration_needs_two_experiments():
    with pytest.raises(ValueError, match="at least 2"):
        calibrate_threshold({"0": np.zeros(10)})

"""The twin must stay inside the published ranges for seeds nobody tuned on."""
import pytest

from driftlib import calibration
from driftlib.twin import TwinConfig, simulate_study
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

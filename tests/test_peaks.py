"""Pulse peaks that do not depend on the order numpy's sort leaves equal values in (driftlib.peaks)."""
import numpy as np
import pytest
from scipy.signal import find_peaks

from driftlib.peaks import separated_peaks
from tests.conftest import python_output


@pytest.mark.parametrize("seed", range(40))
def test_without_equal_maxima_the_peaks_are_scipys(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(50, 3000))
    x = np.cumsum(rng.normal(size=n)) + rng.normal(size=n) * rng.uniform(0, 3)
    distance = float(rng.uniform(1, 200))
    prominence = None if seed % 3 == 0 else float(rng.uniform(0, 5))
    expected, _ = find_peaks(x, distance=distance, prominence=prominence)
    np.testing.assert_array_equal(separated_peaks(x, distance, prominence), expected)


def test_a_distance_below_one_sample_is_refused():
    with pytest.raises(ValueError, match="distance must be at least 1 sample, got 0.5"):
        separated_peaks(np.zeros(10), 0.5)


@pytest.mark.parametrize("x", [np.zeros(700), np.linspace(0.0, 0.3, 700), np.array([])])
def test_a_recording_without_a_local_maximum_has_no_peaks_and_a_signature_without_levels(x):
    """A silent sensor or a still finger: find_peaks' empty answer, not an error (the live gate sees such windows)."""
    from driftlib.signature import signature

    assert len(separated_peaks(x, 30, 0.5)) == len(find_peaks(x, distance=30, prominence=0.5)[0]) == 0
    if len(x):
        sig = signature(x)
        assert len(sig.levels[0]) == 0 and np.isnan(sig.period_samples)


def test_a_single_local_maximum_is_kept():
    np.testing.assert_array_equal(separated_peaks(np.array([0.0, 1.0, 0.0]), 30, 0.5), [1])


def _pulses_with_flat_tops(centres, top_samples, n=1600, seed=0):
    """Triangular pulses of height 1 with flat tops, read by an ADC of 1/64 steps with noise of about a step."""
    t = np.arange(n)
    x = np.zeros(n)
    for c in centres:
        x = np.maximum(x, np.clip(1.0 - (np.abs(t - c) - top_samples / 2) / 60.0, 0.0, 1.0))
    noisy = x + np.random.default_rng(seed).normal(0, 0.6 / 64, n)
    return np.minimum(np.round(noisy * 64), 64) / 64  # the ADC's full scale: every top reads the same code


def test_a_flat_top_wider_than_the_distance_but_not_twice_is_one_peak_near_its_middle():
    """Keeping a top's first or last maximum (a stable sort) would split each top into two pulses."""
    centres = [300, 800, 1300]
    x = _pulses_with_flat_tops(centres, top_samples=60)
    peaks = separated_peaks(x, distance=40, prominence=0.5)
    assert len(peaks) == 3
    assert np.all(np.abs(peaks - centres) <= 10)  # a sixth of the top: the noise moves its ends
    tops = x == x.max()
    assert tops.sum() > 100  # many equal maxima: the case the rule is for


def _two_equal_tops() -> np.ndarray:
    """1300 samples of quantised noise (a local maximum every few samples) and two pulses; the first has two
    equal tops 4 samples apart (304 and 308), as one of Berkeley 2.27's recordings has."""
    rng = np.random.default_rng(4)
    x = np.round(rng.normal(0, 0.02, 1300), 2)
    for centre in (304, 950):
        x[centre - 40:centre + 41] += 1.0 - np.abs(np.arange(-40, 41)) / 40
    x[304] = x[308] = np.round(x.max() + 0.1, 2)
    return x


PERIODS = ("import driftlib, numpy as np; from scipy.signal import find_peaks; "
           "from driftlib.kernels import numpy_simd; from driftlib.peaks import separated_peaks; "
           "from driftlib.signature import SignatureConfig, signature; from tests.test_peaks import _two_equal_tops; "
           "x = _two_equal_tops(); "
           "print(numpy_simd(), find_peaks(x, distance=30, prominence=0.5)[0][0], separated_peaks(x, 30, 0.5)[0], "
           "signature(x, SignatureConfig(min_pulse_samples=30)).period_samples)")


def test_two_equal_tops_give_one_period_whichever_sort_numpy_runs():
    """The top's two maxima are equally near its middle (306): the later is kept, so the period is 949 - 308.

    ``find_peaks`` keeps whichever ``np.argsort`` puts last: with numpy's AVX2 sort the earlier (304), with
    its AVX-512 sort the later (308). The run with numpy's own choice of code takes its AVX-512 sort where
    the CPU has it, so there the test also shows the case is one where the sorts differ.
    """
    pinned = python_output(PERIODS, ("NPY_DISABLE_CPU_FEATURES", "NPY_ENABLE_CPU_FEATURES")).split()
    native = python_output(PERIODS, ("NPY_DISABLE_CPU_FEATURES", "NPY_ENABLE_CPU_FEATURES"),
                  NPY_DISABLE_CPU_FEATURES="").split()
    assert pinned[2:] == native[2:] == ["308", "641.0"]
    if native[0] in ("X86_V4", "AVX512_ICL", "AVX512_SPR"):  # numpy runs its AVX-512 code here
        assert (pinned[1], native[1]) == ("304", "308")

import numpy as np
import pytest

from driftlib import metrics

R = np.array([[2.0, 10.0, 12.0, 9.0],
              [3.0, 2.0, 11.0, 8.0],
              [2.5, 4.0, 1.0, 7.0],
              [4.0, 3.0, 2.0, 1.5]])
RANDOM = np.array([20.0, 20.0, 20.0, 20.0])


def test_bwt_by_hand():
    # After task 3: (4-2) + (3-2) + (2-1) over 3 tasks.
    assert metrics.bwt(R) == pytest.approx(4.0 / 3.0)
    per_task = metrics.bwt_per_task(R)
    assert np.isnan(per_task[0])
    assert per_task[1] == pytest.approx(3.0 - 2.0)
    assert per_task[2] == pytest.approx(((2.5 - 2.0) + (4.0 - 2.0)) / 2)


def test_bwt_is_negative_when_later_tasks_help():
    improving = np.array([[5.0, 9.0], [3.0, 1.0]])
    assert metrics.bwt(improving) == pytest.approx(-2.0)


def test_fwt_by_hand():
    per_task = metrics.fwt_per_task(R, RANDOM)
    assert np.isnan(per_task[0])
    assert per_task[1:].tolist() == [10.0 - 20.0, 11.0 - 20.0, 7.0 - 20.0]
    assert metrics.fwt(R, RANDOM) == pytest.approx((-10.0 - 9.0 - 13.0) / 3)


def test_forgetting_by_hand():
    # task 0: final 4 - best 2; task 1: final 3 - best 2; task 2: final 2 - best 1; last: 0.
    assert metrics.forgetting(R).tolist() == [2.0, 1.0, 1.0, 0.0]
    never_worse = np.array([[3.0, 9.0], [1.0, 1.0]])
    assert metrics.forgetting(never_worse).tolist() == [0.0, 0.0]


def test_r2():
    truth = np.array([1.0, 2.0, 3.0, 4.0])
    assert metrics.r2_score(truth, truth) == 1.0
    assert metrics.r2_score(np.full(4, 2.5), truth) == pytest.approx(0.0)


def test_rejects_non_square():
    with pytest.raises(ValueError, match="square RMSE matrix"):
        metrics.bwt(np.zeros((2, 3)))

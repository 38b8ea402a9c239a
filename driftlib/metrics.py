"""Continual-learning metrics written for an error (RMSE) instead of an accuracy.

``R[i][j]`` is the RMSE (deg) on the test recording of task j after training
on task i (tasks 0..T-1, task 0 the base). With an error, *lower is better*,
so the signs read the other way round from the accuracy versions:

- **BWT** (paper Eq. 2) = mean over j < T-1 of ``R[T-1][j] - R[j][j]``.
  Negative: learning later tasks *reduced* the error on earlier ones
  (positive backward transfer); positive: it increased it.
  :func:`bwt_per_task` gives the same quantity at the end of each task t,
  ``mean_{j<t} R[t][j] - R[j][j]`` (the paper's Fig. 6).
- **FWT** (Eq. 3) = mean over j >= 1 of ``R[j-1][j] - a'_j``, with ``a'_j`` the
  RMSE of a randomly initialised network on task j. Negative: what was
  learnt before task j already helps on it.
- **Forgetting** (Eq. 4) of task j = ``R[T-1][j] - min_{j<=i<T-1} R[i][j]``:
  how much worse the final model is on j than the best it ever was after
  learning it. Never negative; zero for the last task.

Example
-------
>>> import numpy as np
>>> R = np.array([[1.0, 9.0, 9.0],
...               [2.0, 1.0, 8.0],
...               [1.5, 3.0, 1.0]])
>>> round(bwt(R), 3)           # ((1.5 - 1) + (3 - 1)) / 2
1.25
>>> round(fwt(R, np.array([10.0, 10.0, 10.0])), 3)   # ((9 - 10) + (8 - 10)) / 2
-1.5
>>> forgetting(R).tolist()     # task 0: 1.5 - 1, task 1: 3 - 1, last task 0
[0.5, 2.0, 0.0]
"""
from __future__ import annotations

import numpy as np

__all__ = ["bwt", "bwt_per_task", "fwt", "fwt_per_task", "forgetting", "r2_score"]


def _check(R):
    R = np.asarray(R, float)
    if R.ndim != 2 or R.shape[0] != R.shape[1] or R.shape[0] < 2:
        raise ValueError(f"expected a square RMSE matrix of at least 2 tasks, got shape {R.shape}")
    return R


def bwt_per_task(R) -> np.ndarray:
    """BWT at the end of each task t (NaN for t = 0, where it is undefined)."""
    R = _check(R)
    out = np.full(len(R), np.nan)
    for t in range(1, len(R)):
        out[t] = np.mean(R[t, :t] - np.diag(R)[:t])
    return out


def bwt(R) -> float:
    """Backward transfer after the last task (Eq. 2, RMSE version; negative is good)."""
    return float(bwt_per_task(R)[-1])


def fwt_per_task(R, random_rmse) -> np.ndarray:
    """``R[j-1][j] - a'_j`` per task (NaN for task 0, which nothing precedes)."""
    R = _check(R)
    a = np.asarray(random_rmse, float)
    out = np.full(len(R), np.nan)
    out[1:] = R[np.arange(len(R) - 1), np.arange(1, len(R))] - a[1:]
    return out


def fwt(R, random_rmse) -> float:
    """Forward transfer (Eq. 3, RMSE version; negative is good)."""
    return float(np.nanmean(fwt_per_task(R, random_rmse)))


def forgetting(R) -> np.ndarray:
    """Forgetting per task (Eq. 4, RMSE version): final error minus best error since learning it."""
    R = _check(R)
    T = len(R)
    out = np.zeros(T)
    for j in range(T - 1):
        out[j] = R[T - 1, j] - R[j:T - 1, j].min()
    return np.maximum(out, 0.0)


def r2_score(pred, truth) -> float:
    """Coefficient of determination, 1 - SS_res / SS_tot."""
    pred, truth = np.asarray(pred, float), np.asarray(truth, float)
    ss_tot = np.sum((truth - truth.mean()) ** 2)
    return float(1.0 - np.sum((truth - pred) ** 2) / ss_tot) if ss_tot > 0 else float("nan")

"""A validation split inside the training recordings, for choosing hyperparameters.

Test recordings are for the final numbers only. To choose a setting (EWC's
penalty weight, say), :func:`holdout_tasks` cuts every task's *training*
recording in two: the first ``1 - fraction`` trains, the last ``fraction``
plays the part of the test recording. :func:`sweep` runs a method for each
candidate setting on those tasks and reports the mean final RMSE on the
drifted tasks (1..) and on the base.

Example
-------
>>> import numpy as np
>>> from driftlib.strategies import Task
>>> t = Task("0", np.arange(10.0), np.arange(10.0), np.zeros(3), np.zeros(3))
>>> v = holdout_tasks([t], fraction=0.3)[0]
>>> v.train_voltage_v.tolist(), v.test_voltage_v.tolist()
([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0], [7.0, 8.0, 9.0])
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from .strategies import SharedModels, Task, TrainingConfig, TrialSeeds

__all__ = ["holdout_tasks", "sweep"]


def holdout_tasks(tasks: list[Task], fraction: float = 0.25) -> list[Task]:
    """Tasks whose test recording is the last ``fraction`` of their training recording."""
    if not 0 < fraction < 1:
        raise ValueError(f"fraction must be in ]0, 1[, got {fraction!r}")
    out = []
    for t in tasks:
        cut = int(round(len(t.train_angle_deg) * (1 - fraction)))
        out.append(Task(t.experiment, t.train_voltage_v[:cut], t.train_angle_deg[:cut],
                        t.train_voltage_v[cut:], t.train_angle_deg[cut:]))
    return out


def sweep(make_method, values, tasks: list[Task], config: TrainingConfig, seed: int = 0,
          trials: int = 1, fraction: float = 0.25, progress=print) -> pd.DataFrame:
    """``make_method(value)`` for each value, on :func:`holdout_tasks`; one row per value and trial."""
    held = holdout_tasks(tasks, fraction)
    rows = []
    for trial in range(trials):
        shared = SharedModels(held, config, TrialSeeds(seed, trial))
        for value in values:
            res = make_method(value).run(held, config, shared, lambda m: None)
            final = res.rmse_matrix[-1]
            rows.append({"value": value, "trial": trial, "drifted_rmse": float(np.mean(final[1:])),
                         "base_rmse": float(final[0])})
            progress(f"value {value!r}, trial {trial}: drifted {rows[-1]['drifted_rmse']:.2f}, "
                     f"base {rows[-1]['base_rmse']:.2f}")
    return pd.DataFrame(rows)

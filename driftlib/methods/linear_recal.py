"""``linear_recal``: a per-session linear map after the base model, from one labelled cycle."""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..network import predict
from ..strategies import MethodResult, rmse_deg
from .base import Method
from .registry import register

__all__ = ["LinearRecalibration"]


@dataclass(frozen=True)
class LinearRecalibration(Method):
    """The naive model followed by ``a * angle + b``, refitted on the first cycle of each session.

    Source: the field's two-point / linear recalibration of a drifted sensor
    (gain and offset), as done after re-applying a strain sensor. After a
    restart the first ``calibration_samples`` labelled samples of the new
    training recording fit (a, b) by least squares against the naive
    model's reading; the map replaces the previous session's (one model
    serves every session, as for the paper's methods). Labels:
    ``calibration_samples`` per new session (200: one 6.7 s cycle), counted
    at 30 Hz: at another rate the same duration
    (:meth:`~driftlib.strategies.TrainingConfig.samples`; 600 at 90 Hz).
    """

    calibration_samples: int = 200

    name, label, color = "linear_recal", "Linear recal. (1 cycle)", "tab:pink"
    source = "linear (gain/offset) recalibration, standard practice"
    seconds_per_task_hint = 0.0

    def __post_init__(self):
        if not isinstance(self.calibration_samples, int) or self.calibration_samples < 2:
            raise ValueError("LinearRecalibration.calibration_samples must be an integer >= 2, "
                             f"got {self.calibration_samples!r}")

    def labelled_samples_per_session(self, config):
        return min(config.samples(self.calibration_samples), config.max_samples)

    def run(self, tasks, config, shared, progress):
        naive = shared.naive()
        readings = [predict(naive, t.test_voltage_v) for t in tasks]
        n, k = len(tasks), config.samples(self.calibration_samples)
        matrix = np.zeros((n, n))
        gain, offset = 1.0, 0.0
        seconds, labelled = [shared.seconds["naive"]], [len(tasks[0].train_angle_deg)]
        for t in range(n):
            if t > 0:
                start = time.perf_counter()
                x = predict(naive, tasks[t].train_voltage_v)[:k]
                y = np.asarray(tasks[t].train_angle_deg, float)[:k]
                design = np.column_stack([x, np.ones_like(x)])
                (gain, offset), *_ = np.linalg.lstsq(design, y, rcond=None)
                seconds.append(time.perf_counter() - start)
                labelled.append(len(y))
            matrix[t] = [rmse_deg(gain * r + offset, task.test_angle_deg) for r, task in zip(readings, tasks)]
        progress(f"{self.name}: {n - 1} sessions recalibrated, final mean RMSE {matrix[-1].mean():.2f} deg")
        return MethodResult(self.name, matrix, [gain * r + offset for r in readings],
                            list(shared.losses["naive"]), [], seconds, labelled)


LINEAR_RECAL = register(LinearRecalibration())

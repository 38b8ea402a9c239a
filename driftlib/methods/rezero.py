"""``rezero``: label-free re-zeroing of the sensor at rest."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..network import predict
from .base import InputCorrection
from .registry import register

__all__ = ["ReZero", "rest_level"]


def rest_level(naive, voltage_v, rest_quantile: float) -> np.ndarray:
    """The voltage at rest of a recording, found without the camera.

    The samples the naive model reads as the lowest ``rest_quantile`` of its
    angles are taken as the rest periods (the model is monotone enough in
    the voltage for an offset not to change which samples those are); the
    median voltage over them, per channel, is the rest level.
    """
    v = np.asarray(voltage_v, float)
    pred = predict(naive, v)
    at_rest = pred <= np.quantile(pred, rest_quantile)
    return np.median(v[at_rest], axis=0)


@dataclass(frozen=True)
class ReZero(InputCorrection):
    """The naive model, with each recording's rest offset moved back to the base session's.

    Source: the field's first fix for a restarted sensor: tare it at rest
    (offset removal; e.g. Thuruthel et al. 2019's recalibration discussion).
    Label-free: the rest level comes from the voltage alone (see
    :func:`rest_level`); 0 labelled samples per new session.

    rest_quantile : the fraction of a recording read as being at rest.
    """

    rest_quantile: float = 0.1

    name, label, color = "rezero", "Re-zero (label-free)", "tab:olive"
    source = "rest-offset removal (standard practice)"

    def __post_init__(self):
        if not 0 < self.rest_quantile < 1:
            raise ValueError(f"ReZero.rest_quantile must be in ]0, 1[, got {self.rest_quantile!r}")

    def reference(self, naive, base_task):
        return rest_level(naive, base_task.train_voltage_v, self.rest_quantile)

    def correct(self, naive, voltage_v, reference):
        v = np.asarray(voltage_v, float)
        return v - (rest_level(naive, v, self.rest_quantile) - reference)


REZERO = register(ReZero())

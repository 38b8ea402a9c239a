"""``ot_map``: label-free optimal-transport mapping of the signal onto the base's."""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import ot

from .base import InputCorrection
from .registry import register

__all__ = ["OTMap", "delay_windows"]


def delay_windows(voltage_v, window_samples: int) -> np.ndarray:
    """(T, window * C): row t holds samples t-window+1 .. t (the first sample repeated before the start)."""
    v = np.asarray(voltage_v, float).reshape(len(voltage_v), -1)
    padded = np.concatenate([np.repeat(v[:1], window_samples - 1, axis=0), v])
    return np.concatenate([padded[k:k + len(v)] for k in range(window_samples)], axis=1)


@dataclass(frozen=True)
class OTMap(InputCorrection):
    """The naive model, reading each recording transported onto the base session's distribution.

    Source: Kim, Kwon, Jeon, Park 2020 - optimal-transport transfer for soft
    sensors: the new signal's time-delay windows are mapped onto the old
    signal's by an exact OT plan (POT ``ot.da.EMDTransport``, barycentric
    mapping) and the old model is applied unchanged. The map of a recording
    is fitted on its own voltage against the base's training recording, so
    0 labelled samples per new session.

    window_samples : length of the time-delay windows (Kim et al. map windows,
        which keeps the loading/unloading direction of a sample), in samples
        at 30 Hz (0.17 s); at another rate the same duration (:meth:`for_config`).
    """

    window_samples: int = 5

    name, label, color = "ot_map", "OT map (label-free)", "tab:cyan"
    source = "Kim et al. 2020, optimal-transport transfer (POT ot.da.EMDTransport)"
    seconds_per_task_hint = 0.6
    reads_model = False  # the transport depends on the recordings alone: a grid's trials share it

    def __post_init__(self):
        if not isinstance(self.window_samples, int) or self.window_samples < 1:
            raise ValueError(f"OTMap.window_samples must be an integer >= 1, got {self.window_samples!r}")

    def for_config(self, config) -> "OTMap":
        """The same window in seconds at ``config``'s rate (15 samples at 90 Hz)."""
        return replace(self, window_samples=config.samples(self.window_samples))

    def reference(self, naive, base_task):
        return delay_windows(base_task.train_voltage_v, self.window_samples)

    def correct(self, naive, voltage_v, reference):
        v = np.asarray(voltage_v, float)
        windows = delay_windows(v, self.window_samples)
        mapping = ot.da.EMDTransport(max_iter=1_000_000).fit(Xs=windows, Xt=reference)
        mapped = mapping.transform(Xs=windows)
        channels = 1 if v.ndim == 1 else v.shape[1]
        return mapped[:, -channels:].reshape(v.shape)  # the window's newest sample


OT_MAP = register(OTMap())

"""The drift gate: is the incoming signal one the model already knows?

The paper compares the first cycle of the incoming training signal with
every signal in the replay buffer by the 1-D Wasserstein distance between
their value distributions (``scipy.stats.wasserstein_distance``, in the
signal's unit). If any distance is at most the threshold the task is
treated as known and training is skipped; otherwise adaptive training runs.
The authors' threshold is 0.0005 V. For other sensors and units,
:func:`calibrate_threshold` derives one from the data.

Example
-------
>>> import numpy as np
>>> gate = WassersteinGate(threshold=0.0005)
>>> rng = np.random.default_rng(0)
>>> base = rng.normal(0.1, 0.05, 200)
>>> gate.update(base).drift_detected      # nothing buffered yet: new
True
>>> gate.remember(base)
>>> gate.update(base + 0.0001).drift_detected
False
>>> gate.update(base + 0.02).drift_detected
True
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.stats import wasserstein_distance

__all__ = ["WassersteinGate", "GateDecision", "calibrate_threshold", "resolve_threshold", "signal_distance"]


def signal_distance(a, b) -> float:
    """1-D Wasserstein distance between two signals' values; for (T, C) signals, the mean over channels."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.ndim == 1:
        return float(wasserstein_distance(a, b))
    return float(np.mean([wasserstein_distance(a[:, c], b[:, c]) for c in range(a.shape[1])]))


@dataclass(frozen=True)
class GateDecision:
    """The outcome of one check: the distances to each buffered signal and the verdict."""

    distances: tuple
    threshold: float
    drift_detected: bool


@dataclass
class WassersteinGate:
    """Drift gate by 1-D Wasserstein distance (river-style: ``update`` then ``drift_detected``).

    threshold : distances at or below it mean "already known" (signal units; V by default).
    window : samples of the incoming signal compared (the first cycle; 200 at 30 Hz).

    A signal of several channels, (T, C), is compared channel by channel and
    the distances averaged (:func:`signal_distance`).
    """

    threshold: float = 0.0005
    window: int = 200
    buffered: list = field(default_factory=list)
    log: list = field(default_factory=list)

    def update(self, signal) -> GateDecision:
        """Compare the first ``window`` samples of ``signal`` with every buffered signal."""
        head = np.asarray(signal, float)[: self.window]
        distances = tuple(signal_distance(head, b) for b in self.buffered)
        known = any(d <= self.threshold for d in distances)
        decision = GateDecision(distances, self.threshold, drift_detected=not known)
        self.log.append(decision)
        return decision

    def remember(self, signal) -> None:
        """Buffer the first ``window`` samples of a signal the model has now learnt."""
        self.buffered.append(np.asarray(signal, float)[: self.window].copy())

    @property
    def drift_detected(self) -> bool:
        """The verdict of the last :meth:`update`."""
        return bool(self.log and self.log[-1].drift_detected)


def resolve_threshold(setting, signals: dict | None = None, window: int = 200) -> float:
    """A gate threshold from a setting: a number (in the input's unit) or ``"calibrated"``.

    ``"calibrated"`` derives it from ``signals`` (one per experiment) with
    :func:`calibrate_threshold`.
    """
    if isinstance(setting, str) and setting.strip() == "calibrated":
        if signals is None:
            raise ValueError('a "calibrated" gate threshold needs the experiments\' signals')
        return calibrate_threshold(signals, window=window)
    try:
        value = float(setting)
    except (TypeError, ValueError):
        raise ValueError(f'gate threshold must be a number >= 0 or "calibrated", got {setting!r}') from None
    if not value >= 0 or value == float("inf"):
        raise ValueError(f'gate threshold must be a number >= 0 or "calibrated", got {setting!r}')
    return value


def calibrate_threshold(signals: dict, fraction: float = 0.005, window: int = 200) -> float:
    """A threshold in the signals' own unit: ``fraction`` of the typical distance between restarts.

    The first cycles (``window`` samples) of the experiments in ``signals``
    (one per restart) are compared pairwise; the threshold is ``fraction``
    times the median distance. It scales with the sensor and its unit, so a
    strain gauge in ADC counts gets a threshold in counts. The default
    fraction (0.5 %) gives the authors' 0.0005 V, to within 10 %, on the
    twin's default study (tests/test_gate.py); a smaller fraction adapts to
    smaller changes.
    """
    if len(signals) < 2:
        raise ValueError(f"need at least 2 experiments to calibrate, got {len(signals)}")
    heads = [np.asarray(v, float)[:window] for v in signals.values()]
    distances = [signal_distance(a, b) for i, a in enumerate(heads) for b in heads[i + 1:]]
    return float(fraction * np.median(distances))

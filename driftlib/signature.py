"""Which session a recording comes from, from its voltage alone: a session signature.

A model that keeps one expert per session must know, for an unlabelled
recording, which expert to use. The drift gate's Wasserstein distance
between whole voltage distributions does not tell sessions apart: the
training and test recordings of one session run the same pressure
programme from different pulses, so their distributions differ about as
much as two sessions'. What a session keeps is

- the **levels of its pulses**: the programme's staircase, seen through the
  restart's sensitivity, as peak heights above the resting voltage (the
  same set of levels whichever pulse a recording starts at);
- its **resting voltage** (the restart's offset);
- its **pulse period** (the operator's timer setting).

:func:`signature` measures them per input channel; :func:`distance` compares
two signatures (a Wasserstein distance between the peak-level sets plus
weighted offset and period differences), and :func:`route` picks the
nearest known session.

Example
-------
>>> import numpy as np
>>> t = np.arange(1600)
>>> pulses = lambda levels, offset: offset + np.interp(t % 150, [0, 70, 110, 150], [0, 1, 0, 0]) * np.take(levels, t // 150 % len(levels))
>>> a, b = signature(pulses([0.1, 0.2, 0.4], 0.01)), signature(pulses([0.15, 0.3, 0.5], 0.0))
>>> later = signature(np.roll(pulses([0.1, 0.2, 0.4], 0.01), 300))
>>> route(later, {"a": a, "b": b})
'a'
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import find_peaks
from scipy.stats import wasserstein_distance

__all__ = ["SignatureConfig", "Signature", "signature", "distance", "route"]


@dataclass(frozen=True)
class SignatureConfig:
    """How a signature is measured and compared.

    ``prominence`` is a fraction of a channel's range; ``offset_weight`` and
    ``period_weight`` scale the resting-level difference (in the input's
    unit) and the period difference (per 100 samples) against the
    peak-level distance (in the input's unit). Chosen on the twin's
    development seeds by splitting training recordings in halves (see
    ``driftlib.validation``), never on test recordings.
    """

    prominence: float = 0.1
    min_pulse_samples: int = 30
    rest_percentile: float = 10.0
    offset_weight: float = 1.0
    period_weight: float = 0.2


@dataclass(frozen=True)
class Signature:
    """Per input channel: pulse peak levels above rest, resting level, median pulse period (samples)."""

    levels: tuple            # one array of peak levels per channel
    rest: np.ndarray         # (channels,)
    period_samples: float    # NaN when fewer than two pulses


def _channels(voltage_v) -> np.ndarray:
    v = np.asarray(voltage_v, float)
    return v[:, None] if v.ndim == 1 else v


def signature(voltage_v, config: SignatureConfig = SignatureConfig()) -> Signature:
    """The signature of one recording, (T,) or (T, C)."""
    v = _channels(voltage_v)
    levels, rests, periods = [], [], []
    for x in v.T:
        rest = float(np.percentile(x, config.rest_percentile))
        span = float(np.ptp(x)) or 1.0
        peaks, _ = find_peaks(x, prominence=config.prominence * span, distance=config.min_pulse_samples)
        levels.append(x[peaks] - rest)
        rests.append(rest)
        if len(peaks) > 1:
            periods.append(float(np.median(np.diff(peaks))))
    return Signature(tuple(levels), np.array(rests), float(np.median(periods)) if periods else np.nan)


def distance(a: Signature, b: Signature, config: SignatureConfig = SignatureConfig()) -> float:
    """How far apart two signatures are (the input's unit); 0 for identical ones."""
    if len(a.levels) != len(b.levels):
        raise ValueError(f"signatures of {len(a.levels)} and {len(b.levels)} channels cannot be compared")
    d = 0.0
    for la, lb in zip(a.levels, b.levels):
        if len(la) and len(lb):
            d += wasserstein_distance(la, lb)
        elif len(la) or len(lb):  # pulses in one and none in the other: as far as their highest level
            d += float(np.max(la if len(la) else lb))
    d += config.offset_weight * float(np.abs(a.rest - b.rest).sum())
    if np.isfinite(a.period_samples) and np.isfinite(b.period_samples):
        d += config.period_weight * abs(a.period_samples - b.period_samples) / 100.0
    return d


def route(sig: Signature, known: dict, config: SignatureConfig = SignatureConfig()):
    """The key of the known signature nearest to ``sig``."""
    if not known:
        raise ValueError("no known session to route to")
    return min(known, key=lambda k: distance(sig, known[k], config))

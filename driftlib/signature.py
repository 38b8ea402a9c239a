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
two signatures (a level-set distance between the peak levels plus weighted
offset and period differences), and :func:`route` picks the nearest known
session.

The peak levels are compared as *sets*, not as distributions: two
recordings of one session run different parts of the same staircase, so
they see the same levels a different number of times. A Wasserstein
distance weighs each level by how often it was seen, and between two
recordings of one session it reached 0.03-0.1 V, more than the offset and
period terms that tell sessions apart. :func:`level_set_distance` (a
symmetric chamfer distance: every level's distance to the nearest level of
the other set, averaged both ways) ignores how often a level recurs. On
the twin's development seeds it routes more test recordings to their own
session (see ``SignatureConfig.level_metric``).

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
from scipy.stats import wasserstein_distance

from .peaks import separated_peaks
from .study import rescale_sample_counts

__all__ = ["SignatureConfig", "Signature", "signature", "distance", "level_set_distance", "level_subset_distance",
           "route"]


def level_subset_distance(part, whole) -> float:
    """How far the levels of ``part`` lie from a set ``whole`` that should hold them all.

    The mean distance from each level of ``part`` to the nearest of
    ``whole``: 0 when every level of ``part`` is one of ``whole``'s. For a
    stream's recent window, which sees three or four pulses of a staircase
    and not the whole of it, so the levels it lacks say nothing.

    >>> level_subset_distance([0.2, 0.4], [0.1, 0.2, 0.3, 0.4])
    0.0
    >>> round(level_subset_distance([0.1, 0.2, 0.3, 0.4], [0.2, 0.4]), 3)
    0.05
    """
    part, whole = np.asarray(part, float), np.asarray(whole, float)
    return float(np.abs(part[:, None] - whole[None, :]).min(axis=1).mean())


def level_set_distance(a, b) -> float:
    """Distance between two sets of levels, blind to how often each level occurs.

    The mean distance from each level of ``a`` to the nearest of ``b``, and
    from ``b`` to ``a``, averaged: a symmetric chamfer distance. A recording
    that saw a level three times and one that saw it once are at 0 from
    each other; a level of one set that the other lacks costs its distance
    to the nearest level there.

    >>> level_set_distance([0.1, 0.2, 0.3, 0.4], [0.1, 0.1, 0.2, 0.3, 0.4, 0.4])
    0.0
    >>> round(level_set_distance([0.1, 0.2], [0.1, 0.2, 0.5]), 3)
    0.05
    """
    return 0.5 * (level_subset_distance(a, b) + level_subset_distance(b, a))


LEVEL_METRICS = {"level_set": level_set_distance, "level_subset": level_subset_distance,
                 "wasserstein": wasserstein_distance}


@dataclass(frozen=True)
class SignatureConfig:
    """How a signature is measured and compared.

    ``prominence`` is a fraction of a channel's range; ``offset_weight`` and
    ``period_weight`` scale the resting-level difference (in the input's
    unit) and the period difference (per ``period_unit_samples``) against
    the peak-level distance (in the input's unit). The two counts in
    samples (``min_pulse_samples``, ``period_unit_samples``) are set for a
    30 Hz recording (1 s and 3.3 s); :meth:`at_sample_rate` gives them at
    another rate. Chosen on the twin's
    development seeds by splitting training recordings in halves (see
    ``driftlib.validation``), never on test recordings.

    ``level_metric`` compares the peak levels: ``"level_set"`` (the
    default, :func:`level_set_distance`) or ``"wasserstein"`` (the first
    router's, kept to compare). Chosen on the twin's development seeds
    100-139 and 500-539 by routing each test recording among the training
    recordings' signatures: the level-set distance routed 100 % and 99.4 %
    of them to their own session, Wasserstein 83.9 % and 85.3 %.

    ``window_level_metric`` is used instead for part of a recording (a live
    stream's recent window, ``partial=True``): ``"level_subset"``
    (:func:`level_subset_distance`) asks only that the window's levels be
    among the known session's. On the same seeds (100-119 / 500-519), 600-sample
    windows every 30 samples of the test recordings went to their own
    session 98.1 % / 97.0 % of the time with it, 90.0 % / 87.5 % with the
    level set and 64.4 % / 59.4 % with Wasserstein.
    """

    prominence: float = 0.1
    min_pulse_samples: int = 30
    period_unit_samples: int = 100
    rest_percentile: float = 10.0
    offset_weight: float = 1.0
    period_weight: float = 0.2
    level_metric: str = "level_set"
    window_level_metric: str = "level_subset"

    def at_sample_rate(self, sample_rate_hz: float) -> "SignatureConfig":
        """A copy whose sample counts span at ``sample_rate_hz`` what they span at 30 Hz.

        Without it, at 90 Hz pulses could be found 0.33 s apart and the
        period term would weigh three times as much against the levels.

        >>> SignatureConfig().at_sample_rate(90.0).min_pulse_samples
        90
        >>> SignatureConfig().at_sample_rate(30.0) == SignatureConfig()
        True
        """
        return rescale_sample_counts(self, ("min_pulse_samples", "period_unit_samples"), sample_rate_hz)

    def __post_init__(self):
        for name in ("level_metric", "window_level_metric"):
            if getattr(self, name) not in LEVEL_METRICS:
                raise ValueError(f"{name} must be one of {sorted(LEVEL_METRICS)}, got {getattr(self, name)!r}")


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
        peaks = separated_peaks(x, config.min_pulse_samples, config.prominence * span)
        levels.append(x[peaks] - rest)
        rests.append(rest)
        if len(peaks) > 1:
            periods.append(float(np.median(np.diff(peaks))))
    return Signature(tuple(levels), np.array(rests), float(np.median(periods)) if periods else np.nan)


def distance(a: Signature, b: Signature, config: SignatureConfig = SignatureConfig(),
             partial: bool = False) -> float:
    """How far apart two signatures are (the input's unit); 0 for identical ones.

    ``partial``: ``a`` is of part of a recording (a stream's window), whose
    levels are compared by ``config.window_level_metric`` (not symmetric).
    """
    if len(a.levels) != len(b.levels):
        raise ValueError(f"signatures of {len(a.levels)} and {len(b.levels)} channels cannot be compared")
    compare_levels = LEVEL_METRICS[config.window_level_metric if partial else config.level_metric]
    d = 0.0
    for la, lb in zip(a.levels, b.levels):
        if len(la) and len(lb):
            d += float(compare_levels(la, lb))
        elif len(la) or len(lb):  # pulses in one and none in the other: as far as their highest level
            d += float(np.max(la if len(la) else lb))
    d += config.offset_weight * float(np.abs(a.rest - b.rest).sum())
    if np.isfinite(a.period_samples) and np.isfinite(b.period_samples):
        d += config.period_weight * abs(a.period_samples - b.period_samples) / config.period_unit_samples
    return d


def route(sig: Signature, known: dict, config: SignatureConfig = SignatureConfig(), partial: bool = False):
    """The key of the known signature nearest to ``sig`` (``partial``: ``sig`` is of a window, see :func:`distance`)."""
    if not known:
        raise ValueError("no known session to route to")
    return min(known, key=lambda k: distance(sig, known[k], config, partial))

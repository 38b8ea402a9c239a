"""river's change detectors on the unlabelled stream: what a generic drift detector tells of a restart.

The field's library for learning on streams, river, ships detectors of
change in a stream of numbers (ADWIN, KSWIN, Page-Hinkley). A river user
would run one on the board's voltage, sample by sample, or on a smoothed
stream. :class:`ChangeDetectorGate` does either: ``feature="sample"`` feeds
every sample, ``"window_mean"`` the moving mean of the last
``window_samples`` (the signature gate's 20 s), also every sample. Its
``alarm`` latches at the detector's first ``drift_detected``. (Fed one
mean every 30 samples instead, as the signature gate checks, no detector
raised an alarm on the default study, restart or not: a 53 s recording then
gives it 34 values, and KSWIN compares windows of 100.)

Such a detector answers "did the signal change?". The gates of
:mod:`~driftlib.live.stream_gate` answer "is this a session the model has
not learnt?". On this rig the pressure programme's pulses are changes of
the voltage too, every few seconds. :func:`~driftlib.live.stream_gate.evaluate_stream_gate`
scores both kinds with one protocol (``detector="adwin"``,
``"page_hinkley_mean"``, ... from :data:`CHANGE_DETECTORS`). These gates
are for that comparison; ``live`` does not offer them.

river is an optional dependency (``pip install 'driftlib[river]'``; the
checkout's ``environment.txt`` has it).
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

__all__ = ["ChangeDetectorGate", "CHANGE_DETECTORS"]

#: Gate names -> (river detector, what it is fed). Each detector keeps river's default settings.
CHANGE_DETECTORS = {
    "adwin": ("ADWIN", "sample"),
    "adwin_mean": ("ADWIN", "window_mean"),
    "kswin": ("KSWIN", "sample"),
    "kswin_mean": ("KSWIN", "window_mean"),
    "page_hinkley": ("PageHinkley", "sample"),
    "page_hinkley_mean": ("PageHinkley", "window_mean"),
}


def _river_detector(name: str, seed: int):
    try:
        from river import drift
    except ImportError as err:
        raise ImportError("the river change detectors need river: pip install 'driftlib[river]'") from err
    # KSWIN draws the samples it compares at random; the others are deterministic.
    return drift.KSWIN(seed=seed) if name == "KSWIN" else getattr(drift, name)()


@dataclass
class ChangeDetectorGate:
    """A river change detector as a stream gate: ``update`` every sample, ``alarm`` latched, ``reset``.

    ``references``: the stream before, in order (volts), the last one a
    recording of the session the rig is in. A :meth:`reset` (also at
    construction) starts a fresh detector and plays them to it, ignoring
    what it reports there, so that the stream goes on from the last of
    them; ``recent`` keeps that recording's end, so a moving mean never
    starts from nothing.

    >>> import numpy as np
    >>> gate = ChangeDetectorGate([np.zeros(300)], detector="page_hinkley")
    >>> for v in np.full(200, 0.5):   # a step of half a volt
    ...     gate.update(v)
    >>> gate.alarm
    True
    """

    references: list
    detector: str = "adwin"
    window_samples: int = 600
    seed: int = 0
    seen: int = field(default=0, init=False)
    recent: deque = field(init=False, repr=False)
    _sum: float = field(default=0.0, init=False, repr=False)
    _alarm: bool = field(default=False, init=False, repr=False)

    def __post_init__(self):
        if self.detector not in CHANGE_DETECTORS:
            raise ValueError(f"detector must be one of {sorted(CHANGE_DETECTORS)}, got {self.detector!r}")
        self.river_name, self.feature = CHANGE_DETECTORS[self.detector]
        self.recent = deque(maxlen=self.window_samples)
        self.set_references(self.references)
        self.reset()

    def set_references(self, references) -> None:
        self.references = [np.asarray(r, float) for r in references]

    @property
    def alarm(self) -> bool:
        return self._alarm

    def _feed(self, voltage_v: float) -> bool:
        """One sample into the detector (or into the window); True when the detector reports a change."""
        self.seen += 1
        if len(self.recent) == self.window_samples:
            self._sum -= self.recent[0]
        self.recent.append(voltage_v)
        self._sum += voltage_v
        if self.feature == "sample":
            self._river.update(float(voltage_v))
        elif len(self.recent) == self.window_samples:
            self._river.update(self._sum / self.window_samples)
        else:
            return False
        return bool(self._river.drift_detected)

    def update(self, voltage_v) -> None:
        """Feed one sample; the alarm latches when the detector reports a change. Returns None (no distance)."""
        self._alarm = self._feed(voltage_v) or self._alarm

    def reset(self) -> None:
        """A fresh detector that has seen the references; no alarm."""
        self._river = _river_detector(self.river_name, self.seed)
        self.recent.clear()
        self._sum = 0.0
        self.seen = 0
        for signal in self.references:
            for v in signal:
                self._feed(v)
        self._alarm = False

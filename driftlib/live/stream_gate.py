"""Drift gates on the unlabelled stream, and how well they tell a held-out session from learnt ones.

Every ``check_every_samples`` :class:`StreamGate` compares the last
``window_samples`` of the voltage with every signal in the model's gate
buffer (the 1-D Wasserstein distance of the paper's gate) and raises an
alarm when the smallest distance stays above its threshold for
``patience`` checks in a row. The threshold is calibrated on the model's
own sessions: the largest distance any window of a learnt session has to
the buffer, times ``margin``; a signal like the ones the model learnt never
raises it.

:class:`SignatureGate` is the same alarm on another distance: the window's
session signature (:mod:`driftlib.signature`: its pulse levels above rest,
its resting level, its pulse period) against every learnt session's. A
restart changes the wire's sensitivity, so the same programme's pulses
stand at other levels; the voltage's distribution over a window, which
the Wasserstein gate compares, is dominated by where in the staircase the
window happens to be, so that gate hardly ever tells a restart apart
(README, "The drift gate on the unlabelled stream").

:func:`evaluate_stream_gate` also scores river's change detectors
(:mod:`~driftlib.live.change_detectors`) with the same protocol.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ..gate import signal_distance
from ..signature import SignatureConfig, signature
from ..signature import distance as signature_distance
from .change_detectors import CHANGE_DETECTORS, ChangeDetectorGate

__all__ = ["StreamGate", "SignatureGate", "evaluate_stream_gate", "DETECTORS"]


@dataclass
class StreamGate:
    """Drift alarm on the unlabelled stream: sliding window against the gate's buffered signals.

    ``references``: the buffered signals (volts) the model knows. ``update``
    returns the smallest distance (V) when it checked, else None; ``alarm``
    is True while the last ``patience`` checks were all above the threshold.
    """

    references: list
    window_samples: int = 200
    check_every_samples: int = 30
    patience: int = 3
    margin: float = 1.25
    threshold_v: float | None = None
    recent: deque = field(init=False, repr=False)
    above: int = field(default=0, init=False)
    seen: int = field(default=0, init=False)

    def __post_init__(self):
        self.set_references(self.references)
        self.recent = deque(maxlen=self.window_samples)
        if self.threshold_v is None:
            self.threshold_v = self.calibrate(self.references)

    def set_references(self, references) -> None:
        """What the model knows (e.g. after it has adapted to a new session)."""
        if not len(references):
            raise ValueError(f"{type(self).__name__} needs at least one reference signal")
        self.references = [np.asarray(r, float) for r in references]

    def distance(self, window) -> float:
        return min(signal_distance(window, r) for r in self.references)

    def calibrate(self, sessions) -> float:
        """``margin`` x the largest distance of any window of ``sessions`` to the references."""
        worst = 0.0
        for signal in sessions:
            signal = np.asarray(signal, float)
            window = self._calibration_window(len(signal))
            for start in range(0, max(len(signal) - window, 0) + 1, self.check_every_samples):
                worst = max(worst, self.distance(signal[start:start + window]))
        return self.margin * worst

    def _calibration_window(self, samples: int) -> int:
        """The window :meth:`calibrate` measures a recording of ``samples`` in (a shorter one: all of it)."""
        return self.window_samples

    @property
    def alarm(self) -> bool:
        return self.above >= self.patience

    def update(self, voltage_v) -> float | None:
        self.recent.append(voltage_v)
        self.seen += 1
        if len(self.recent) < self.window_samples or self.seen % self.check_every_samples:
            return None
        d = self.distance(np.asarray(self.recent, float))
        self.above = self.above + 1 if d > self.threshold_v else 0
        return d

    def reset(self) -> None:
        """Forget the stream (after the model has adapted to it)."""
        self.recent.clear()
        self.above = 0


#: The signature settings of :class:`SignatureGate` (its sample counts at 30 Hz): the router's, with the
#: resting level weighted half as much (see the class).
SIGNATURE_GATE_CONFIG = SignatureConfig(offset_weight=0.5)


@dataclass
class SignatureGate(StreamGate):
    """Drift alarm on the unlabelled stream: the window's session signature against every learnt session's.

    ``references``: the learnt sessions' recordings (volts), whole, so that
    each signature holds its session's whole staircase. The window's
    distance is its signature's to the nearest session's, as the live
    router measures a window (:func:`driftlib.signature.distance` with
    ``partial=True``: the window's levels must be among the session's).
    ``update``, ``alarm``, ``reset`` and the calibration are
    :class:`StreamGate`'s.

    The defaults were chosen on the twin's development seeds 100-119 and
    500-519, each odd-numbered session held out in turn, among a window of
    600 samples (the router's), patience 3, 5 or 10, margin 1-2 and an
    offset weight of 0, 0.5 or 1: with patience 5, margin 1.25 and offset
    weight 0.5 the gate raised an alarm on 75 / 70 of the 80 held-out test
    recordings and falsely on 20 / 23 of 640 learnt ones (offset weight 1:
    73 / 70 and 31 / 37). A session's resting level moves within a
    recording by the follower's drift about as much as a restart moves it,
    so it counts half as much here as for routing.

    >>> import numpy as np
    >>> t = np.arange(1600)
    >>> pulses = lambda scale: scale * np.interp(t % 150, [0, 70, 110, 150], [0, 1, 0, 0]) * (1 + t // 150 % 4)
    >>> gate = SignatureGate([pulses(0.1)])
    >>> for v in pulses(0.13)[:900]:   # the same programme, 30 % more volts per degree
    ...     _ = gate.update(v)
    >>> gate.alarm
    True
    """

    window_samples: int = 600
    patience: int = 5
    signature_config: SignatureConfig = SIGNATURE_GATE_CONFIG  # its sample counts at 30 Hz
    signatures: list = field(default_factory=list, init=False, repr=False)

    def set_references(self, references) -> None:
        super().set_references(references)
        self.signatures = [signature(r, self.signature_config) for r in self.references]

    def _calibration_window(self, samples: int) -> int:
        # A recording no longer than the window would be one window, its whole self, at distance 0
        # from its own signature: measure it in windows of half its length (more pulse levels missing,
        # a less settled rest: a higher threshold, not one of zero).
        return self.window_samples if samples > self.window_samples else max(samples // 2, 1)

    @property
    def pulses_per_window(self) -> float:
        """How many pulses of the learnt sessions a window holds (their median period; NaN without one).

        A window's signature needs two pulses or more, so below that the gate
        cannot tell a restart: Berkeley's gauge, pulsed every 21 s, gives 0.92
        in the 20 s window and the gate told none of its five re-applications
        (README, "The calibrated finger, live").
        """
        periods = [s.period_samples for s in self.signatures if np.isfinite(s.period_samples)]
        return self.window_samples / float(np.median(periods)) if periods else float("nan")

    def distance(self, window) -> float:
        sig = signature(window, self.signature_config)
        return min(signature_distance(sig, known, self.signature_config, partial=True) for known in self.signatures)


#: The stream gates by name (``live --drift-gate``, :func:`evaluate_stream_gate`), each with its window in
#: samples at 30 Hz.
DETECTORS = {"wasserstein": 200, "signature": 600}


def evaluate_stream_gate(study, window_samples: int | None = None, check_every_samples: int = 30,
                         max_samples: int = 1600, detector: str = "signature") -> dict:
    """How a stream gate does on a study, each session held out in turn (no training needed).

    For every session h after the base: the gate knows every other session
    and is calibrated on their training recordings, as :class:`LiveSession`
    calibrates it; the signature gate (``detector="signature"``, live's
    default) knows their whole training recordings, the Wasserstein gate
    (``"wasserstein"``, the paper's) their first cycle (as a model's gate
    buffer would).
    Then every learnt session's test recording is streamed (an alarm there
    is a false alarm) and so is h's (an alarm there is a detected restart).

    A river change detector (a name of
    :data:`~driftlib.live.change_detectors.CHANGE_DETECTORS`) knows no
    sessions, only the stream before: it is played the training recording of
    the session the rig was in, then the test recording goes on from there.
    For a learnt session's test recording that is its own session's (no
    restart between them), for h's the session before h in the study's
    order (a restart into a session the model has not learnt).

    The counts are in samples at 30 Hz and taken at the study's rate (at
    90 Hz the Wasserstein gate's window is 600 samples, the same 6.7 s);
    ``window_samples`` defaults to the detector's (:data:`DETECTORS`; a
    change detector's moving mean spans the signature gate's window, and it
    is fed every sample, not every ``check_every_samples``).

    >>> from driftlib.twin import SCENARIOS, simulate_study
    >>> from driftlib.study import load_study
    >>> import tempfile
    >>> folder = tempfile.mkdtemp()
    >>> _ = simulate_study(SCENARIOS["small"], seed=7, out=folder)
    >>> sorted(evaluate_stream_gate(load_study(folder)))
    ['detected', 'false_alarms', 'held_out_sessions', 'learnt_recordings']
    """
    from ..study import samples_at_rate

    if detector not in DETECTORS and detector not in CHANGE_DETECTORS:
        raise ValueError(f"detector must be one of {sorted(DETECTORS) + sorted(CHANGE_DETECTORS)}, got {detector!r}")
    rate = study.meta.sample_rate_hz
    window_samples = DETECTORS.get(detector, DETECTORS["signature"]) if window_samples is None else window_samples
    window_samples, check_every_samples, max_samples = (samples_at_rate(n, rate) for n in
                                                        (window_samples, check_every_samples, max_samples))
    ids = study.tasks()
    false_alarms = streams = detected = 0

    def alarms(gate, signal):
        for v in signal:
            gate.update(v)
            if gate.alarm:
                return True
        return False

    def train(e):
        return study.train[e].voltage_v.to_numpy()[:max_samples]

    for held_out in ids[1:]:
        learnt = [e for e in ids if e != held_out]
        if detector in CHANGE_DETECTORS:
            def ready(rig_was_in):  # a fresh detector that has seen that session's training recording
                return ChangeDetectorGate([train(rig_was_in)], detector, window_samples)
        else:
            if detector == "signature":
                gate = SignatureGate([train(e) for e in learnt], window_samples, check_every_samples,
                                     signature_config=SIGNATURE_GATE_CONFIG.at_sample_rate(rate))
            else:
                gate = StreamGate([train(e)[:window_samples] for e in learnt], window_samples, check_every_samples)
                gate.threshold_v = gate.calibrate([train(e) for e in learnt])

            def ready(rig_was_in, gate=gate):  # the same gate, forgetting the last stream
                gate.reset()
                gate.seen = 0
                return gate
        for e in learnt:
            streams += 1
            false_alarms += alarms(ready(e), study.test[e].voltage_v.to_numpy()[:max_samples])
        previous = ids[ids.index(held_out) - 1]  # the session the rig was in before h's restart
        detected += alarms(ready(previous), study.test[held_out].voltage_v.to_numpy()[:max_samples])
    return {"false_alarms": false_alarms, "learnt_recordings": streams, "detected": detected,
            "held_out_sessions": len(ids) - 1}

"""The drift gate on the unlabelled stream, and how well it tells a held-out session from learnt ones.

Every ``check_every_samples`` :class:`StreamGate` compares the last
``window_samples`` of the voltage with every signal in the model's gate
buffer (the 1-D Wasserstein distance of the paper's gate) and raises an
alarm when the smallest distance stays above its threshold for
``patience`` checks in a row. The threshold is calibrated on the model's
own sessions: the largest distance any window of a learnt session has to
the buffer, times ``margin``; a signal like the ones the model learnt never
raises it.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ..gate import signal_distance

__all__ = ["StreamGate", "evaluate_stream_gate"]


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
        if not self.references:
            raise ValueError("StreamGate needs at least one reference signal")
        self.references = [np.asarray(r, float) for r in self.references]
        self.recent = deque(maxlen=self.window_samples)
        if self.threshold_v is None:
            self.threshold_v = self.calibrate(self.references)

    def distance(self, window) -> float:
        return min(signal_distance(window, r) for r in self.references)

    def calibrate(self, sessions) -> float:
        """``margin`` x the largest distance of any window of ``sessions`` to the references."""
        worst = 0.0
        for signal in sessions:
            signal = np.asarray(signal, float)
            for start in range(0, max(len(signal) - self.window_samples, 0) + 1, self.check_every_samples):
                worst = max(worst, self.distance(signal[start:start + self.window_samples]))
        return self.margin * worst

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


def evaluate_stream_gate(study, window_samples: int = 200, check_every_samples: int = 30,
                         max_samples: int = 1600) -> dict:
    """How the stream gate does on a study, each session held out in turn (no training needed).

    For every session h after the base: the gate knows the first cycle of
    every other session (as a model's gate buffer would) and is calibrated
    on their training recordings, as :class:`LiveSession` calibrates it.
    Then every learnt session's test recording is streamed (an alarm there
    is a false alarm) and so is h's (an alarm there is a detected restart).
    The three counts are in samples at 30 Hz and taken at the study's rate
    (at 90 Hz the window is 600 samples, the same 6.7 s).

    >>> from driftlib.twin import SCENARIOS, simulate_study
    >>> from driftlib.study import load_study
    >>> import tempfile
    >>> folder = tempfile.mkdtemp()
    >>> _ = simulate_study(SCENARIOS["small"], seed=7, out=folder)
    >>> sorted(evaluate_stream_gate(load_study(folder)))
    ['detected', 'false_alarms', 'held_out_sessions', 'learnt_recordings']
    """
    from ..study import samples_at_rate

    window_samples, check_every_samples, max_samples = (samples_at_rate(n, study.meta.sample_rate_hz) for n in
                                                        (window_samples, check_every_samples, max_samples))
    ids = study.tasks()
    false_alarms = streams = detected = 0

    def alarms(gate, signal):
        gate.reset()
        gate.seen = 0
        for v in signal:
            gate.update(v)
            if gate.alarm:
                return True
        return False

    for held_out in ids[1:]:
        learnt = [e for e in ids if e != held_out]
        train = [study.train[e].voltage_v.to_numpy()[:max_samples] for e in learnt]
        gate = StreamGate([t[:window_samples] for t in train], window_samples, check_every_samples)
        gate.threshold_v = gate.calibrate(train)
        for e in learnt:
            streams += 1
            false_alarms += alarms(gate, study.test[e].voltage_v.to_numpy()[:max_samples])
        detected += alarms(gate, study.test[held_out].voltage_v.to_numpy()[:max_samples])
    return {"false_alarms": false_alarms, "learnt_recordings": streams, "detected": detected,
            "held_out_sessions": len(ids) - 1}

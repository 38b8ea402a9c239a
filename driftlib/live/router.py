"""Which expert of a routed model (``driftlib``) reads the stream, live or replayed from a recording.

Every ``gate_check_every_samples`` (the settings are
:class:`~driftlib.live.config.LiveConfig`'s) the last ``route_window_samples``
of the voltage (once ``route_min_samples`` have arrived, and again after a
board restart) choose the expert
(:meth:`driftlib.saved_model.SavedModel.reader`, the session signature of
:mod:`driftlib.signature`); a new choice that holds for ``route_patience``
checks in a row swaps the expert in, its state warmed up on the window
(another expert's LSTM state means nothing to it).
"""
from __future__ import annotations

from collections import deque

import numpy as np

from .config import LiveConfig
from .estimator import StreamingEstimator

__all__ = ["StreamRouter", "replay_stream"]


class StreamRouter:
    """Which expert of a routed model (``driftlib``) reads the stream, from the recent window.

    Every ``check_every_samples`` the last ``window_samples`` (at least
    ``min_samples``: two pulses or more) are routed
    (:meth:`driftlib.saved_model.SavedModel.reader`, as part of a recording:
    the window's pulse levels must be among a session's, not all of them);
    a session other than the current one must come up ``patience`` checks
    in a row before it takes over (one window's signature can be near two
    sessions), so one odd window does not swap experts. Until the first
    route the latest session's expert reads; after a board restart
    (:meth:`restart`) the window fills again before the next route. ``offset_v`` is the input
    offset the reading expert's label-free mode subtracts (0 otherwise).
    """

    def __init__(self, model, window_samples: int = 600, check_every_samples: int = 30, patience: int = 3,
                 min_samples: int = 300):
        if not 0 < min_samples <= window_samples:
            raise ValueError(f"StreamRouter needs 0 < min_samples <= window_samples, got {min_samples} "
                             f"and {window_samples}")
        self.model, self.check_every, self.patience = model, check_every_samples, patience
        self.min_samples = min_samples
        self.window: deque = deque(maxlen=window_samples)
        self.session = max(model.experts())
        self.net, self.offset_v = model.experts()[self.session], 0.0
        self.samples, self._candidate, self._count = 0, None, 0

    @classmethod
    def for_model(cls, model, config: "LiveConfig", previous: "StreamRouter | None" = None):
        """The router a live session uses for ``model`` (None for a one-network model).

        With ``previous`` (the model just adapted on a new session) the
        window carries on and the new session's expert reads from now on.
        """
        if not model.routes:
            return None
        router = cls(model, config.route_window_samples, config.gate_check_every_samples, config.route_patience,
                     min(config.route_min_samples, config.route_window_samples))
        if previous is not None:
            router.window, router.samples = previous.window, previous.samples
            router.session = len(model.sessions) - 1
            router.net = model.experts()[router.session]
        return router

    def update(self, voltage_v) -> bool:
        """One more sample; True when another expert takes over (see :attr:`session`, :attr:`net`)."""
        self.window.append(voltage_v)
        self.samples += 1
        if len(self.window) < self.min_samples or self.samples % self.check_every:
            return False
        net, offset, session = self.model.reader(np.array(self.window), partial=True)
        if session == self.session:
            self.offset_v, self._candidate, self._count = float(offset[0]), None, 0
            return False
        self._count = self._count + 1 if session == self._candidate else 1
        self._candidate = session
        if self._count < self.patience:
            return False
        self.session, self.net, self.offset_v = session, net, float(offset[0])
        self._candidate, self._count = None, 0
        return True

    def restart(self) -> None:
        """The rig restarted: the window's samples say nothing of the new session; start it again."""
        self.window.clear()
        self._candidate, self._count = None, 0

    def warm(self, estimator: StreamingEstimator) -> None:
        """Give the new expert the state it would have after reading the window itself."""
        estimator.load(self.net)
        estimator.reset()
        for v in self.window:
            estimator.step(v - self.offset_v)


def replay_stream(model, voltage_v, config: "LiveConfig | None" = None,
                  restarts_at=()) -> tuple[np.ndarray, list]:
    """A saved model's live estimates of a recording, offline: sample by sample, routed as live.

    ``restarts_at``: the samples at which the board restarted (the router
    starts its window again there, as :class:`LiveSession` does).

    Returns the estimates and the ``(sample, session)`` of every swap of
    expert (none for a one-network model, whose estimates equal
    :meth:`~driftlib.saved_model.SavedModel.predict`).

    >>> from driftlib.network import DriftNet
    >>> from driftlib.saved_model import SavedModel
    >>> from driftlib.strategies import TrainingConfig
    >>> model = SavedModel(DriftNet.create(seed=0), "tl", TrainingConfig(), ["voltage_v"], {}, 30.0)
    >>> estimates, swaps = replay_stream(model, np.zeros(50))
    >>> estimates.shape, swaps
    ((50,), [])
    """
    config = (config or LiveConfig()).at_sample_rate(model.sample_rate_hz)  # as a live session does
    estimator, router = StreamingEstimator(model.net), StreamRouter.for_model(model, config)
    estimates, swaps = [], []
    restarts = set(int(i) for i in restarts_at)
    for i, v in enumerate(np.asarray(voltage_v, float)):
        if router is not None and i in restarts:
            router.restart()
        estimates.append(estimator.step(v - (0.0 if router is None else router.offset_v)))
        if router is not None and router.update(v):
            router.warm(estimator)
            swaps.append((i, router.session))
    return np.array(estimates), swaps

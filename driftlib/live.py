"""The calibrated finger in use: per-sample angle estimates on the board's stream, without the camera.

:class:`StreamingEstimator` runs the saved network one sample at a time,
carrying the LSTM's hidden and cell state from each sample to the next (the
offline :func:`driftlib.network.predict` runs a recording as one sequence
from a zero state, so both give the same angles, to float32 rounding). One
step is a handful of small matrix-vector products in NumPy: no autograd,
no batching, no 128-sample windows.

:class:`StreamGate` is the drift gate on the unlabelled stream: every
``check_every_samples`` it compares the last ``window_samples`` of the
voltage with every signal in the model's gate buffer (the 1-D Wasserstein
distance of the paper's gate) and raises an alarm when the smallest
distance stays above its threshold for ``patience`` checks in a row. The
threshold is calibrated on the model's own sessions: the largest distance
any window of a learnt session has to the buffer, times ``margin``; a
signal like the ones the model learnt never raises it.

:class:`LiveSession` ties a serial port (and optionally a camera) to both:
each frame becomes one row of the output file (time, voltage, pressure,
estimate, the camera's angle when there is one, the gate's distance, any
event); a board restart is reported as such. With a camera, after an
alarm or a restart it collects one session of labelled samples and adapts
a copy of the model in a background thread, then swaps the new weights in
without stopping the stream (the LSTM's state carries on). A model with
one expert per session (``driftlib``) is routed on the stream by a
:class:`StreamRouter`: every ``gate_check_every_samples`` the last
``route_window_samples`` of the voltage (once ``route_min_samples`` have
arrived, and again after a board restart) choose the expert
(:meth:`driftlib.saved_model.SavedModel.reader`, the session signature of
:mod:`driftlib.signature`); a new choice that holds for ``route_patience``
checks in a row swaps the expert in, its state warmed up on the window
(another expert's LSTM state means nothing to it), and is an event of the
output file. :func:`replay_stream` runs the same on a recording offline.

Example
-------
>>> import numpy as np
>>> from driftlib.network import DriftNet, predict
>>> net = DriftNet.create(seed=0)
>>> voltage = np.sin(np.linspace(0, 6, 300)) * 0.3
>>> est = StreamingEstimator(net)
>>> stream = np.array([est.step(v) for v in voltage])
>>> bool(np.allclose(stream, predict(net, voltage), atol=1e-4))
True
"""
from __future__ import annotations

import copy
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .gate import signal_distance
from .stopping import StopOnInterrupt

__all__ = ["StreamingEstimator", "StreamGate", "StreamRouter", "LiveConfig", "LiveSession", "run_live",
           "replay_stream", "stream_restarts", "recording_rows", "session_report", "evaluate_stream_gate",
           "inference_benchmark"]


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


class StreamingEstimator:
    """Angle (deg) per voltage sample from a :class:`~driftlib.network.DriftNet`, state carried on."""

    def __init__(self, net):
        self.load(net)
        self.reset()

    def load(self, net) -> None:
        """Use ``net``'s weights from the next sample on (one atomic swap; the state is kept)."""
        lstm, lin = net.static.lstm, net.static.linear
        dyn = net.dynamic

        def a(t):
            return t.detach().cpu().numpy().astype(np.float32).copy()

        self.hidden = lstm.hidden_size
        self._weights = (a(lstm.weight_ih_l0), a(lstm.weight_hh_l0), a(lstm.bias_ih_l0 + lstm.bias_hh_l0),
                         a(lin.weight), a(lin.bias), a(dyn.hidden.weight), a(dyn.hidden.bias),
                         a(dyn.out.weight)[0], float(dyn.out.bias.detach()[0]))
        self.input_channels = self._weights[0].shape[1]

    def reset(self) -> None:
        """Back to the zero state an offline prediction starts from."""
        self.h = np.zeros(self.hidden, np.float32)
        self.c = np.zeros(self.hidden, np.float32)

    def step(self, voltage_v) -> float:
        """One sample (a number, or C numbers) -> the angle (deg); the state moves on."""
        w_ih, w_hh, b, w_f, b_f, w_1, b_1, w_2, b_2 = self._weights
        n = self.hidden
        x = np.asarray(voltage_v, np.float32).reshape(-1)
        gates = w_ih @ x + w_hh @ self.h + b  # PyTorch's gate order: input, forget, cell, output
        sig = _sigmoid(gates)
        self.c = sig[n:2 * n] * self.c + sig[:n] * np.tanh(gates[2 * n:3 * n])
        self.h = sig[3 * n:] * np.tanh(self.c)
        features = np.maximum(w_f @ self.h + b_f, 0.0)
        return float(w_2 @ np.maximum(w_1 @ features + b_1, 0.0) + b_2)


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


@dataclass(frozen=True)
class LiveConfig:
    """How long to run, how to read the counts, and when to adapt.

    seconds : stop after this much stream time (None: until Ctrl-C).
    zero_counts, pressure_v_per_bar : as :class:`driftlib.recorder.RecorderConfig`.
    adapt : with a camera, collect one session of labelled samples after an
        alarm or a board restart and adapt the model on it in the background.
    max_interp_gap_s : longest camera gap the angle is interpolated across.

    The ``*_samples`` counts are at 30 Hz, the rig's default rate; a
    :class:`LiveSession` scales them to its model's ``sample_rate_hz``
    (:meth:`at_sample_rate`), so that they keep their durations.
    """

    seconds: float | None = None
    zero_counts: float = 2048
    pressure_v_per_bar: float = 3.0
    adapt: bool = True
    max_interp_gap_s: float = 0.1
    progress_every_s: float = 0.5
    gate_window_samples: int = 200
    gate_check_every_samples: int = 30
    # A routed model's window: 20 s at 30 Hz, three or more pulses of the rig's programmes
    # (a signature needs pulses; one pulse cannot tell a staircase's levels apart), routed
    # from 10 s (two pulses) on; a new route must hold for route_patience checks (3 s).
    route_window_samples: int = 600
    route_min_samples: int = 300
    route_patience: int = 3

    def at_sample_rate(self, sample_rate_hz: float) -> "LiveConfig":
        """A copy whose sample counts span at ``sample_rate_hz`` what this config's span at 30 Hz.

        >>> LiveConfig().at_sample_rate(60.0).route_window_samples
        1200
        """
        from .study import rescale_sample_counts

        counts = ("gate_window_samples", "gate_check_every_samples", "route_window_samples", "route_min_samples")
        return rescale_sample_counts(self, counts, sample_rate_hz)


#: The live table's columns. ``board_sample`` is the frame's sequence number, the
#: board's own count of its samples (it starts again at 1 after a reboot), so a
#: row can be matched to what the board measured even where the host missed
#: frames (before it opened the port, while the board rebooted).
COLUMNS = ("time_s", "board_sample", "voltage_v", "pressure_bar", "angle_deg_estimate", "angle_deg_camera",
           "gate_distance_v", "event")


class LiveSession:
    """One live session: a reader of frames, a saved model, optionally a camera and tracker.

    ``reader`` is a :class:`driftlib.serial_reader.SerialReader` (any port);
    ``camera`` anything with the :class:`driftlib.camera.VideoSource`
    interface, with ``tracker`` a :class:`driftlib.camera.MarkerTracker`.
    """

    def __init__(self, model, reader, out: str | Path, config: LiveConfig = LiveConfig(), camera=None,
                 tracker=None, progress=True, overwrite: bool = False):
        from .frame import ADC_BITS, ADC_REFERENCE_V

        if model.input_channels != 1:
            raise ValueError(f"live reads one sensor channel (A0); the model reads {model.input_channels} "
                             f"({', '.join(model.input_columns)})")
        self.out = Path(out)
        if self.out.is_dir():
            raise IsADirectoryError(f"{self.out} is a folder; expected a file such as {self.out / 'live.csv'}")
        if self.out.exists() and not overwrite:
            raise FileExistsError(f"{self.out} already exists; pass --overwrite to replace it")
        config = config.at_sample_rate(model.sample_rate_hz)  # the counts keep their durations
        self.model, self.reader, self.config = model, reader, config
        self.camera, self.tracker, self.progress = camera, tracker, progress
        self.estimator = StreamingEstimator(model.net)
        self.router = StreamRouter.for_model(model, config)
        self.gate = StreamGate(model.known_signals(), config.gate_window_samples, config.gate_check_every_samples,
                               threshold_v=0.0)
        self._calibrate_gate()
        self._lsb = ADC_REFERENCE_V / 2 ** ADC_BITS
        self.events: list[tuple[float, str]] = []
        self.samples = 0
        self.step_seconds = 0.0
        self._collect: list | None = None       # (voltage, angle) of the session being collected
        self._thread: threading.Thread | None = None
        self._adapted = None                     # a model adapted in the background, to swap in
        self._lock = threading.Lock()

    def _calibrate_gate(self):
        """References: what the model knows; threshold: from every window of its learnt sessions."""
        self.gate.references = [np.asarray(r, float) for r in self.model.known_signals()]
        learnt = [s.train_voltage_v for s, ok in zip(self.model.sessions, self.model.learnt) if ok]
        self.gate.threshold_v = self.gate.calibrate(learnt or self.gate.references)
        self.gate.reset()

    # Events -------------------------------------------------------------------------------
    def _event(self, t: float, text: str) -> str:
        self.events.append((t, text))
        if self.progress:
            print(f"\n[{t:7.1f} s] {text}", file=sys.stderr, flush=True)
        return text

    def _start_collecting(self, t, why):
        if self.camera is None or not self.config.adapt or self._collect is not None or self._thread:
            return ""
        if not self.model.can_learn:
            return self._event(t, f"{why}: {self.model.method} does not adapt to new sessions; kept the model")
        self._collect = []
        return self._event(t, f"{why}: collecting {self._session_samples()} labelled samples to adapt")

    def _session_samples(self) -> int:
        """Labelled samples of one session: as many as the model's sessions had (at most max_samples)."""
        longest = max((len(s.train_angle_deg) for s in self.model.sessions), default=self.model.config.max_samples)
        return min(self.model.config.max_samples, longest)

    def _adapt_in_background(self, t, voltage, angle):
        def work():
            start = time.perf_counter()
            try:
                candidate = copy.deepcopy(self.model)
                outcome = candidate.learn(voltage, angle, experiment=f"live@{t:.0f}s")
            except Exception as err:  # reported on the stream; the stream itself goes on
                candidate, outcome = None, f"{type(err).__name__}: {err}"
            with self._lock:
                self._adapted = (candidate, outcome, time.perf_counter() - start)

        self._thread = threading.Thread(target=work, daemon=True, name="driftlib-adapt")
        self._thread.start()
        self._event(t, f"adapting {self.model.method} on {len(voltage)} labelled samples in the background")

    def _swap_if_ready(self, t) -> str:
        with self._lock:
            ready, self._adapted = self._adapted, None
        if ready is None:
            return ""
        candidate, trained, seconds = ready
        self._thread = None
        if candidate is None:
            return self._event(t, f"adaptation failed ({trained}); kept the model")
        if not trained:
            return self._event(t, f"the model's gate found the new session known; kept the model ({seconds:.1f} s)")
        self.model = candidate
        self.estimator.load(candidate.net)
        self.router = StreamRouter.for_model(candidate, self.config, self.router)
        self._calibrate_gate()
        return self._event(t, f"adapted in {seconds:.1f} s; estimates use the new weights from here on")

    def _route(self, t, volts) -> str:
        """A routed model: the router hears the sample; an event when it swaps the expert."""
        if self.router is None or not self.router.update(volts):
            return ""
        self.router.warm(self.estimator)
        name = self.model.sessions[self.router.session].experiment
        return self._event(t, f"routed: the expert of session {name!r} reads the stream from here on")

    # The loop -----------------------------------------------------------------------------
    def run(self) -> dict:
        """Read the stream until ``config.seconds`` (or Ctrl-C); return a summary."""
        from .clock import BoardClock

        clock = BoardClock()
        cfg = self.config
        cam_frames: deque = deque(maxlen=4)     # (t, angle) of the newest camera frames with both markers
        last_cam_t = None
        camera_done = self.camera is None
        host_start = None
        t, angle = 0.0, float("nan")
        last_print = time.monotonic()
        printed_samples, printed_time = 0, time.monotonic()
        ended = "stream ended"
        with self.out.open("w") as fh, StopOnInterrupt() as stop:
            fh.write(",".join(COLUMNS) + "\n")
            try:
                while (cfg.seconds is None or t < cfg.seconds) and not stop.requested:
                    frames = self.reader.read_available()
                    for f in frames:
                        if not clock.started:
                            host_start = time.monotonic()
                        t = clock.time_s(f, self.reader.stats.rate_hz)
                        if cfg.seconds is not None and t >= cfg.seconds:
                            break
                        event = ""
                        if f.after_restart:
                            event = self._event(t, "the board restarted (the rig was restarted?)")
                            if self.router is not None:
                                self.router.restart()
                            event = self._start_collecting(t, "restart") or event
                        # Camera frames up to this sample, for its label.
                        while not camera_done and (last_cam_t is None or last_cam_t < t):
                            item = self.camera.read()
                            if item is None:
                                camera_done = True
                                break
                            tc, image = item
                            if self.camera.live:
                                tc -= host_start
                            last_cam_t = tc
                            obs = self.tracker.update(image)
                            if not np.isnan(obs.angle_deg):
                                cam_frames.append((tc, obs.angle_deg))
                        angle_cam = self._camera_angle(cam_frames, t)
                        volts = (f.a0 - cfg.zero_counts) * self._lsb
                        start = time.perf_counter()
                        offset = 0.0 if self.router is None else self.router.offset_v
                        angle = self.estimator.step(volts - offset)
                        self.step_seconds += time.perf_counter() - start
                        self.samples += 1
                        event = self._route(t, volts) or event
                        distance = self.gate.update(volts)
                        if distance is not None and self.gate.alarm and self.gate.above == self.gate.patience:
                            event = self._event(t, f"drift alarm: the signal is {distance:.4f} V from anything "
                                                   f"the model learnt (threshold {self.gate.threshold_v:.4f} V)")
                            event = self._start_collecting(t, "drift") or event
                        if self._collect is not None and not np.isnan(angle_cam):
                            self._collect.append((volts, angle_cam))
                            if len(self._collect) >= self._session_samples():
                                v, a = np.array(self._collect).T
                                self._collect = None
                                self._adapt_in_background(t, v, a)
                        event = self._swap_if_ready(t) or event
                        fh.write(f"{t:.6f},{f.seq},{volts:.6f},{f.a1 * self._lsb / cfg.pressure_v_per_bar:.5f},"
                                 f"{angle:.4f},{angle_cam:.4f},"
                                 f"{'' if distance is None else f'{distance:.6f}'},{event}\n")
                    fh.flush()
                    now = time.monotonic()
                    if self.progress and now - last_print > cfg.progress_every_s:
                        rate = (self.samples - printed_samples) / (now - printed_time)
                        printed_samples, printed_time, last_print = self.samples, now, now
                        khz = self.samples / self.step_seconds / 1e3 if self.step_seconds else float("nan")
                        print(f"\r{t:7.1f} s  angle {angle:6.1f} deg  stream {rate:5.1f} samples/s  "
                              f"inference {khz:6.1f} kHz  gate {self.gate.above}/{self.gate.patience}",
                              end="", file=sys.stderr, flush=True)
                    if cfg.seconds is not None and t >= cfg.seconds:
                        break
                ended = "duration reached" if cfg.seconds is not None and t >= cfg.seconds else \
                    "interrupted" if stop.requested else ended
            except KeyboardInterrupt:
                ended = "interrupted"
                raise
            finally:
                if self.progress:
                    print(f"\n{self.samples} samples in {self.out} ({ended})", file=sys.stderr, flush=True)
                self.summary = {"samples": self.samples, "seconds": t, "ended": ended, "events": self.events,
                                "restarts": len(clock.restarts), "dropped_samples": self.reader.stats.dropped_samples,
                                "inference_khz": self.samples / self.step_seconds / 1e3 if self.step_seconds else None}
        if self._thread is not None:
            self._thread.join()
            self._swap_if_ready(t)
        stop.raise_if_requested()  # Ctrl-C: every row is written; now let the caller know
        return self.summary

    def _camera_angle(self, frames, t) -> float:
        """The camera's angle at ``t``, interpolated between the frames around it (NaN if none close)."""
        before = [(tc, a) for tc, a in frames if tc <= t]
        after = [(tc, a) for tc, a in frames if tc >= t]
        if not before or not after:
            return float("nan")
        (t0, a0), (t1, a1) = before[-1], after[0]
        if t1 - t0 > self.config.max_interp_gap_s:
            return float("nan")
        return a0 if t1 == t0 else a0 + (a1 - a0) * (t - t0) / (t1 - t0)


def run_live(model, port: str, out: str | Path, config: LiveConfig = LiveConfig(), camera=None,
             baud: int = 250000, set_rate: bool = False, progress=True, overwrite: bool = False):
    """Open ``port``, run a :class:`LiveSession` with ``model``, close; return ``(summary, the output table)``.

    ``camera``: anything with the :class:`driftlib.camera.VideoSource`
    interface (a marker tracker is made for it), or None. With ``set_rate``
    the board is asked for the model's sample rate first.
    """
    import pandas as pd

    from .camera import MarkerTracker
    from .serial_reader import SerialConfig, SerialReader

    reader = SerialReader(SerialConfig(url=port, baudrate=baud))
    # The port opens before the session's set-up (loading, calibrating the gate: seconds for a
    # routed model), so the board's first frames wait in the port's buffer; opened after it, a
    # board already streaming would have lost them (the host empties the buffer when it opens).
    reader.open()
    try:
        session = LiveSession(model, reader, out, config, camera=camera,
                              tracker=MarkerTracker() if camera is not None else None, progress=progress,
                              overwrite=overwrite)
        if set_rate:
            reader.write(b"R%d\n" % int(round(model.sample_rate_hz)))
        summary = session.run()
    finally:
        reader.close()
    summary["threshold_v"] = session.gate.threshold_v
    table = pd.read_csv(out, dtype={"event": str})
    table["event"] = table["event"].fillna("")
    return summary, table


def _board_samples(stream) -> np.ndarray:
    if "board_sample" not in stream:
        raise ValueError("the live table has no board_sample column (written before driftlib recorded the "
                         "board's sample counter): run the session again to compare it with a recording")
    return stream["board_sample"].to_numpy(np.int64)


def stream_restarts(stream) -> list[int]:
    """Rows of a live table at which the board had restarted: its sample counter went back.

    >>> import pandas as pd
    >>> stream_restarts(pd.DataFrame({"board_sample": [7, 8, 1, 2, 3, 1]}))
    [2, 5]
    """
    return [int(i) + 1 for i in np.nonzero(np.diff(_board_samples(stream)) < 0)[0]]


def recording_rows(stream, restarts_at=(), n_recording: int | None = None) -> np.ndarray:
    """The sample of the played recording that each row of a live stream is, by the board's counter.

    The host may miss frames: those the board sent before the port was
    opened, or around a reboot. Row ``i`` is therefore matched by its
    ``board_sample`` (1, 2, ... from each start of the board), not by its
    position: after ``k`` reboots (the counter going back) it is sample
    ``restarts_at[k - 1] + board_sample - 1`` of the recording, ``restarts_at``
    being where :func:`~driftlib.emulator.serve_recording` rebooted the board.

    >>> import pandas as pd
    >>> stream = pd.DataFrame({"board_sample": [3, 4, 5, 1, 2]})  # 2 frames missed, then a reboot at 5
    >>> recording_rows(stream, restarts_at=[5]).tolist()
    [2, 3, 4, 5, 6]
    """
    seq = _board_samples(stream)
    reboots = stream_restarts(stream)
    segment = np.searchsorted(reboots, np.arange(len(seq)), side="right")  # reboots seen before each row
    starts = np.array([0, *sorted(int(i) for i in restarts_at)], np.int64)
    if len(reboots) >= len(starts):
        raise ValueError(f"the stream shows {len(reboots)} board restart(s) but the recording has "
                         f"{len(starts) - 1} (restarts_at={list(restarts_at)})")
    rows = starts[segment] + seq - 1
    if n_recording is not None and len(rows) and (rows.min() < 0 or rows.max() >= n_recording):
        raise ValueError(f"the stream's board_sample reaches sample {rows.max()} of a recording of {n_recording}")
    return rows


def session_report(model, stream, truth_deg, restarts_at=(), names=None):
    """Per segment of a live session (between board restarts): samples, RMSE against the truth, alarms.

    ``stream`` is the table :func:`run_live` returns, ``truth_deg`` the true
    angle per sample of the played recording (the emulated rig's),
    ``restarts_at`` the sample index of each restart in that recording. Each
    row is compared with the truth of the sample the board sent it as
    (:func:`recording_rows`), so frames the host missed do not shift the
    rest: ``samples_missed`` counts them (samples of the segment up to its
    last row received that the host never got). ``max_offline_gap_deg`` is
    the largest difference between the live estimate and
    :meth:`~driftlib.saved_model.SavedModel.predict` on the same voltages
    (for a routed model, :func:`replay_stream` with the default
    :class:`LiveConfig`, restarted where the stream restarted): live
    inference equals the offline one.
    """
    import pandas as pd

    from .strategies import rmse_deg

    n = len(stream)
    truth_deg = np.asarray(truth_deg, float)
    rows = recording_rows(stream, restarts_at, len(truth_deg))
    starts = [0, *sorted(int(i) for i in restarts_at)]
    edges = [0, *stream_restarts(stream), n]
    voltage = stream["voltage_v"].to_numpy()
    offline = replay_stream(model, voltage, restarts_at=edges[1:-1])[0] if model.routes \
        else model.predict(voltage)
    estimate = stream["angle_deg_estimate"].to_numpy()
    truth = truth_deg[rows]
    events = stream["event"].fillna("").astype(str)
    out = []
    for k, (a, b) in enumerate(zip(edges, edges[1:])):
        out.append({"segment": names[k] if names else k, "samples": b - a,
                    "samples_missed": int(rows[b - 1] - starts[k] + 1 - (b - a)) if b > a else 0,
                    "rmse_deg": rmse_deg(estimate[a:b], truth[a:b]),
                    "drift_alarms": int(events.iloc[a:b].str.contains("drift alarm").sum()),
                    "board_restarts": int(events.iloc[a:b].str.contains("restarted").sum()),
                    "max_offline_gap_deg": float(np.max(np.abs(estimate[a:b] - offline[a:b])))})
    return pd.DataFrame(out)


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
    from .study import samples_at_rate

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


def inference_benchmark(net, samples: int = 20000, seed: int = 0) -> dict:
    """Per-sample latency of :class:`StreamingEstimator` on this core (one thread): mean, p99, rate."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        voltage = np.random.default_rng(seed).normal(0.0, 0.1, samples)
        est = StreamingEstimator(net)
        for v in voltage[:200]:  # warm-up
            est.step(v)
        times = np.empty(samples)
        for i, v in enumerate(voltage):
            start = time.perf_counter()
            est.step(v)
            times[i] = time.perf_counter() - start
    finally:
        torch.set_num_threads(threads)
    return {"samples": samples, "mean_us": round(float(times.mean() * 1e6), 2),
            "p99_us": round(float(np.quantile(times, 0.99) * 1e6), 2),
            "rate_khz": round(float(1e-3 / times.mean()), 1)}

"""A live session: the board's stream in, one row per frame out, adapted and routed as it goes.

:class:`LiveSession` ties a serial port (and optionally a camera) to the
streaming estimator, the stream gate and, for a routed model, the router:
each frame becomes one row of the output file (time, voltage, pressure,
estimate, the camera's angle when there is one, the gate's distance, any
event); a board restart is reported as such. A sample beyond the voltages
the reading network was trained on (for a routed model: its expert's
session; else every learnt session) is marked ``beyond_learnt``, and the
first of each excursion is an event: the estimate there is an
extrapolation, which the network may do badly. With a camera, after an alarm
or a restart it collects one session of labelled samples and adapts a copy
of the model in a background thread, then swaps the new weights in without
stopping the stream (the LSTM's state carries on). A swap of expert by the
router is an event of the output file too.
"""
from __future__ import annotations

import copy
import sys
import threading
import time
from collections import deque
from pathlib import Path

import numpy as np

from ..stopping import StopOnInterrupt
from .config import LiveConfig
from .estimator import StreamingEstimator
from .router import StreamRouter
from .stream_gate import SIGNATURE_GATE_CONFIG, SignatureGate, StreamGate

__all__ = ["COLUMNS", "LiveSession", "run_live"]


#: The live table's columns. ``board_sample`` is the frame's sequence number, the
#: board's own count of its samples (it starts again at 1 after a reboot), so a
#: row can be matched to what the board measured even where the host missed
#: frames (before it opened the port, while the board rebooted). ``beyond_learnt``
#: is 1 where the voltage is outside what the reading network was trained on.
COLUMNS = ("time_s", "board_sample", "voltage_v", "pressure_bar", "angle_deg_estimate", "angle_deg_camera",
           "gate_distance_v", "beyond_learnt", "event")


class LiveSession:
    """One live session: a reader of frames, a saved model, optionally a camera and tracker.

    ``reader`` is a :class:`driftlib.serial_reader.SerialReader` (any port);
    ``camera`` anything with the :class:`driftlib.camera.VideoSource`
    interface, with ``tracker`` a :class:`driftlib.camera.MarkerTracker`.
    """

    def __init__(self, model, reader, out: str | Path, config: LiveConfig = LiveConfig(), camera=None,
                 tracker=None, progress=True, overwrite: bool = False):
        from ..frame import ADC_BITS, ADC_REFERENCE_V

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
        if config.drift_gate == "signature":
            self.gate = SignatureGate(self._gate_references(), config.signature_window_samples,
                                      config.gate_check_every_samples, threshold_v=0.0,
                                      signature_config=SIGNATURE_GATE_CONFIG.at_sample_rate(model.sample_rate_hz))
        else:
            self.gate = StreamGate(self._gate_references(), config.gate_window_samples,
                                   config.gate_check_every_samples, threshold_v=0.0)
        self._calibrate_gate()
        self._lsb = ADC_REFERENCE_V / 2 ** ADC_BITS
        self.events: list[tuple[float, str]] = []
        pulses = self.gate.pulses_per_window if config.drift_gate == "signature" else None
        if pulses is not None and not pulses >= 2:  # NaN (no pulse period) too
            # Said once, before the stream: the alarm this session offers will not come.
            held = "no pulses" if not np.isfinite(pulses) else f"{pulses:.1f} pulses"
            window_s = config.signature_window_samples / model.sample_rate_hz
            self._event(0.0, f"warning: the signature gate's {window_s:.0f} s window holds {held} of the learnt "
                             "sessions, and a signature needs two: it will not tell a restart of the finger "
                             "(a board reboot is still reported)")
        self.samples = 0
        self.step_seconds = 0.0
        self.samples_beyond_learnt = 0
        self._inside_since_beyond: int | None = None  # samples inside the learnt range since the last beyond
        self._learnt_range_v = self._reader_range_v()
        self._collect: list | None = None       # (voltage, angle) of the session being collected
        self._thread: threading.Thread | None = None
        self._adapted = None                     # a model adapted in the background, to swap in
        self._lock = threading.Lock()

    def _learnt_signals(self) -> list:
        """The training voltages of the sessions the model learnt (what it knows, when none are flagged)."""
        learnt = [s.train_voltage_v for s, ok in zip(self.model.sessions, self.model.learnt) if ok]
        return learnt or self.model.known_signals()

    def _reader_range_v(self) -> tuple[float, float]:
        """The voltages the network reading the stream was trained on, widened by the margin: (low, high)."""
        if self.router is not None:
            signals = [self.model.sessions[self.router.session].train_voltage_v]
        else:
            signals = self._learnt_signals()
        volts = np.concatenate([np.asarray(s, float).reshape(-1) for s in signals])
        low, high = float(volts.min()), float(volts.max())
        margin = self.config.beyond_learnt_margin * (high - low)
        return low - margin, high + margin

    def _beyond_learnt(self, t, volts) -> tuple[bool, str]:
        """Whether ``volts`` is beyond the reading network's range; an event for the first of an excursion.

        An excursion ends after a gate window (``signature_window_samples``)
        inside the range, so a stream whose every pulse overshoots says so
        once, not at every pulse.
        """
        low, high = self._learnt_range_v
        if low <= volts <= high:
            if self._inside_since_beyond is not None:
                self._inside_since_beyond += 1
            return False, ""
        self.samples_beyond_learnt += 1
        new = self._inside_since_beyond is None or self._inside_since_beyond >= self.config.signature_window_samples
        self._inside_since_beyond = 0
        if not new:
            return True, ""
        reader = "the reading expert's session" if self.router is not None else "the learnt sessions"
        return True, self._event(t, f"beyond the learnt voltages: {volts:.3f} V is outside the {low:.3f} to "
                                    f"{high:.3f} V of {reader} (margin included) so the estimate "
                                    "extrapolates")

    def _gate_references(self) -> list:
        """What the gate compares the stream with.

        The Wasserstein gate: the model's gate buffer (a first cycle of each
        session). The signature gate: each learnt session's whole training
        recording, so that a signature holds the session's whole staircase.
        """
        return self._learnt_signals() if self.config.drift_gate == "signature" else self.model.known_signals()

    def _calibrate_gate(self):
        """References: what the model knows; threshold: from every window of its learnt sessions."""
        self.gate.set_references(self._gate_references())
        self.gate.threshold_v = self.gate.calibrate(self._learnt_signals())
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
        self._learnt_range_v = self._reader_range_v()
        return self._event(t, f"adapted in {seconds:.1f} s; estimates use the new weights from here on")

    def _route(self, t, volts) -> str:
        """A routed model: the router hears the sample; an event when it swaps the expert."""
        if self.router is None or not self.router.update(volts):
            return ""
        self.router.warm(self.estimator)
        self._learnt_range_v = self._reader_range_v()
        name = self.model.sessions[self.router.session].experiment
        return self._event(t, f"routed: the expert of session {name!r} reads the stream from here on")

    # The loop -----------------------------------------------------------------------------
    def run(self) -> dict:
        """Read the stream until ``config.seconds`` (or Ctrl-C); return a summary."""
        from ..clock import BoardClock

        clock = BoardClock()
        cfg = self.config
        self._cam_frames: deque = deque(maxlen=4)  # (t, angle) of the newest camera frames with both markers
        self._last_cam_t = None
        self._camera_done = self.camera is None
        self._host_start = None
        t, angle = 0.0, float("nan")
        last_print = time.monotonic()
        printed_samples, printed_time = 0, time.monotonic()
        ended = "stream ended"
        with self.out.open("w") as fh, StopOnInterrupt() as stop:
            fh.write(",".join(COLUMNS) + "\n")
            try:
                while (cfg.seconds is None or t < cfg.seconds) and not stop.requested:
                    for f in self.reader.read_available():
                        if not clock.started:
                            self._host_start = time.monotonic()
                        t = clock.time_s(f, self.reader.stats.rate_hz)
                        if cfg.seconds is not None and t >= cfg.seconds:
                            break
                        angle = self._frame(f, t, fh)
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
                                "samples_beyond_learnt": self.samples_beyond_learnt,
                                "inference_khz": self.samples / self.step_seconds / 1e3 if self.step_seconds else None}
        if self._thread is not None:
            self._thread.join()
            self._swap_if_ready(t)
        stop.raise_if_requested()  # Ctrl-C: every row is written; now let the caller know
        return self.summary

    def _frame(self, f, t: float, fh) -> float:
        """One frame at stream time ``t``: estimate, route, gate, collect, swap; its row written. Returns the angle."""
        cfg = self.config
        event = ""
        if f.after_restart:
            event = self._event(t, "the board restarted (the rig was restarted?)")
            if self.router is not None:
                self.router.restart()
            self._inside_since_beyond = None  # a new session: its first excursion is said again
            event = self._start_collecting(t, "restart") or event
        angle_cam = self._camera_angle(self._read_camera_until(t), t)
        volts = (f.a0 - cfg.zero_counts) * self._lsb
        start = time.perf_counter()
        offset = 0.0 if self.router is None else self.router.offset_v
        angle = self.estimator.step(volts - offset)
        self.step_seconds += time.perf_counter() - start
        self.samples += 1
        event = self._route(t, volts) or event
        beyond, said = self._beyond_learnt(t, volts - offset)  # what the reading network sees
        event = event or said  # a restart's or a route's event keeps the row (every event is in .events)
        distance = self.gate.update(volts)
        if distance is not None and self.gate.alarm and self.gate.above == self.gate.patience:
            event = self._event(t, f"drift alarm ({cfg.drift_gate} gate): the signal is {distance:.4f} V from "
                                   f"anything the model learnt (threshold {self.gate.threshold_v:.4f} V)")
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
                 f"{'' if distance is None else f'{distance:.6f}'},{int(beyond)},{event}\n")
        return angle

    def _read_camera_until(self, t: float) -> deque:
        """The camera's frames up to stream time ``t`` tracked; the newest angles with both markers."""
        while not self._camera_done and (self._last_cam_t is None or self._last_cam_t < t):
            item = self.camera.read()
            if item is None:
                self._camera_done = True
                break
            tc, image = item
            if self.camera.live:  # a live camera's clock is the host's; the stream's starts at its first frame
                tc -= self._host_start
            self._last_cam_t = tc
            obs = self.tracker.update(image)
            if not np.isnan(obs.angle_deg):
                self._cam_frames.append((tc, obs.angle_deg))
        return self._cam_frames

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

    from ..camera import MarkerTracker
    from ..serial_reader import SerialConfig, SerialReader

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

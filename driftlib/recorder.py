"""Synchronised recorder: sensor frames and camera angles into one experiment file.

Clock: the board's microsecond timestamps, from its first frame, are the
recording's time axis (``time_s``). A live camera's frames are timed by the
host's monotonic clock from the moment that first frame arrived; a video
file's by index / fps from the same start.

Angle onto the sensor timeline: each sensor sample gets the camera angle
interpolated linearly between the two camera frames around it, *only if
those frames are at most* ``max_interp_gap_s`` *apart* (default 0.1 s, three
frames at 30 fps). A frame with a missing marker is a gap. Samples inside a
longer gap are not written (the format has no missing values); each gap is
recorded in the sidecar with its start, end and the samples it cost.

Board restarts: a restart of the board (a reset, a brown-out) starts its
sequence number and ``micros()`` again; the parser marks the first frame
after it and :class:`driftlib.clock.BoardClock` goes on one nominal sample
period after the last sample before it. The restart is listed in the
sidecar and recording continues: it is neither 2^32 dropped samples nor an end.

Rows are written in the study format as soon as their angle is known, one
line at a time and flushed, so a crash leaves a valid file up to its last
complete line. A sidecar ``<file>.json`` records port, rate, firmware
version, samples written and dropped, restarts, camera frames and gaps,
start time, whether the recording completed and why it ended; it is written
at the start (``completed: false``), rewritten at every progress line and at
the end, also when the recording is interrupted (Ctrl-C) or fails.

An existing recording is never replaced unless ``overwrite=True``.
"""
from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from .clock import BoardClock
from .frame import ADC_BITS, ADC_REFERENCE_V, counts_to_volts
from .stopping import StopOnInterrupt
from .study import format_row

__all__ = ["RecorderConfig", "RecordingSummary", "RecordingExists", "check_output", "record", "record_session"]


class RecordingExists(FileExistsError):
    """The output file (or its sidecar) is already there and ``overwrite`` was not given."""


@dataclass(frozen=True)
class RecorderConfig:
    """How long to record and how to turn raw counts into the study's columns."""

    seconds: float = 60.0
    max_interp_gap_s: float = 0.1        # longest camera gap the angle is interpolated across
    zero_counts: float = 2048            # follower biased at mid-rail
    pressure_v_per_bar: float = 3.0      # pressure sensor sensitivity
    progress_every_s: float = 0.5


@dataclass
class RecordingSummary:
    """The sidecar's contents."""

    port: str
    camera: str
    rate_hz: float | None = None
    firmware_version: str | None = None
    start_time_utc: str = ""
    completed: bool = False
    ended: str = "running"               # "duration reached", "interrupted", "stream ended", or the error
    seconds_recorded: float = 0.0        # recording clock of the last sensor sample
    samples_written: int = 0
    samples_dropped: int = 0             # sequence gaps on the serial link
    samples_without_angle: int = 0       # inside camera gaps longer than max_interp_gap_s
    checksum_errors: int = 0
    inconsistent_frames: int = 0         # intact check, impossible sequence/time jump: dropped
    parse_errors: int = 0
    overlong_lines: int = 0
    garbage_bytes: int = 0
    camera_frames: int = 0
    camera_frames_missing_marker: int = 0
    angle_gaps: list = field(default_factory=list)   # [start_s, end_s, samples]
    disconnects: list = field(default_factory=list)  # [down_s, up_s, attempts]
    restarts: list = field(default_factory=list)     # [t_s, last seq before, first seq after]
    max_interp_gap_s: float = 0.1


def _write_sidecar(path: Path, summary: RecordingSummary) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(asdict(summary), indent=2) + "\n")
    tmp.replace(path)


def check_output(out: Path, overwrite: bool) -> Path:
    """The sidecar path of ``out``; raises when ``out`` is a folder or exists and not ``overwrite``."""
    out = Path(out)
    sidecar = Path(str(out) + ".json")
    if out.is_dir():
        raise IsADirectoryError(f"{out} is a folder; expected an experiment file such as {out / '0.txt'}")
    if not overwrite:
        for path in (out, sidecar):
            if path.exists():
                raise RecordingExists(f"{path} already exists; pass overwrite=True (--overwrite) to replace it")
    return sidecar


class _Recording:
    """The state of one :func:`record` run: samples waiting for their angle, camera frames, clock, gaps.

    A sensor sample is written once the camera frames around it are known
    (:meth:`resolve`), so samples wait in ``pending`` while the camera lags.
    """

    def __init__(self, reader, camera, tracker, fh, sidecar: Path, summary: RecordingSummary,
                 config: RecorderConfig):
        self.reader, self.camera, self.tracker, self.config = reader, camera, tracker, config
        self.fh, self.sidecar, self.summary = fh, sidecar, summary
        self.lsb = ADC_REFERENCE_V / 2 ** ADC_BITS
        self.pending = []          # sensor samples waiting for their angle: (t_s, volts, bar)
        self.last_cam_t, self.last_cam_angle = None, float("nan")  # newest camera frame (recording clock)
        self.valid_t, self.valid_a = [], []  # frames with both markers, trimmed as samples are written
        self.clock = BoardClock()  # micros() wraps and board restarts, on the recording clock
        self.integral = 0.0
        self.prev = None           # (t_s, volts) of the last written row
        self.gap_start, self.gap_samples = None, 0
        self.latest_sensor_t = -np.inf
        self.camera_done = False
        self.last_print = 0.0
        self.host_start = time.monotonic()

    def update_summary(self) -> None:
        st, summary = self.reader.stats, self.summary
        summary.rate_hz, summary.firmware_version = st.rate_hz, st.firmware_version
        summary.samples_dropped, summary.checksum_errors = st.dropped_samples, st.checksum_errors
        summary.parse_errors, summary.overlong_lines = st.parse_errors, st.overlong_lines
        summary.inconsistent_frames = st.inconsistent_frames
        summary.garbage_bytes = st.garbage_bytes
        summary.disconnects = [[d.down_s, d.up_s, d.attempts] for d in self.reader.disconnects]
        summary.seconds_recorded = max(float(self.latest_sensor_t), 0.0)

    def emit(self, t, v, p, angle, raw_angle) -> None:
        """One row of the study format, flushed; the voltage's integral carried on (trapezoids)."""
        if self.prev is not None:
            self.integral += 0.5 * (v + self.prev[1]) * (t - self.prev[0])
        self.prev = (t, v)
        self.fh.write(format_row((round(t, 6), round(p, 5), round(self.integral, 6), round(v, 6),
                                  round(angle, 6), round(raw_angle, 6), 0.0)))
        self.fh.flush()
        self.summary.samples_written += 1

    def resolve(self, final=False) -> None:
        """Write (or give up on) every pending sample whose bracketing frames are known."""
        valid_t, valid_a, summary = self.valid_t, self.valid_a, self.summary
        while self.pending:
            t, v, p = self.pending[0]
            # Valid frames older than the one just before t are never needed again.
            while len(valid_t) > 1 and valid_t[1] <= t:
                valid_t.pop(0)
                valid_a.pop(0)
            before = bool(valid_t) and valid_t[0] <= t
            after = next((k for k, tc in enumerate(valid_t) if tc >= t), None)
            if after is None and not final:
                # No good frame at or after t yet: wait, unless the camera is
                # already past the longest gap we would bridge.
                if self.last_cam_t is None or self.last_cam_t - t <= self.config.max_interp_gap_s:
                    return
            self.pending.pop(0)
            ok = before and after is not None and \
                valid_t[after] - valid_t[0] <= self.config.max_interp_gap_s
            if ok:
                t0, t1 = valid_t[0], valid_t[after]
                w = 0.0 if t1 == t0 else (t - t0) / (t1 - t0)
                angle = (1 - w) * valid_a[0] + w * valid_a[after]
                if self.gap_start is not None:
                    summary.angle_gaps.append([self.gap_start, t, self.gap_samples])
                    self.gap_start, self.gap_samples = None, 0
                self.emit(t, v, p, angle, valid_a[0])
            else:
                summary.samples_without_angle += 1
                self.gap_start = t if self.gap_start is None else self.gap_start
                self.gap_samples += 1

    def read_sensor(self, frames) -> None:
        """The board's new frames onto the recording clock; those inside the recording wait for an angle."""
        config = self.config
        for f in frames:
            if not self.clock.started:
                self.host_start = time.monotonic()
            t = self.clock.time_s(f, self.reader.stats.rate_hz)
            if f.after_restart:
                last_seq, first_seq = self.reader.stats.restart_seqs[-1]
                self.summary.restarts.append([t, last_seq, first_seq])
            if t <= self.latest_sensor_t or t >= config.seconds:
                self.latest_sensor_t = max(self.latest_sensor_t, t)
                continue
            self.latest_sensor_t = t
            self.pending.append((t, float(counts_to_volts(f.a0, config.zero_counts)),
                                 f.a1 * self.lsb / config.pressure_v_per_bar))

    def read_camera(self) -> None:
        """Camera frames up to the newest sensor sample (plus one frame), tracked."""
        while not self.camera_done and self.clock.started and (
                self.last_cam_t is None or self.last_cam_t <= self.latest_sensor_t):
            item = self.camera.read()
            if item is None:
                self.camera_done = True
                break
            tc, frame = item
            if self.camera.live:
                tc -= self.host_start  # monotonic time of the frame -> recording clock
            obs = self.tracker.update(frame)
            self.summary.camera_frames += 1
            self.summary.camera_frames_missing_marker += int(obs.missing)
            self.last_cam_t, self.last_cam_angle = tc, obs.angle_deg
            if not np.isnan(obs.angle_deg):
                self.valid_t.append(tc)
                self.valid_a.append(obs.angle_deg)

    def report(self, progress) -> None:
        """Every ``progress_every_s``: the sidecar rewritten and, with ``progress``, one status line."""
        if time.monotonic() - self.last_print <= self.config.progress_every_s:
            return
        self.last_print = time.monotonic()
        self.update_summary()
        _write_sidecar(self.sidecar, self.summary)
        if progress:
            prev, pending, stats = self.prev, self.pending, self.reader.stats
            v_now = pending[-1][1] if pending else (prev[1] if prev else float("nan"))
            print(f"\r{max(self.latest_sensor_t, 0):6.1f}/{self.config.seconds:.0f} s  samples "
                  f"{self.summary.samples_written}  dropped {stats.dropped_samples}  "
                  f"restarts {stats.restarts}  V {v_now:+.4f}  "
                  f"angle {self.last_cam_angle:6.1f} deg", end="", file=sys.stderr, flush=True)

    def finish(self) -> None:
        """The samples still waiting written or given up, the last gap closed, the sidecar final."""
        self.resolve(final=True)
        if self.gap_start is not None:
            self.summary.angle_gaps.append([self.gap_start, None, self.gap_samples])
        self.update_summary()
        self.summary.completed = self.summary.ended == "duration reached"
        _write_sidecar(self.sidecar, self.summary)


def record(reader, camera, tracker, out: str | Path, config: RecorderConfig = RecorderConfig(),
           port_name: str = "", camera_name: str = "", progress=True,
           overwrite: bool = False) -> RecordingSummary:
    """Record ``config.seconds`` of sensor and camera into ``out`` (study format) + sidecar.

    A KeyboardInterrupt or an error of the port ends the recording: what was
    recorded stays, the sidecar says how it ended, and the exception goes on.
    """
    out = Path(out)
    sidecar = check_output(out, overwrite)
    out.parent.mkdir(parents=True, exist_ok=True)
    summary = RecordingSummary(port=port_name, camera=camera_name, max_interp_gap_s=config.max_interp_gap_s,
                               start_time_utc=datetime.now(timezone.utc).isoformat(timespec="seconds"))
    _write_sidecar(sidecar, summary)
    with out.open("w") as fh, StopOnInterrupt() as stop:
        rec = _Recording(reader, camera, tracker, fh, sidecar, summary, config)
        try:
            while rec.latest_sensor_t < config.seconds and not stop.requested:
                frames = reader.read_available()
                rec.read_sensor(frames)
                rec.read_camera()
                rec.resolve()
                rec.report(progress)
                if not frames and rec.camera_done and rec.latest_sensor_t < 0:
                    break
            summary.ended = "duration reached" if rec.latest_sensor_t >= config.seconds else \
                "interrupted" if stop.requested else "stream ended"
        except KeyboardInterrupt:
            summary.ended = "interrupted"
            raise
        except Exception as err:
            summary.ended = f"{type(err).__name__}: {err}"
            raise
        finally:
            rec.finish()
            fh.close()
            if summary.samples_written == 0 and not summary.completed:
                out.unlink()  # nothing was recorded: leave no empty file to refuse the next try
                sidecar.unlink()
                if progress:
                    print(file=sys.stderr)  # end the progress line
            elif progress:
                print(f"\nwrote {summary.samples_written} samples to {out} ({summary.ended})", file=sys.stderr)
    stop.raise_if_requested()  # Ctrl-C: everything is written; now let the caller know
    return summary


def record_session(out, seconds: float, port: str, camera, rate_hz: float = 30.0, baud: int = 250000,
                   tracker_config=None, progress=True, overwrite: bool = False,
                   set_rate: bool = True) -> RecordingSummary:
    """Open the board and the camera, record one experiment, close everything.

    ``port`` is a pyserial URL (or a pty path, such as an emulated board's);
    ``camera`` a camera index, a video file, or any object with the
    :class:`driftlib.camera.VideoSource` interface (``read``, ``close``,
    ``live``), such as :class:`driftlib.emulator.EmulatedCamera`. With
    ``set_rate`` the board is asked for ``rate_hz`` (``R<hz>``) first.
    """
    from .camera import MarkerTracker, TrackerConfig, VideoSource
    from .serial_reader import SerialConfig, SerialReader

    out = Path(out)
    check_output(out, overwrite)  # before touching any hardware
    if hasattr(camera, "read"):
        source, camera_name = camera, type(camera).__name__
    else:
        camera_name = str(camera)
        source = VideoSource(camera_name)  # a digit string is a camera index
    try:
        reader = SerialReader(SerialConfig(url=port, baudrate=baud))
        reader.open()
        try:
            if set_rate:
                reader.write(b"R%d\n" % int(rate_hz))
            return record(reader, source, MarkerTracker(tracker_config or TrackerConfig()), out,
                          RecorderConfig(seconds=seconds), port_name=port, camera_name=camera_name,
                          progress=progress, overwrite=overwrite)
        finally:
            reader.close()
    finally:
        source.close()

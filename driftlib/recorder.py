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

Rows are written in the study format as soon as their angle is known, one
line at a time and flushed, so a crash leaves a valid file up to its last
complete line. A sidecar ``<file>.json`` records port, rate, firmware
version, samples written and dropped, camera frames and gaps, start time and
whether the recording completed; it is written at the start
(``completed: false``) and rewritten at the end.
"""
from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from .frame import ADC_BITS, ADC_REFERENCE_V, counts_to_volts
from .study import format_row

__all__ = ["RecorderConfig", "RecordingSummary", "record", "record_session"]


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
    samples_written: int = 0
    samples_dropped: int = 0             # sequence gaps on the serial link
    samples_without_angle: int = 0       # inside camera gaps longer than max_interp_gap_s
    checksum_errors: int = 0
    parse_errors: int = 0
    overlong_lines: int = 0
    garbage_bytes: int = 0
    camera_frames: int = 0
    camera_frames_missing_marker: int = 0
    angle_gaps: list = field(default_factory=list)   # [start_s, end_s, samples]
    disconnects: list = field(default_factory=list)  # [down_s, up_s, attempts]
    max_interp_gap_s: float = 0.1


def _write_sidecar(path: Path, summary: RecordingSummary) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(asdict(summary), indent=2) + "\n")
    tmp.replace(path)


def record(reader, camera, tracker, out: str | Path, config: RecorderConfig = RecorderConfig(),
           port_name: str = "", camera_name: str = "", progress=True) -> RecordingSummary:
    """Record ``config.seconds`` of sensor and camera into ``out`` (study format) + sidecar."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    sidecar = Path(str(out) + ".json")
    summary = RecordingSummary(port=port_name, camera=camera_name, max_interp_gap_s=config.max_interp_gap_s,
                               start_time_utc=datetime.now(timezone.utc).isoformat(timespec="seconds"))
    _write_sidecar(sidecar, summary)
    lsb = ADC_REFERENCE_V / 2 ** ADC_BITS
    pending = []           # sensor samples waiting for their angle: (t_s, volts, bar)
    last_cam_t, last_cam_angle = None, float("nan")   # newest camera frame (recording clock)
    valid_t, valid_a = [], []      # frames with both markers, trimmed as samples are written
    t_us0 = None
    last_t_us = None
    unwrap = 0
    integral = 0.0
    prev = None            # (t_s, volts) of the last written row
    gap_start, gap_samples = None, 0
    latest_sensor_t = -np.inf
    camera_done = False
    last_print = 0.0
    host_start = time.monotonic()
    with out.open("w") as fh:
        def emit(t, v, p, angle, raw_angle):
            nonlocal integral, prev
            if prev is not None:
                integral += 0.5 * (v + prev[1]) * (t - prev[0])
            prev = (t, v)
            fh.write(format_row((round(t, 6), round(p, 5), round(integral, 6), round(v, 6),
                                 round(angle, 6), round(raw_angle, 6), 0.0)))
            fh.flush()
            summary.samples_written += 1

        def resolve(final=False):
            """Write (or give up on) every pending sample whose bracketing frames are known."""
            nonlocal gap_start, gap_samples
            while pending:
                t, v, p = pending[0]
                # Valid frames older than the one just before t are never needed again.
                while len(valid_t) > 1 and valid_t[1] <= t:
                    valid_t.pop(0)
                    valid_a.pop(0)
                before = bool(valid_t) and valid_t[0] <= t
                after = next((k for k, tc in enumerate(valid_t) if tc >= t), None)
                if after is None and not final:
                    # No good frame at or after t yet: wait, unless the camera is
                    # already past the longest gap we would bridge.
                    if last_cam_t is None or last_cam_t - t <= config.max_interp_gap_s:
                        return
                pending.pop(0)
                ok = before and after is not None and \
                    valid_t[after] - valid_t[0] <= config.max_interp_gap_s
                if ok:
                    t0, t1 = valid_t[0], valid_t[after]
                    w = 0.0 if t1 == t0 else (t - t0) / (t1 - t0)
                    angle = (1 - w) * valid_a[0] + w * valid_a[after]
                    if gap_start is not None:
                        summary.angle_gaps.append([gap_start, t, gap_samples])
                        gap_start, gap_samples = None, 0
                    emit(t, v, p, angle, valid_a[0])
                else:
                    summary.samples_without_angle += 1
                    gap_start = t if gap_start is None else gap_start
                    gap_samples += 1

        while latest_sensor_t < config.seconds:
            frames = reader.read_available()
            for f in frames:
                if t_us0 is None:
                    t_us0 = f.t_us
                    host_start = time.monotonic()
                if last_t_us is not None and f.t_us < last_t_us:
                    unwrap += 2 ** 32   # micros() wrapped (every 71.6 minutes)
                last_t_us = f.t_us
                t = (f.t_us + unwrap - t_us0) / 1e6
                if t <= latest_sensor_t or t >= config.seconds:
                    latest_sensor_t = max(latest_sensor_t, t)
                    continue
                latest_sensor_t = t
                pending.append((t, float(counts_to_volts(f.a0, config.zero_counts)),
                                f.a1 * lsb / config.pressure_v_per_bar))
            # Read camera frames up to the newest sensor sample (plus one frame).
            while not camera_done and t_us0 is not None and (
                    last_cam_t is None or last_cam_t <= latest_sensor_t):
                item = camera.read()
                if item is None:
                    camera_done = True
                    break
                tc, frame = item
                if camera.live:
                    tc -= host_start  # monotonic time of the frame -> recording clock
                obs = tracker.update(frame)
                summary.camera_frames += 1
                summary.camera_frames_missing_marker += int(obs.missing)
                last_cam_t, last_cam_angle = tc, obs.angle_deg
                if not np.isnan(obs.angle_deg):
                    valid_t.append(tc)
                    valid_a.append(obs.angle_deg)
            resolve()
            if progress and time.monotonic() - last_print > config.progress_every_s:
                last_print = time.monotonic()
                v_now = pending[-1][1] if pending else (prev[1] if prev else float("nan"))
                a_now = last_cam_angle
                print(f"\r{max(latest_sensor_t, 0):6.1f}/{config.seconds:.0f} s  samples "
                      f"{summary.samples_written}  dropped {reader.stats.dropped_samples}  "
                      f"V {v_now:+.4f}  angle {a_now:6.1f} deg", end="", file=sys.stderr, flush=True)
            if not frames and camera_done and latest_sensor_t < 0:
                break
        resolve(final=True)
    if gap_start is not None:
        summary.angle_gaps.append([gap_start, None, gap_samples])
    st = reader.stats
    summary.rate_hz, summary.firmware_version = st.rate_hz, st.firmware_version
    summary.samples_dropped, summary.checksum_errors = st.dropped_samples, st.checksum_errors
    summary.parse_errors, summary.overlong_lines = st.parse_errors, st.overlong_lines
    summary.garbage_bytes = st.garbage_bytes
    summary.disconnects = [[d.down_s, d.up_s, d.attempts] for d in reader.disconnects]
    summary.completed = True
    _write_sidecar(sidecar, summary)
    if progress:
        print(f"\nwrote {summary.samples_written} samples to {out}", file=sys.stderr)
    return summary


def record_session(out, seconds: float, port: str | None = None, camera=None, rate_hz: float = 30.0,
                   baud: int = 250000, emulate: bool = False, seed: int = 0, speed: float = 1.0,
                   tracker_config=None, occlude_frames=(), progress=True) -> RecordingSummary:
    """Open board and camera (or their emulations), record one experiment, close everything.

    With ``emulate`` the board is :class:`driftlib.emulator.EmulatedDue` on a
    pty streaming twin recording ``seed`` at ``speed`` x real time, and the
    camera a synthetic video of the same recording.
    """
    import tempfile

    from .camera import MarkerTracker, TrackerConfig, VideoSource
    from .emulator import emulated_rig
    from .serial_reader import SerialConfig, SerialReader

    board = None
    if emulate:
        workdir = tempfile.mkdtemp(prefix="driftlib-emulated-")
        port, video, board = emulated_rig(seconds, workdir, rate_hz, seed, speed, occlude_frames)
        camera = str(video)
        if progress:
            print(f"emulated board on {port}, synthetic camera {video}", file=sys.stderr)
    reader = SerialReader(SerialConfig(url=port, baudrate=baud))
    reader.open()
    if not emulate:
        reader.write(b"R%d\n" % int(rate_hz))
    camera = str(camera)
    source = VideoSource(int(camera) if camera.isdigit() else camera, fps=rate_hz if emulate else None)
    try:
        return record(reader, source, MarkerTracker(tracker_config or TrackerConfig()), out,
                      RecorderConfig(seconds=seconds), port_name=port, camera_name=camera,
                      progress=progress)
    finally:
        reader.close()
        source.close()
        if board is not None:
            board.stop()

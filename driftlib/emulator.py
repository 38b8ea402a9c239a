"""Hardware-free acquisition: an emulated Arduino Due and a synthetic camera, from the twin.

The emulation plugs in where the hardware does, so nothing downstream
imports this module:

- :class:`EmulatedDue` turns a twin recording back into the firmware's exact
  byte stream (banner, then one frame per sample with the raw ADC counts)
  and serves it over a pseudo-terminal, paced like the real board: its
  device path is a serial port for :class:`driftlib.serial_reader.SerialReader`
  as ``/dev/ttyACM0`` is. A mid-session restart of the rig reboots the
  emulated board: banner again, sequence numbers and ``micros()`` from the
  start, and the twin's next restart (new offset, sensitivity, hysteresis).
- :class:`EmulatedCamera` draws the finger at the recording's angles frame
  by frame (:func:`draw_finger`) and has the interface of
  :class:`driftlib.camera.VideoSource` (``read``, ``close``, ``live``), so a
  recorder reads it as it reads a video file; nothing is written to disk.
- :func:`emulated_rig` starts both for one session.

Example
-------
>>> from driftlib.twin import TwinConfig, draw_restart, simulate_recording
>>> cfg = TwinConfig(n_samples=3)
>>> due = EmulatedDue(simulate_recording(draw_restart(cfg, 0), cfg, 0))
>>> lines = list(due.stream())
>>> lines[0].startswith(b"# driftlib-due")
True
>>> len(lines)
4
"""
from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from .frame import ADC_BITS, ADC_REFERENCE_V, encode_banner, encode_frame
from .geometry import marker_positions_px

__all__ = ["EmulatedDue", "EmulatedCamera", "EmulatedRig", "emulated_rig", "emulated_recording", "join_recordings",
           "serve_recording",
           "draw_finger", "render_video", "PRESSURE_V_PER_BAR"]

FIRMWARE_VERSION = "2.0.0-emulated"
PRESSURE_V_PER_BAR = 3.0   # pressure sensor output (V) per bar, ratiometric on 3.3 V
LSB_V = ADC_REFERENCE_V / 2 ** ADC_BITS


class EmulatedDue:
    """The firmware's output for a recording (columns as in :mod:`driftlib.study`)."""

    def __init__(self, recording: pd.DataFrame, rate_hz: float = 30.0, zero_counts: int = 2048,
                 restarts_at=()):
        self.rate_hz = rate_hz
        self.recording = recording
        self.restarts_at = sorted(int(i) for i in restarts_at)  # sample indices where the board reboots
        self.a0 = np.clip(np.round(recording["voltage_v"].to_numpy() / LSB_V) + zero_counts,
                          0, 2 ** ADC_BITS - 1).astype(int)
        pressure_v = np.clip(recording["pressure_bar"].to_numpy(), 0, None) * PRESSURE_V_PER_BAR
        self.a1 = np.clip(np.round(pressure_v / LSB_V), 0, 2 ** ADC_BITS - 1).astype(int)
        t = recording["time_s"].to_numpy()
        self.t_us = np.round((t - t[0]) * 1e6).astype(np.int64) + 1000
        self.seq = np.arange(1, len(t) + 1)
        for i in self.restarts_at:  # after a reboot both counters start again
            self.t_us[i:] -= self.t_us[i] - 1000
            self.seq[i:] -= self.seq[i] - 1
        self._stop = threading.Event()

    def banner(self) -> bytes:
        return encode_banner(FIRMWARE_VERSION, self.rate_hz)

    def stream(self):
        """The byte lines the board sends: the banner, then one frame per sample."""
        yield self.banner()
        restarts = set(self.restarts_at)
        for i in range(len(self.a0)):
            frame = encode_frame(int(self.seq[i]), int(self.t_us[i]), int(self.a0[i]), int(self.a1[i]))
            yield self.banner() + frame if i in restarts else frame

    def serve_pty(self, speed: float = 1.0, start_delay_s: float = 0.5, linger_s: float = 60.0) -> str:
        """Stream over a new pseudo-terminal at ``speed`` x real time; return its device path.

        Like the real board, which reboots when the host opens its port and
        then prints its banner, streaming starts ``start_delay_s`` after the
        call, so a reader opened meanwhile sees the banner (pyserial empties
        the input buffer when it opens a port). After the last frame the port
        stays open until :meth:`stop` (at most ``linger_s``), so a slow reader
        loses nothing that was sent.
        """
        import tty

        master, slave = os.openpty()
        tty.setraw(slave)
        path = os.ttyname(slave)

        def run():
            if self._stop.wait(start_delay_s):
                os.close(master)
                os.close(slave)
                return
            start = time.monotonic()
            try:
                for i, line in enumerate(self.stream()):
                    if self._stop.is_set():
                        break
                    due = start + max(i - 1, 0) / self.rate_hz / speed
                    delay = due - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                    os.write(master, line)
                # Keep the port open until stop() (at most linger_s): a reader slower
                # than the stream (a camera to track, a loaded machine) still
                # drains what is buffered; closing the pty would throw it away.
                self._stop.wait(linger_s)
            finally:
                os.close(master)
                os.close(slave)

        self.thread = threading.Thread(target=run, daemon=True, name="emulated-due")
        self.thread.start()
        return path

    def stop(self):
        self._stop.set()


class EmulatedCamera:
    """A camera looking at the emulated finger: frames drawn at ``angle_deg``, one per call.

    Same interface as :class:`driftlib.camera.VideoSource` for a video file:
    ``read()`` gives ``(time_s, frame)`` (time = index / fps), then None at the
    end; ``live`` is False. ``occlude_frames`` hides the tip marker in those
    frames (a hand in front of it).
    """

    live = False

    def __init__(self, angle_deg, fps: float = 30.0, occlude_frames=()):
        self.angle_deg = np.asarray(angle_deg, float)
        self.fps = fps
        self.occlude_frames = set(occlude_frames)
        self.index = 0

    def read(self):
        if self.index >= len(self.angle_deg):
            return None
        i = self.index
        self.index += 1
        return i / self.fps, draw_finger(float(self.angle_deg[i]),
                                         occlude="b" if i in self.occlude_frames else None)

    def close(self):
        self.index = len(self.angle_deg)


def emulated_recording(seconds: float, rate_hz: float = 30.0, seed: int = 0, restart_at_s=None):
    """The twin recording an emulated session plays: ``seconds`` + 1 s at ``rate_hz``.

    With ``restart_at_s`` the rig is restarted then: from that sample on the
    recording is the twin's next restart (seed ``seed + 1``): the drift a
    real restart brings. Returns ``(recording, restart_index or None)``.
    """
    from .twin import TwinConfig, draw_restart, simulate_recording

    config = replace(TwinConfig(), n_samples=int(round((seconds + 1.0) * rate_hz)), sample_rate_hz=rate_hz)
    recording = simulate_recording(draw_restart(config, seed), config, seed)
    if restart_at_s is None:
        return recording, None
    cut = int(round(restart_at_s * rate_hz))
    if not 0 < cut < len(recording):
        raise ValueError(f"restart_at_s must lie inside the session (0 < t < {seconds + 1:g} s), got {restart_at_s}")
    after = simulate_recording(draw_restart(config, seed + 1), config, seed + 1)
    joined = pd.concat([recording.iloc[:cut], after.iloc[: len(recording) - cut]], ignore_index=True)
    joined["time_s"] = np.arange(len(joined)) / rate_hz
    return joined, cut


@dataclass
class EmulatedRig:
    """A running emulated session: ``port`` (a serial device path), ``camera``, the truth."""

    port: str
    camera: EmulatedCamera
    board: EmulatedDue
    recording: pd.DataFrame
    restart_index: int | None = None

    def stop(self):
        self.board.stop()
        self.camera.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def emulated_rig(seconds: float, rate_hz: float = 30.0, seed: int = 0, speed: float = 1.0,
                 occlude_frames=(), restart_at_s=None) -> EmulatedRig:
    """Start an emulated board (on a pty) and camera playing one twin recording.

    The board streams one second beyond ``seconds`` so a recorder of
    ``seconds`` always reaches its end. Use as a context manager, or call
    ``stop()``.

    Example
    -------
    >>> with emulated_rig(2.0, speed=20) as rig:
    ...     rig.port.startswith("/dev/")
    True
    """
    recording, cut = emulated_recording(seconds, rate_hz, seed, restart_at_s)
    return serve_recording(recording, rate_hz, speed, () if cut is None else (cut,), occlude_frames)


def join_recordings(recordings, rate_hz: float = 30.0):
    """Several sessions' recordings played one after the other, the rig restarted between them.

    Returns ``(recording, restarts_at)``: the recordings end to end on one
    clock at ``rate_hz``, and the sample index where each later one starts
    (where :func:`serve_recording` reboots the emulated board).
    """
    recordings = list(recordings)
    joined = pd.concat(recordings, ignore_index=True)
    joined["time_s"] = np.arange(len(joined)) / rate_hz
    return joined, list(np.cumsum([len(r) for r in recordings[:-1]]).astype(int))


def serve_recording(recording: pd.DataFrame, rate_hz: float = 30.0, speed: float = 1.0, restarts_at=(),
                    occlude_frames=()) -> EmulatedRig:
    """Play any recording (study columns) through an emulated board and camera.

    ``restarts_at``: sample indices where the board reboots (e.g. where two
    sessions' recordings were joined).
    """
    board = EmulatedDue(recording, rate_hz, restarts_at=restarts_at)
    camera = EmulatedCamera(recording["angle_deg"].to_numpy(), fps=rate_hz, occlude_frames=occlude_frames)
    first = min(restarts_at) if len(restarts_at) else None
    return EmulatedRig(board.serve_pty(speed), camera, board, recording, first)


def draw_finger(angle_deg: float, size=(480, 360), origin_px=(240.0, 40.0),
                finger_length_px: float = 220.0, marker_separation_px: float = 60.0,
                occlude: str | None = None) -> np.ndarray:
    """A synthetic camera frame: the finger bent by ``angle_deg`` with its two markers.

    ``occlude`` = ``"a"`` or ``"b"`` hides that marker (a hand in front of it).
    """
    w, h = size
    frame = np.full((h, w, 3), (60, 60, 60), np.uint8)          # grey background (BGR)
    a, b = marker_positions_px(np.array([angle_deg]), origin_px, finger_length_px,
                               marker_separation_px)
    tip = tuple(int(round(v)) for v in b[0])
    cv2.line(frame, tuple(int(v) for v in origin_px), tip, (40, 40, 170), 18, cv2.LINE_AA)  # red finger
    # Sub-pixel marker positions: draw with 4 fractional bits.
    for centre, colour, name in ((a[0], (0, 220, 230), "a"), (b[0], (220, 80, 20), "b")):
        if occlude != name:
            cv2.circle(frame, tuple(int(round(v * 16)) for v in centre), 8 * 16, colour, -1,
                       cv2.LINE_AA, shift=4)
    return frame


def render_video(angle_deg, path: str | Path, fps: float = 30.0, occlude_frames=()) -> Path:
    """Write a synthetic video of the finger at ``angle_deg`` per frame (MJPG in AVI)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    first = draw_finger(0.0)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps,
                             (first.shape[1], first.shape[0]))
    if not writer.isOpened():
        raise OSError(f"OpenCV cannot write MJPG video to {path}")
    hidden = set(occlude_frames)
    for i, angle in enumerate(np.asarray(angle_deg, float)):
        writer.write(draw_finger(float(angle), occlude="b" if i in hidden else None))
    writer.release()
    return path

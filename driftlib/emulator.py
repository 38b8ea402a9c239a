"""Hardware-free acquisition: an emulated Arduino Due and a synthetic camera, from the twin.

:class:`EmulatedDue` turns a twin recording back into the firmware's exact
byte stream (banner, then one frame per sample with the raw ADC counts)
and serves it over a pseudo-terminal, paced like the real board, so that
:class:`driftlib.serial_reader.SerialReader` reads it as it would read
``/dev/ttyACM0``. :func:`driftlib.camera.render_video` draws the matching
camera frames.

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

import numpy as np
import pandas as pd

from .frame import ADC_BITS, ADC_REFERENCE_V, encode_banner, encode_frame

__all__ = ["EmulatedDue", "emulated_rig", "PRESSURE_V_PER_BAR"]

FIRMWARE_VERSION = "1.0.0-emulated"
PRESSURE_V_PER_BAR = 3.0   # pressure sensor output (V) per bar, ratiometric on 3.3 V
LSB_V = ADC_REFERENCE_V / 2 ** ADC_BITS


class EmulatedDue:
    """The firmware's output for a recording (columns as in :mod:`driftlib.study`)."""

    def __init__(self, recording: pd.DataFrame, rate_hz: float = 30.0, zero_counts: int = 2048):
        self.rate_hz = rate_hz
        self.recording = recording
        self.a0 = np.clip(np.round(recording["voltage_v"].to_numpy() / LSB_V) + zero_counts,
                          0, 2 ** ADC_BITS - 1).astype(int)
        pressure_v = np.clip(recording["pressure_bar"].to_numpy(), 0, None) * PRESSURE_V_PER_BAR
        self.a1 = np.clip(np.round(pressure_v / LSB_V), 0, 2 ** ADC_BITS - 1).astype(int)
        t = recording["time_s"].to_numpy()
        self.t_us = np.round((t - t[0]) * 1e6).astype(np.int64) + 1000
        self._stop = threading.Event()

    def banner(self) -> bytes:
        return encode_banner(FIRMWARE_VERSION, self.rate_hz)

    def stream(self):
        """The byte lines the board sends: the banner, then one frame per sample."""
        yield self.banner()
        for i in range(len(self.a0)):
            yield encode_frame(i + 1, int(self.t_us[i]), int(self.a0[i]), int(self.a1[i]))

    def serve_pty(self, speed: float = 1.0, start_delay_s: float = 0.5) -> str:
        """Stream over a new pseudo-terminal at ``speed`` x real time; return its device path.

        Like the real board, which reboots when the host opens its port and
        then prints its banner, streaming starts ``start_delay_s`` after the
        call, so a reader opened meanwhile sees the banner (pyserial empties
        the input buffer when it opens a port).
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
                # Leave the port open a moment so the reader drains it, then hang up.
                self._stop.wait(1.0)
            finally:
                os.close(master)
                os.close(slave)

        self.thread = threading.Thread(target=run, daemon=True, name="emulated-due")
        self.thread.start()
        return path

    def stop(self):
        self._stop.set()


def emulated_rig(seconds: float, workdir, rate_hz: float = 30.0, seed: int = 0, speed: float = 1.0,
                 occlude_frames=()):
    """Start an emulated board and write a synthetic camera video for one twin recording.

    Returns ``(port_path, video_path, board)``; the board streams one second
    beyond ``seconds`` so a recorder of ``seconds`` always reaches its end.
    """
    from dataclasses import replace
    from pathlib import Path

    from .camera import render_video
    from .twin import TwinConfig, draw_restart, simulate_recording

    config = replace(TwinConfig(), n_samples=int(round((seconds + 1.0) * rate_hz)),
                     sample_rate_hz=rate_hz)
    recording = simulate_recording(draw_restart(config, seed), config, seed)
    video = render_video(recording["angle_deg"].to_numpy(), Path(workdir) / f"camera_{seed}.avi",
                         fps=rate_hz, occlude_frames=occlude_frames)
    board = EmulatedDue(recording, rate_hz)
    return board.serve_pty(speed), video, board

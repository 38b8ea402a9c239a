"""Robust reader of the Arduino Due's frame stream over any pyserial URL.

The port is opened with ``serial.serial_for_url`` so a real port
(``/dev/ttyACM0``, ``COM3``), ``loop://``, ``socket://host:port`` and a pty
all work. The reader

- opens the port exclusively (no second program can steal frames);
- reads with a timeout, so it never blocks forever;
- feeds bytes to :class:`driftlib.frame.FrameParser`, which resynchronises on
  ``$`` after garbage, bounds line length and counts checksum and parse
  failures and sequence gaps (dropped samples);
- on a disconnect, closes the port and reopens it with exponential back-off,
  recording when the link went down and came back;
- raises :class:`SilentPortError` when the port gives no byte, or no valid
  frame, for ``silent_after_s`` (a board not powered or not running the
  sketch, the wrong port, the wrong baud rate, an old firmware), instead of
  waiting forever.

Example
-------
>>> import serial
>>> from driftlib.frame import encode_frame
>>> reader = SerialReader(SerialConfig(url="loop://"))
>>> reader.open()
>>> _ = reader.port.write(encode_frame(1, 0, 2048, 100) + encode_frame(3, 66000, 2060, 100))
>>> [f.seq for f in reader.read_available()]
[1, 3]
>>> reader.stats.dropped_samples
1
>>> reader.close()
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import serial

from .frame import MAX_FRAME_BYTES, Frame, FrameParser, ParserStats

__all__ = ["SerialConfig", "SerialReader", "Disconnect", "SilentPortError"]


class SilentPortError(serial.SerialException):
    """The port is open but gives no byte, or no valid frame, for too long."""


@dataclass(frozen=True)
class SerialConfig:
    """How to reach the board and how hard to try."""

    url: str
    baudrate: int = 250000              # the firmware's default
    timeout_s: float = 0.1              # one read waits at most this long
    max_line_bytes: int = MAX_FRAME_BYTES
    reconnect_initial_s: float = 0.2    # first back-off after a disconnect
    reconnect_max_s: float = 5.0        # back-off doubles up to this
    give_up_after_s: float = 60.0       # stop reconnecting after this long down
    exclusive: bool = True
    silent_after_s: float = 5.0         # no byte / no valid frame this long: SilentPortError


@dataclass
class Disconnect:
    """One loss of the link: when it went down and came back (monotonic s)."""

    down_s: float
    up_s: float | None = None
    attempts: int = 0
    error: str = ""


class SerialReader:
    """Frames from a serial URL, with counts of everything that went wrong."""

    def __init__(self, config: SerialConfig, opener=serial.serial_for_url, clock=time.monotonic,
                 sleep=time.sleep):
        self.config = config
        self._opener, self._clock, self._sleep = opener, clock, sleep
        self.parser = FrameParser(config.max_line_bytes)
        self.port = None
        self.disconnects: list[Disconnect] = []
        self._last_byte_s = self._last_frame_s = None
        self._bytes_since_frame = 0

    @property
    def stats(self) -> ParserStats:
        return self.parser.stats

    def open(self) -> None:
        """Open the port (exclusively where the platform supports it)."""
        self.port = self._opener(self.config.url, baudrate=self.config.baudrate,
                                 timeout=self.config.timeout_s, exclusive=self.config.exclusive)
        self._last_byte_s = self._last_frame_s = self._clock()
        self._bytes_since_frame = 0

    def close(self) -> None:
        if self.port is not None:
            try:
                self.port.close()
            finally:
                self.port = None

    def write(self, data: bytes) -> None:
        """Send a command to the board (e.g. ``b"R100\\n"``)."""
        self.port.write(data)

    def read_available(self) -> list[Frame]:
        """Frames completed by what the port has now (waits up to the timeout for one byte)."""
        if self.port is None:
            self._reconnect(None)
        try:
            waiting = self.port.in_waiting
            data = self.port.read(waiting if waiting else 1)
        except (serial.SerialException, OSError) as err:
            self._reconnect(err)
            return []
        frames = self.parser.feed(data)
        self._check_alive(len(data), len(frames))
        return frames

    def _check_alive(self, n_bytes: int, n_frames: int) -> None:
        now = self._clock()
        if n_bytes:
            self._last_byte_s = now
            self._bytes_since_frame += n_bytes
        if n_frames:
            self._last_frame_s = now
            self._bytes_since_frame = 0
        limit, url = self.config.silent_after_s, self.config.url
        if now - self._last_frame_s > limit and self._bytes_since_frame:
            st = self.stats
            hint = ("the board sends frame version 1 (XOR check): flash firmware/driftlib_due"
                    if st.old_format_frames else
                    f"is the baud rate right (this reader: {self.config.baudrate})?")
            raise SilentPortError(
                f"{url}: {self._bytes_since_frame} bytes but no valid frame for {limit:g} s "
                f"({st.checksum_errors} failed the CRC, {st.parse_errors} malformed); {hint}")
        if now - self._last_byte_s > limit:
            raise SilentPortError(
                f"{url}: no data for {limit:g} s; is the board powered and running the driftlib "
                f"sketch, and is this its port?")

    def _reconnect(self, err) -> None:
        """Reopen with exponential back-off; record the outage. Raises after ``give_up_after_s``."""
        event = Disconnect(down_s=self._clock(), error=repr(err) if err else "")
        self.disconnects.append(event)
        self.close()
        delay = self.config.reconnect_initial_s
        while True:
            event.attempts += 1
            try:
                self.open()
                event.up_s = self._clock()
                return
            except (serial.SerialException, OSError) as exc:
                if self._clock() - event.down_s > self.config.give_up_after_s:
                    raise serial.SerialException(
                        f"{self.config.url}: no connection for {self.config.give_up_after_s} s "
                        f"after {event.attempts} attempts; last error: {exc}") from exc
                self._sleep(delay)
                delay = min(2 * delay, self.config.reconnect_max_s)

"""The serial frame format of the Arduino Due firmware (``firmware/FRAME_FORMAT.md``).

One ASCII line per sample: ``$<seq>,<t_us>,<a0>,<a1>*<CK>`` where ``CK`` is
the XOR of the bytes between ``$`` and ``*`` as two hex digits. The
:class:`FrameParser` is fed raw bytes in any chunking and yields the
frames it can prove intact; everything else is counted, nothing is guessed.

Example
-------
>>> line = encode_frame(12, 400000, 2051, 1203)
>>> line
b'$12,400000,2051,1203*2D\\n'
>>> parser = FrameParser()
>>> [f.seq for f in parser.feed(b"garbage" + line + line[:5])]
[12]
>>> parser.stats.garbage_bytes
7
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

__all__ = ["Frame", "ParserStats", "FrameParser", "encode_frame", "encode_banner", "checksum", "counts_to_volts",
           "ADC_BITS", "ADC_REFERENCE_V", "MAX_FRAME_BYTES", "FRAME_VERSION"]

FRAME_VERSION = 1
ADC_BITS = 12
ADC_REFERENCE_V = 3.3
MAX_FRAME_BYTES = 48
MAX_COMMENT_BYTES = 160   # banner and other '#' lines
SEQ_MODULO = 2 ** 32
_BANNER = re.compile(rb"^# driftlib-due (\S+) rate_hz=(\d+(?:\.\d+)?)")
_PAYLOAD = re.compile(rb"^(\d{1,10}),(\d{1,10}),(\d{1,4}),(\d{1,4})$")


def checksum(payload: bytes) -> int:
    """XOR of all bytes of ``payload`` (the part between ``$`` and ``*``)."""
    value = 0
    for byte in payload:
        value ^= byte
    return value


def encode_frame(seq: int, t_us: int, a0: int, a1: int) -> bytes:
    """One frame exactly as the firmware prints it."""
    payload = b"%d,%d,%d,%d" % (seq % SEQ_MODULO, t_us % SEQ_MODULO, a0, a1)
    return b"$" + payload + b"*%02X\n" % checksum(payload)


def encode_banner(firmware_version: str, rate_hz: float) -> bytes:
    """The start-up line the firmware prints (a ``#`` comment the parser reads)."""
    return b"# driftlib-due %s rate_hz=%d bits=12 channels=A0,A1\n" % (
        firmware_version.encode(), int(round(rate_hz)))


def counts_to_volts(counts, zero_counts: float = 2 ** (ADC_BITS - 1)):
    """Sensor volts from raw counts: 3.3 V over 4096 steps, follower biased at ``zero_counts``."""
    return (counts - zero_counts) * (ADC_REFERENCE_V / 2 ** ADC_BITS)


@dataclass(frozen=True)
class Frame:
    seq: int
    t_us: int
    a0: int
    a1: int


@dataclass
class ParserStats:
    """What the parser saw besides good frames."""

    frames: int = 0
    checksum_errors: int = 0
    parse_errors: int = 0          # framed, but fields malformed or out of range
    overlong_lines: int = 0
    garbage_bytes: int = 0         # bytes outside any frame (before a '$')
    dropped_samples: int = 0       # sum of sequence gaps
    gaps: list = field(default_factory=list)   # (last seq seen, next seq seen)
    firmware_version: str | None = None
    rate_hz: float | None = None


class FrameParser:
    """Incremental parser: ``feed(bytes)`` returns the good frames completed by those bytes."""

    def __init__(self, max_line_bytes: int = MAX_FRAME_BYTES):
        self.max_line_bytes = max_line_bytes
        self.stats = ParserStats()
        self._line = bytearray()
        self._in_frame = False
        self._in_comment = False
        self._skipping = False       # inside an overlong line: drop until its newline
        self._last_seq: int | None = None

    def feed(self, data: bytes) -> list[Frame]:
        frames = []
        for byte in data:
            if byte == 0x0A:  # newline ends whatever we were in
                if self._in_frame and not self._skipping:
                    frame = self._finish(bytes(self._line).rstrip(b"\r"))
                    if frame is not None:
                        frames.append(frame)
                elif self._in_comment and not self._skipping:
                    self._comment(bytes(self._line))
                self._reset()
                continue
            if byte == ord("$"):
                if self._in_frame and not self._skipping:
                    self.stats.parse_errors += 1  # a frame cut short by the next one
                self._reset()
                self._in_frame = True
                continue
            if not (self._in_frame or self._in_comment):
                if byte == ord("#") and not self._line:
                    self._in_comment = True
                    self._line.append(byte)
                else:
                    self.stats.garbage_bytes += 1
                continue
            if self._skipping:
                continue
            self._line.append(byte)
            if self._in_comment:
                if len(self._line) > MAX_COMMENT_BYTES:
                    self.stats.garbage_bytes += len(self._line)
                    self._skipping = True
            elif len(self._line) > self.max_line_bytes:
                self.stats.overlong_lines += 1
                self._skipping = True
        return frames

    def _reset(self):
        self._line.clear()
        self._in_frame = self._in_comment = self._skipping = False

    def _comment(self, line: bytes):
        match = _BANNER.match(line)
        if match:
            self.stats.firmware_version = match.group(1).decode()
            self.stats.rate_hz = float(match.group(2))

    def _finish(self, line: bytes) -> Frame | None:
        payload, star, ck = line.partition(b"*")
        if not star or len(ck) != 2:
            self.stats.parse_errors += 1
            return None
        try:
            expected = int(ck, 16)
        except ValueError:
            self.stats.parse_errors += 1
            return None
        if checksum(payload) != expected:
            self.stats.checksum_errors += 1
            return None
        match = _PAYLOAD.match(payload)
        if not match:
            self.stats.parse_errors += 1
            return None
        seq, t_us, a0, a1 = (int(g) for g in match.groups())
        if seq >= SEQ_MODULO or t_us >= SEQ_MODULO or a0 >= 2 ** ADC_BITS or a1 >= 2 ** ADC_BITS:
            self.stats.parse_errors += 1
            return None
        if self._last_seq is not None:
            step = (seq - self._last_seq) % SEQ_MODULO
            if step != 1:
                # step 0 is a repeated frame; anything else a jump over lost samples.
                lost = step - 1 if step else 0
                self.stats.dropped_samples += lost
                self.stats.gaps.append((self._last_seq, seq))
        self._last_seq = seq
        self.stats.frames += 1
        return Frame(seq, t_us, a0, a1)

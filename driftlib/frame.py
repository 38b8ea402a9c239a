"""The serial frame format of the Arduino Due firmware (``firmware/FRAME_FORMAT.md``).

One ASCII line per sample: ``$<seq>,<t_us>,<a0>,<a1>*<CRC>`` where ``CRC``
is the CRC-16/CCITT-FALSE (polynomial 0x1021, initial value 0xFFFF) of the
bytes between ``$`` and ``*`` as four hex digits. Frame version 1 used an
8-bit XOR, which is blind to two flips of the same bit in two bytes; the
CRC detects every error of up to three bits in a frame (and any burst of up
to 16 bits). The :class:`FrameParser` is fed raw bytes in any chunking and
yields the frames it can prove intact; everything else is counted, nothing
is guessed.

A sequence number that goes *back* (or repeats right after a start-up
banner) is a board restart: the parser counts it in ``restarts`` and marks
the next frame ``after_restart``; only forward jumps are dropped samples.
Once the banner has given the rate, a frame whose sequence step and time
step disagree (by more than 0.5 s or 10 %) is one that passed the CRC by
chance: it is dropped and counted in ``inconsistent_frames``.

Example
-------
>>> line = encode_frame(12, 400000, 2051, 1203)
>>> line
b'$12,400000,2051,1203*530F\\n'
>>> parser = FrameParser()
>>> [f.seq for f in parser.feed(b"garbage" + line + line[:5])]
[12]
>>> parser.stats.garbage_bytes
7
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

import binascii

__all__ = ["Frame", "ParserStats", "FrameParser", "encode_frame", "encode_banner", "checksum", "counts_to_volts",
           "ADC_BITS", "ADC_REFERENCE_V", "MAX_FRAME_BYTES", "FRAME_VERSION"]

FRAME_VERSION = 2
ADC_BITS = 12
ADC_REFERENCE_V = 3.3
MAX_FRAME_BYTES = 48      # '$' + longest payload (31) + '*' + 4 hex digits fits with room
MAX_COMMENT_BYTES = 160   # banner and other '#' lines
SEQ_MODULO = 2 ** 32
MAX_TIMING_SLACK_US = 500_000   # a frame's time may differ this much from seq step x period
_BANNER = re.compile(rb"^# driftlib-due (\S+) rate_hz=(\d+(?:\.\d+)?)(?:.* frame=(\d+))?")
_CRC = re.compile(rb"^[0-9A-F]{4}$")
_PAYLOAD = re.compile(rb"^(\d{1,10}),(\d{1,10}),(\d{1,4}),(\d{1,4})$")


def checksum(payload: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``payload`` (the part between ``$`` and ``*``).

    >>> hex(checksum(b"123456789"))  # the standard check value of this CRC
    '0x29b1'
    """
    return binascii.crc_hqx(payload, 0xFFFF)


def encode_frame(seq: int, t_us: int, a0: int, a1: int) -> bytes:
    """One frame exactly as the firmware prints it."""
    payload = b"%d,%d,%d,%d" % (seq % SEQ_MODULO, t_us % SEQ_MODULO, a0, a1)
    return b"$" + payload + b"*%04X\n" % checksum(payload)


def encode_banner(firmware_version: str, rate_hz: float) -> bytes:
    """The start-up line the firmware prints (a ``#`` comment the parser reads)."""
    return b"# driftlib-due %s rate_hz=%d bits=12 channels=A0,A1 frame=%d\n" % (
        firmware_version.encode(), int(round(rate_hz)), FRAME_VERSION)


def counts_to_volts(counts, zero_counts: float = 2 ** (ADC_BITS - 1)):
    """Sensor volts from raw counts: 3.3 V over 4096 steps, follower biased at ``zero_counts``."""
    return (counts - zero_counts) * (ADC_REFERENCE_V / 2 ** ADC_BITS)


@dataclass(frozen=True)
class Frame:
    """One intact sample; ``after_restart`` marks the first frame after a board restart."""

    seq: int
    t_us: int
    a0: int
    a1: int
    after_restart: bool = False


@dataclass
class ParserStats:
    """What the parser saw besides good frames."""

    frames: int = 0
    checksum_errors: int = 0
    parse_errors: int = 0          # framed, but fields malformed or out of range
    overlong_lines: int = 0
    garbage_bytes: int = 0         # bytes outside any frame (before a '$')
    dropped_samples: int = 0       # sum of forward sequence gaps
    gaps: list = field(default_factory=list)   # (last seq seen, next seq seen)
    restarts: int = 0              # the board restarted: banner between frames or seq going back
    restart_seqs: list = field(default_factory=list)   # (last seq before, first seq after)
    old_format_frames: int = 0     # frames with a 2-digit XOR check: firmware of frame version 1
    inconsistent_frames: int = 0   # intact check, but sequence and time disagree: corrupt, dropped
    firmware_version: str | None = None
    rate_hz: float | None = None
    frame_version: int | None = None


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
        self._last_t_us = 0
        self._restart_pending = False
        self._banner_since_frame = False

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
            self.stats.frame_version = int(match.group(3)) if match.group(3) else 1
            # Printed at start-up and on a rate change; which one it was, the
            # next frame's sequence number tells (see _finish).
            self._banner_since_frame = True

    def _finish(self, line: bytes) -> Frame | None:
        payload, star, ck = line.partition(b"*")
        if star and len(ck) == 2:
            self.stats.old_format_frames += 1   # frame version 1 (XOR): reflash the board
            self.stats.parse_errors += 1
            return None
        if not star or not _CRC.match(ck):
            self.stats.parse_errors += 1
            return None
        if checksum(payload) != int(ck, 16):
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
            if step < SEQ_MODULO // 2 and not self._consistent(step, t_us):
                # A frame that passed the CRC by chance (1 in 65536 corruptions):
                # its sequence jump and its time jump disagree. Trusting it
                # would count millions of drops, or end a recording early.
                self.stats.inconsistent_frames += 1
                return None
            if step >= SEQ_MODULO // 2 or (step == 0 and self._banner_since_frame):
                # Backwards (or the same number after a start-up banner): the
                # counter restarted, a reboot. The wrap from 2^32 - 1 to 0 is a
                # forward step of 1 and does not get here.
                self._restart(self._last_seq, seq)
            elif step != 1:
                # step 0 is a repeated frame; anything else a jump over lost samples.
                lost = step - 1 if step else 0
                self.stats.dropped_samples += lost
                self.stats.gaps.append((self._last_seq, seq))
        self._last_seq, self._last_t_us = seq, t_us
        self._banner_since_frame = False
        self.stats.frames += 1
        after_restart, self._restart_pending = self._restart_pending, False
        return Frame(seq, t_us, a0, a1, after_restart)

    def _consistent(self, step: int, t_us: int) -> bool:
        """Does a forward sequence step of ``step`` agree with the time step (known rate only)?"""
        if not self.stats.rate_hz or step == 0:
            return True
        elapsed_us = (t_us - self._last_t_us) % SEQ_MODULO
        expected_us = step * 1e6 / self.stats.rate_hz
        return abs(elapsed_us - expected_us) <= max(MAX_TIMING_SLACK_US, 0.1 * expected_us)

    def _restart(self, last_seq: int, next_seq: int) -> None:
        self.stats.restarts += 1
        self.stats.restart_seqs.append((last_seq, next_seq))
        self._restart_pending = True

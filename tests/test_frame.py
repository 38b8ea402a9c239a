"""The firmware's frame format and the Python parser agree; the parser loses no valid frame."""
import re

from hypothesis import given, settings
from hypothesis import strategies as st

from driftlib.frame import FRAME_VERSION, FrameParser, checksum, counts_to_volts, encode_banner, encode_frame
from tests.conftest import ROOT

SKETCH = (ROOT / "firmware" / "driftlib_due" / "driftlib_due.ino").read_text()
SPEC = (ROOT / "firmware" / "FRAME_FORMAT.md").read_text()


def _c_string(name):
    value = re.search(rf'{name}\[\] = "((?:[^"\\]|\\.)*)"', SKETCH).group(1)
    return value.encode().decode("unicode_escape")


def _c_printf(fmt, *args):
    return (fmt.replace("%lu", "%d").replace("%u", "%d") % args).encode()


def test_spec_and_sketch_name_the_same_frame_version():
    assert f"version {FRAME_VERSION}" in SPEC.splitlines()[0]
    assert f"(version {FRAME_VERSION})" in SKETCH


def test_firmware_frame_equals_python_frame():
    payload_fmt, checksum_fmt = _c_string("PAYLOAD_FORMAT"), _c_string("CHECKSUM_FORMAT")
    for seq, t_us, a0, a1 in [(0, 0, 0, 0), (12, 400000, 2051, 1203), (2**32 - 1, 2**32 - 1, 4095, 4095)]:
        payload = _c_printf(payload_fmt, seq, t_us, a0, a1)
        firmware = b"$" + payload + (checksum_fmt % checksum(payload)).encode()
        assert firmware == encode_frame(seq, t_us, a0, a1)
        assert [f.seq for f in FrameParser().feed(firmware)] == [seq]


def test_firmware_banner_is_understood():
    frame_version = int(re.search(r"#define FRAME_VERSION (\d+)", SKETCH).group(1))
    assert frame_version == FRAME_VERSION
    banner = (_c_string("BANNER_FORMAT").replace("%s", "2.0.0").replace("%lu", "100")
              .replace("%d", str(frame_version)).encode())
    assert banner == encode_banner("2.0.0", 100)
    parser = FrameParser()
    parser.feed(banner)
    version = re.search(r'#define FIRMWARE_VERSION "([^"]+)"', SKETCH).group(1)
    assert version == "2.0.0"
    assert parser.stats.firmware_version == "2.0.0" and parser.stats.rate_hz == 100.0
    assert parser.stats.frame_version == FRAME_VERSION


def test_spec_example_is_a_valid_frame():
    example = re.search(r"Example: `([^`]+)`", SPEC).group(1).encode() + b"\n"
    assert example == encode_frame(12, 400000, 2051, 1203)


def test_counts_to_volts():
    assert counts_to_volts(2048) == 0.0
    assert abs(counts_to_volts(2049) - 3.3 / 4096) < 1e-15


SAFE_GARBAGE = st.binary(max_size=12).map(lambda b: bytes(x for x in b if x not in b"$#\n"))


@st.composite
def streams(draw):
    """A stream of frames with gaps, corrupt copies, partial lines and garbage between them."""
    n = draw(st.integers(1, 30))
    seq, valid, corrupt, dropped = draw(st.integers(0, 2**32 - 1)), [], 0, 0
    data = bytearray()
    for i in range(n):
        gap = draw(st.sampled_from([1, 1, 1, 1, 2, 5]))
        if i:
            seq = (seq + gap) % 2**32
            dropped += gap - 1
        frame = encode_frame(seq, draw(st.integers(0, 2**32 - 1)), draw(st.integers(0, 4095)),
                             draw(st.integers(0, 4095)))
        data += draw(SAFE_GARBAGE)
        kind = draw(st.sampled_from(["good", "good", "good", "bad_checksum", "partial"]))
        if kind == "good":
            data += frame
            valid.append(seq)
        elif kind == "bad_checksum":
            # Change one digit of the payload: the XOR no longer matches.
            digits = [k for k in range(1, frame.index(b"*")) if frame[k:k + 1].isdigit()]
            k = draw(st.sampled_from(digits))
            new = b"0" if frame[k:k + 1] != b"0" else b"1"
            data += frame[:k] + new + frame[k + 1:]
            corrupt += 1
        else:
            data += frame[:draw(st.integers(1, len(frame) - 2))]  # cut before its newline
            corrupt += 1
    return bytes(data), valid, corrupt


@settings(max_examples=1000, deadline=None)
@given(streams(), st.integers(1, 17))
def test_parser_loses_no_valid_frame_and_counts_every_corrupt_one(stream, chunk):
    data, valid, corrupt = stream
    parser = FrameParser()
    got = []
    for i in range(0, len(data), chunk):  # any chunking of the byte stream
        got += [f.seq for f in parser.feed(data[i:i + chunk])]
    got += [f.seq for f in parser.feed(b"\n")]  # end of stream flushes a pending partial line
    assert got == valid
    s = parser.stats
    assert s.checksum_errors + s.parse_errors + s.overlong_lines == corrupt
    # Every sequence jump between good frames is counted as dropped samples.
    expected_drop = sum((b - a) % 2**32 - 1 for a, b in zip(valid, valid[1:]) if (b - a) % 2**32 != 1)
    assert s.dropped_samples == expected_drop


def test_overlong_line_is_dropped_and_counted():
    parser = FrameParser()
    good = encode_frame(1, 2, 3, 4)
    assert [f.seq for f in parser.feed(b"$" + b"1" * 200 + b"\n" + good)] == [1]
    assert parser.stats.overlong_lines == 1


def _flip(frame: bytes, positions) -> bytes:
    data = bytearray(frame)
    for byte, bit in positions:
        data[byte] ^= 1 << bit
    return bytes(data)


def test_two_flips_of_one_bit_column_are_rejected():
    """Frame version 1's XOR let 367 of these 1128 corruptions through (the rest broke a digit); the CRC none."""
    frame = encode_frame(12, 400000, 2051, 1203)
    end = frame.index(b"*")
    passed = total = 0
    for bit in range(7):  # ASCII: the 8th bit would make the byte non-ASCII anyway
        for i in range(1, end):
            for j in range(i + 1, end):
                corrupt = _flip(frame, [(i, bit), (j, bit)])
                if b"$" in corrupt[1:] or b"\n" in corrupt[:-1] or b"*" in corrupt[:end]:
                    continue  # the flip made a framing byte: caught as a framing error
                parser = FrameParser()
                total += 1
                passed += len(parser.feed(corrupt))
    assert total > 100 and passed == 0


def test_every_error_of_up_to_three_bits_in_a_frame_is_caught():
    frame = encode_frame(4294967295, 4294967295, 4095, 4095)
    end = frame.index(b"*")
    bits = [(i, b) for i in range(1, end) for b in range(8)]
    import random
    rng = random.Random(0)
    for _ in range(3000):
        corrupt = _flip(frame, rng.sample(bits, rng.choice([1, 2, 3])))
        assert FrameParser().feed(corrupt) == []


def test_backward_sequence_number_is_a_restart_not_drops():
    parser = FrameParser()
    stream = b"".join(encode_frame(s, 1000 * s, 2048, 0) for s in (100, 101, 102))
    stream += encode_banner("2.0.0", 30)
    stream += b"".join(encode_frame(s, 1000 * s, 2048, 0) for s in (1, 2, 4))
    frames = parser.feed(stream)
    assert [f.seq for f in frames] == [100, 101, 102, 1, 2, 4]
    assert [f.after_restart for f in frames] == [False, False, False, True, False, False]
    s = parser.stats
    assert s.restarts == 1 and s.restart_seqs == [(102, 1)]
    assert s.dropped_samples == 1  # only the gap 2 -> 4


def test_reboot_to_the_same_number_after_a_banner_and_a_rate_change_banner():
    parser = FrameParser()
    frames = parser.feed(encode_frame(1, 10, 0, 0) + encode_banner("2.0.0", 30) + encode_frame(1, 10, 0, 0)
                         + encode_banner("2.0.0", 100) + encode_frame(2, 20, 0, 0))
    assert [f.after_restart for f in frames] == [False, True, False]
    assert parser.stats.restarts == 1 and parser.stats.dropped_samples == 0


def test_a_version_1_frame_is_named_as_such():
    parser = FrameParser()
    assert parser.feed(b"$12,400000,2051,1203*2D\n") == []
    assert parser.stats.old_format_frames == 1


def test_a_corrupt_frame_that_passes_the_crc_is_dropped_not_trusted():
    """Before: a glitch of seq and time in one frame counted ~1e9 drops, then a restart."""
    period = 33333
    good = [encode_frame(s, 1000 + s * period, 2048, 0) for s in range(1, 11)]
    glitch = encode_frame(1_000_000_011, 4_000_000_000, 2048, 0)   # intact CRC, impossible jump
    stream = encode_banner("2.0.0", 30) + b"".join(good[:5]) + glitch + b"".join(good[5:])
    parser = FrameParser()
    frames = parser.feed(stream)
    assert [f.seq for f in frames] == list(range(1, 11))
    s = parser.stats
    assert s.inconsistent_frames == 1 and s.dropped_samples == 0 and s.restarts == 0
    # A real gap, where time agrees with the lost samples, is still a gap.
    parser = FrameParser()
    parser.feed(encode_banner("2.0.0", 30) + good[0] + encode_frame(300, 1000 + 300 * period, 0, 0))
    assert parser.stats.dropped_samples == 298 and parser.stats.inconsistent_frames == 0

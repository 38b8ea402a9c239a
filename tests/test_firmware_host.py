"""The sketch compiled on the host (g++ and a shim of the Arduino calls) speaks the frame spec."""
import shutil
import subprocess

import pytest

from driftlib.frame import FRAME_VERSION, FrameParser
from tests.conftest import ROOT

HOST = ROOT / "firmware" / "host"
GXX = shutil.which("g++")
pytestmark = pytest.mark.skipif(GXX is None, reason="g++ is not installed")


@pytest.fixture(scope="module")
def due_host(tmp_path_factory):
    binary = tmp_path_factory.mktemp("firmware") / "due_host"
    result = subprocess.run([GXX, "-std=c++17", "-Wall", "-Wextra", "-Wpedantic", "-Werror",
                             "-I", str(HOST), str(HOST / "host_main.cpp"), "-o", str(binary)],
                            capture_output=True, text=True)
    assert result.returncode == 0 and not result.stderr, result.stderr  # no warning at all
    return binary


def _run(binary, script: str) -> bytes:
    return subprocess.run([str(binary)], input=script.encode(), capture_output=True, check=True).stdout


def test_frames_of_a_scripted_adc_sequence_parse_to_the_same_values(due_host):
    counts = [(0, 0), (2048, 1203), (4095, 4095), (1, 4094)] + [(k * 37 % 4096, k * 91 % 4096) for k in range(200)]
    out = _run(due_host, "".join(f"tick {a0} {a1}\n" for a0, a1 in counts))
    parser = FrameParser()
    frames = parser.feed(out)
    assert [(f.a0, f.a1) for f in frames] == counts
    assert [f.seq for f in frames] == list(range(1, len(counts) + 1))
    # 30 Hz from a 656.25 kHz timer clock: RC = 21875 ticks = 33333 us per sample.
    assert {b.t_us - a.t_us for a, b in zip(frames, frames[1:])} == {33333}
    s = parser.stats
    assert (s.checksum_errors, s.parse_errors, s.garbage_bytes, s.dropped_samples) == (0, 0, 0, 0)
    assert s.firmware_version == "2.0.0" and s.rate_hz == 30.0 and s.frame_version == FRAME_VERSION


def test_rate_command_reprints_the_banner_and_a_bad_rate_is_refused(due_host):
    out = _run(due_host, "tick 1 1\nsend R100\ntick 2 2\nsend R0\ntick 3 3\n")
    parser = FrameParser()
    frames = parser.feed(out)
    assert [f.a0 for f in frames] == [1, 2, 3]
    assert parser.stats.rate_hz == 100.0 and parser.stats.restarts == 0
    assert b"# error: rate must be 1..2000 Hz" in out

import serial
import pytest

from driftlib.frame import encode_frame
from driftlib.serial_reader import SerialConfig, SerialReader


def _frames(seqs):
    return b"".join(encode_frame(s, 1000 * s, 2048 + s, 100) for s in seqs)


class FlakyPort:
    """A port that serves ``chunks`` and raises once it reaches ``fail_at``."""

    def __init__(self, chunks, fail_at=None):
        self.chunks, self.fail_at, self.reads = list(chunks), fail_at, 0

    @property
    def in_waiting(self):
        return len(self.chunks[0]) if self.chunks else 0

    def read(self, n):
        if self.fail_at is not None and self.reads == self.fail_at:
            raise serial.SerialException("device reports readiness to read but returned no data")
        self.reads += 1
        return self.chunks.pop(0) if self.chunks else b""

    def write(self, data):
        return len(data)

    def close(self):
        pass


def test_loop_url_with_garbage_and_gaps():
    reader = SerialReader(SerialConfig(url="loop://", timeout_s=0.05))
    reader.open()
    reader.port.write(b"\x00\xffnoise" + _frames([1, 2]) + b"$1,2,3" + _frames([5]))
    got = []
    for _ in range(5):
        got += [f.seq for f in reader.read_available()]
    reader.close()
    assert got == [1, 2, 5]
    assert reader.stats.parse_errors == 1 and reader.stats.dropped_samples == 2
    assert reader.stats.garbage_bytes == 7


def test_reconnects_with_backoff_and_records_the_outage():
    ports = [FlakyPort([_frames([1, 2])], fail_at=1),
             None, None,  # two failed attempts while the board reboots
             FlakyPort([_frames([9, 10])])]
    sleeps, now = [], [0.0]

    def opener(url, **kwargs):
        port = ports.pop(0)
        if port is None:
            raise serial.SerialException(f"could not open port {url}")
        return port

    def sleep(s):
        sleeps.append(s)
        now[0] += s

    reader = SerialReader(SerialConfig(url="/dev/fake", reconnect_initial_s=0.2), opener=opener,
                          clock=lambda: now[0], sleep=sleep)
    reader.open()
    got = []
    for _ in range(4):
        got += [f.seq for f in reader.read_available()]
    assert got == [1, 2, 9, 10]
    assert sleeps == [0.2, 0.4]            # exponential back-off
    (outage,) = reader.disconnects
    assert outage.attempts == 3 and outage.up_s - outage.down_s == pytest.approx(0.6)
    assert reader.stats.dropped_samples == 6  # seq 3..8 lost while down


def test_gives_up_after_the_limit():
    def opener(url, **kwargs):
        raise serial.SerialException("gone")

    now = [0.0]
    reader = SerialReader(SerialConfig(url="/dev/fake", give_up_after_s=1.0), opener=opener,
                          clock=lambda: now[0], sleep=lambda s: now.__setitem__(0, now[0] + s))
    with pytest.raises(serial.SerialException, match="no connection for 1.0 s"):
        reader.read_available()


def test_pty_port_is_opened_exclusively(tmp_path):
    import os

    master, slave = os.openpty()
    path = os.ttyname(slave)
    first = SerialReader(SerialConfig(url=path))
    first.open()
    second = SerialReader(SerialConfig(url=path))
    with pytest.raises(serial.SerialException):
        second.open()
    os.write(master, _frames([1]))
    got = []
    for _ in range(3):
        got += first.read_available()
    assert [f.seq for f in got] == [1]
    first.close()
    os.close(master)
    os.close(slave)


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from tests.test_frame import streams  # noqa: E402


@settings(max_examples=1000, deadline=None)
@given(streams(), st.integers(1, 23), st.data())
def test_reader_loses_no_valid_frame_across_a_disconnect(stream, chunk, data):
    raw, valid, corrupt = stream
    chunks = [raw[i:i + chunk] for i in range(0, len(raw), chunk)] + [b"\n"]
    cut = data.draw(st.integers(0, len(chunks)))
    ports = [FlakyPort(chunks[:cut], fail_at=cut), FlakyPort(chunks[cut:])]
    reader = SerialReader(SerialConfig(url="/dev/fake"), opener=lambda url, **kw: ports.pop(0),
                          clock=lambda: 0.0, sleep=lambda s: None)
    reader.open()
    got = []
    for _ in range(len(chunks) + 2):
        got += [f.seq for f in reader.read_available()]
    assert got == valid
    s = reader.stats
    assert s.checksum_errors + s.parse_errors + s.overlong_lines == corrupt
    assert len(reader.disconnects) == 1 and reader.disconnects[0].up_s is not None


@pytest.mark.parametrize("chunks, message", [
    ([], "no data for 5 s"),
    ([b"\x00\xff garbage at the wrong baud rate"] * 3, "bytes but no valid frame for 5 s"),
    ([b"$12,400000,2051,1203*2D\n"] * 3, "frame version 1"),
])
def test_silent_or_garbled_port_is_a_named_error(chunks, message):
    now = [0.0]

    def opener(url, **kwargs):
        return FlakyPort(chunks)

    reader = SerialReader(SerialConfig(url="fake://"), opener=opener, clock=lambda: now[0])
    reader.open()
    with pytest.raises(serial.SerialException, match=message):
        for _ in range(100):  # one read per 0.1 s, as the timeout paces them
            reader.read_available()
            now[0] += 0.1
    assert now[0] <= 5.2


def test_frames_keep_a_slow_port_alive():
    now = [0.0]
    reader = SerialReader(SerialConfig(url="fake://"), opener=lambda url, **kw: FlakyPort([_frames([k]) for k in range(1, 200)]),
                          clock=lambda: now[0])
    reader.open()
    for _ in range(199):
        reader.read_available()
        now[0] += 1.0  # one frame a second: slow, but never silent for 5 s
    assert reader.stats.frames == 199

"""The virtual Roomba as a separate process on a real pty, driven by raw bytes.

The client here is deliberately independent of roomba_dsl: it writes opcodes as
numbers and parses frames with its own few lines, from the OI spec, so the device is
checked against the spec and not against our own codec. Every wait is a bounded
``select`` on the port (no sleeps); the device runs in fast mode (50x real time).
"""

from __future__ import annotations

import contextlib
import errno
import itertools
import os
import select
import socket
import struct
import subprocess
import sys
import time
import tty
from collections.abc import Iterator
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent
MAP = str(ROOT / "maps" / "paper.yaml")
WAIT_S = 5.0  # an upper bound for any single exchange; normally milliseconds

# Packet sizes and signedness straight from the OI spec (docs/oi.md), not from roomba_dsl.
SIGNED_2 = {19, 20, 23, 39, 40, 41, 42, 54, 55, 56, 57}
TWO_BYTES = SIGNED_2 | {22, 25, 26, 27, 28, 29, 30, 31, 33, 43, 44, 46, 47, 48, 49, 50, 51}
GROUP_SIZES = {0: 26, 1: 10, 2: 6, 3: 10, 4: 14, 5: 12, 6: 52, 100: 80, 101: 28, 106: 12, 107: 9}


def size_of(pid: int) -> int:
    return GROUP_SIZES.get(pid, 2 if pid in TWO_BYTES else 1)


class RawClient:
    """A minimal OI client: raw bytes over a tty, its own frame parser."""

    def __init__(self, path: str) -> None:
        self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(self.fd)
        self.buffer = b""
        self.skipped = 0

    def send(self, *values: int) -> None:
        os.write(self.fd, bytes(values))

    def _fill(self, deadline: float) -> bool:
        """Read what arrives before ``deadline``; False on timeout; OSError on hangup."""
        left = deadline - time.monotonic()
        if left <= 0:
            return False
        ready, _, _ = select.select([self.fd], [], [], left)
        if not ready:
            return False
        try:
            data = os.read(self.fd, 4096)
        except BlockingIOError:
            return True
        if not data:
            raise OSError(errno.EIO, "end of file")
        self.buffer += data
        return True

    def read_exactly(self, count: int) -> bytes:
        deadline = time.monotonic() + WAIT_S
        while len(self.buffer) < count:
            assert self._fill(deadline), f"timed out waiting for {count} bytes"
        out, self.buffer = self.buffer[:count], self.buffer[count:]
        return out

    def sensor(self, pid: int) -> int:
        """Packet ``pid`` (a single packet) by the Sensors command, decoded per OI.md."""
        self.send(142, pid)
        raw = self.read_exactly(size_of(pid))
        return int.from_bytes(raw, "big", signed=pid in SIGNED_2 or pid == 24)

    def frames(self, ids: list[int], count: int) -> list[dict[int, int]]:
        """``count`` valid stream frames of ``ids``; junk and bad frames are skipped."""
        n = sum(1 + size_of(i) for i in ids)
        out: list[dict[int, int]] = []
        deadline = time.monotonic() + WAIT_S
        while len(out) < count:
            frame = self._take_frame(ids, n)
            if frame is None:
                assert self._fill(deadline), f"timed out after {len(out)} frames"
            else:
                out.append(frame)
        return out

    def _take_frame(self, ids: list[int], n: int) -> dict[int, int] | None:
        buf = self.buffer
        i = 0
        while i + n + 3 <= len(buf):
            candidate = buf[i : i + n + 3]
            if candidate[0] == 19 and candidate[1] == n and sum(candidate) % 256 == 0:
                values: dict[int, int] = {}
                j = 2
                ok = True
                for pid in ids:
                    if candidate[j] != pid:
                        ok = False
                        break
                    size = size_of(pid)
                    values[pid] = int.from_bytes(
                        candidate[j + 1 : j + 1 + size], "big", signed=pid in SIGNED_2
                    )
                    j += 1 + size
                if ok:
                    self.skipped += i
                    self.buffer = buf[i + n + 3 :]
                    return values
            i += 1
        return None

    def close(self) -> None:
        with contextlib.suppress(OSError):
            os.close(self.fd)


def u16(value: int) -> tuple[int, int]:
    raw = struct.pack(">h", value)
    return raw[0], raw[1]


def delta(now: int, before: int) -> int:
    return ((now - before + 32768) % 65536) - 32768


@contextlib.contextmanager
def sim_robot(*args: str) -> Iterator[tuple[subprocess.Popen[str], str]]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "roomba_dsl", "sim-robot", "--map", MAP, "--fast", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    try:
        assert proc.stdout is not None
        url = proc.stdout.readline().strip()
        assert url, proc.stderr.read() if proc.stderr else "no output"
        yield proc, url
    finally:
        if proc.poll() is None:
            proc.terminate()
        proc.communicate(timeout=WAIT_S)


@contextlib.contextmanager
def client(*args: str) -> Iterator[RawClient]:
    with sim_robot("--pty", *args) as (_, path):
        raw = RawClient(path)
        try:
            yield raw
        finally:
            raw.close()


def test_modes_start_safe_full_passive() -> None:
    with client("--start", "a1") as c:
        c.send(128)
        assert c.sensor(35) == 1  # Passive after Start
        c.send(131)
        assert c.sensor(35) == 2
        c.send(132)
        assert c.sensor(35) == 3
        c.send(128)
        assert c.sensor(35) == 1
        c.send(130)  # the old "Control" opcode is Safe
        assert c.sensor(35) == 2


def test_passive_ignores_drive_commands() -> None:
    with client("--start", "a1") as c:
        c.send(128, 145, *u16(200), *u16(200))
        assert (c.sensor(41), c.sensor(42)) == (0, 0)


def test_every_packet_has_its_spec_size() -> None:
    with client("--start", "a1") as c:
        c.send(128)
        for pid in [*range(7, 59), *GROUP_SIZES]:
            # Sensors pid, then the mode: if the reply had the wrong size, the byte
            # after it would not be the mode (1) or the read would time out.
            c.send(142, pid, 142, 35)
            reply = c.read_exactly(size_of(pid) + 1)
            assert reply[-1] == 1, pid
        ids = list(range(7, 59))
        c.send(149, len(ids), *ids, 142, 35)
        assert c.read_exactly(sum(size_of(i) for i in ids) + 1)[-1] == 1


def test_drive_direct_takes_the_right_wheel_first() -> None:
    with client("--start", "A:E") as c:
        c.send(128, 132)
        before = (c.sensor(43), c.sensor(44))
        c.send(145, *u16(150), *u16(-150))  # right +150, left -150: spin left
        assert (c.sensor(41), c.sensor(42)) == (150, -150)  # requested right, left
        c.send(148, 2, 43, 44)
        *_, last = c.frames([43, 44], 40)
        assert delta(last[43], before[0]) < -100  # the left wheel runs backwards
        assert delta(last[44], before[1]) > 100


def test_encoders_wrap_both_ways(tmp_path: Path) -> None:
    scenario = tmp_path / "wrap.yaml"
    scenario.write_text("encoders: {left: 65500, right: 40}\n")
    with client("--start", "A:E", "--scenario", str(scenario)) as c:
        c.send(128, 132, 145, *u16(-300), *u16(300))  # right back, left forward
        c.send(148, 2, 43, 44)
        frames = c.frames([43, 44], 60)
    lefts = [f[43] for f in frames]
    rights = [f[44] for f in frames]
    assert lefts[0] > 65000 and lefts[-1] < 1000  # wrapped forward past 65535
    assert rights[0] < 100 and rights[-1] > 64000  # wrapped backward past 0
    steps = [delta(b, a) for a, b in itertools.pairwise(lefts)]
    # 300 mm/s for 15 ms is 10.1 counts: every step is 10 or 11, across the wrap too.
    assert set(steps) <= {10, 11}


def test_stream_frames_every_15_ms_with_checksums() -> None:
    with client("--start", "a1") as c:
        c.send(128, 132, 148, 4, 7, 29, 43, 44)
        c.send(145, *u16(300), *u16(300))
        frames = c.frames([7, 29, 43, 44], 200)
        assert c.skipped < 20  # at most the bytes in flight before the first frame
    counts = [f[43] for f in frames]
    steps = [delta(b, a) for a, b in itertools.pairwise(counts)][10:]
    # Simulated time between frames: counts per frame / (300 mm/s / 0.444565 mm).
    period_s = sum(steps) / len(steps) * 0.444565 / 300
    assert period_s == pytest.approx(0.015, rel=0.01)


def test_pause_keeps_the_list_and_resume_restarts_it() -> None:
    with client("--start", "a1") as c:
        c.send(128, 148, 2, 35, 43)
        c.frames([35, 43], 5)  # leaves the buffer at a frame boundary
        c.send(150, 0, 142, 35)  # pause, then ask for the mode
        # Whole frames already on their way, then the reply (1, Passive), then nothing.
        deadline = time.monotonic() + WAIT_S
        while True:
            while len(c.buffer) >= 8 and c.buffer.startswith(bytes([19, 5, 35])):
                c.buffer = c.buffer[8:]
            if c.buffer == b"\x01":
                break
            assert c.buffer[:1] in (b"", b"\x13"), c.buffer
            assert c._fill(deadline)
        c.buffer = b""
        for _ in range(3):  # paused: replies come alone, however long we take
            c.send(149, 1, 35)
            assert c.read_exactly(1) == b"\x01"
        c.send(150, 1)
        assert [f[35] for f in c.frames([35, 43], 5)] == [1] * 5


def test_safe_mode_falls_back_to_passive_on_a_cliff() -> None:
    # 0.45 m before crossroad B along a1: its crossing tape reads like a cliff.
    with client("--start", "a1@2.05") as c:
        c.send(128, 131, 148, 7, 35, 9, 10, 11, 12, 41, 42)
        c.send(145, *u16(250), *u16(250))
        ids = [35, 9, 10, 11, 12, 41, 42]
        seen: list[dict[int, int]] = []
        while not seen or seen[-1][35] != 1:
            seen += c.frames(ids, 1)
            assert len(seen) < 400, "never left Safe mode"
    fallback = seen[-1]
    assert any(fallback[i] for i in (9, 10, 11, 12))  # a cliff bit at the fallback
    assert (fallback[41], fallback[42]) == (0, 0)  # and the motors stopped
    assert all(f[35] == 2 for f in seen[:-1])


def test_full_mode_drives_over_the_same_tape() -> None:
    with client("--start", "a1@2.05") as c:
        c.send(128, 132, 148, 2, 35, 9)
        c.send(145, *u16(250), *u16(250))
        frames = c.frames([35, 9], 150)
    assert any(f[9] for f in frames)  # it crossed tape ...
    assert all(f[35] == 3 for f in frames)  # ... and stayed in Full


def test_faults_from_a_scenario_and_a_port_that_closes(tmp_path: Path) -> None:
    scenario = tmp_path / "faults.yaml"
    scenario.write_text(
        "faults:\n"
        "  - {kind: sensor_zero, packets: [29], from_s: 1.0, until_s: 1.5}\n"
        "  - {kind: drop_byte, at_s: 2.0}\n"
        "  - {kind: wheel_drop, from_s: 2.5, until_s: 3.0}\n"
        "  - {kind: close_port, at_s: 4.0}\n"
    )
    ids = [7, 29, 43]
    with sim_robot("--pty", "--start", "A:E", "--scenario", str(scenario)) as (proc, path):
        c = RawClient(path)
        c.send(128, 132, 148, 3, *ids, 145, *u16(100), *u16(-100))
        frames: list[dict[int, int]] = []
        with pytest.raises(OSError) as closed:
            while True:
                frames += c.frames(ids, 1)
        c.close()
        assert proc.wait(timeout=WAIT_S) == 0
        assert proc.stderr is not None
        assert "port closed" in proc.stderr.read()
    assert closed.value.errno == errno.EIO  # the tty hung up
    assert any(f[29] == 0 for f in frames) and any(f[29] > 1000 for f in frames)
    dropped = [f for f in frames if f[7] & 0b1100 == 0b1100]
    assert 20 <= len(dropped) <= 40  # 0.5 s of 15 ms frames with both wheel drops
    steps = [delta(b[43], a[43]) for a, b in itertools.pairwise(frames)]
    # 100 mm/s is 3.37 counts a frame; exactly one frame lost its byte: one double step.
    assert sum(1 for s in steps if abs(s) >= 6) == 1
    assert c.skipped > 0


def test_tcp_transport_speaks_the_same_bytes() -> None:
    with sim_robot("--tcp", "127.0.0.1:0", "--start", "a1") as (_, url):
        host, port = url.removeprefix("socket://").rsplit(":", 1)
        with socket.create_connection((host, int(port)), timeout=WAIT_S) as sock:
            sock.sendall(bytes([128, 132, 142, 35]))
            assert sock.recv(1) == b"\x03"

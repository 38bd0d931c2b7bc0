"""The serial link: lifecycle, frames, the watchdog, vanished ports, Ctrl-C."""

from __future__ import annotations

import errno
import socket
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from roomba_dsl.errors import LinkError, ProtocolError
from roomba_dsl.localize.odometry import count_delta
from roomba_dsl.map.load import load_map
from roomba_dsl.map.model import Map
from roomba_dsl.robot import oi
from roomba_dsl.robot.link import SENSOR_PACKETS, Link, open_serial
from roomba_dsl.robot.oi import OIMode
from roomba_dsl.sim.device import VirtualPort, VirtualRoomba, build_device
from roomba_dsl.sim.floor import WheelCommand
from roomba_dsl.sim.scenario import DEFAULT_SCENARIO, Fault, FaultKind, Scenario
from roomba_dsl.sim.serve import start_in_thread

PAPER = str(Path(__file__).resolve().parent.parent / "maps" / "paper.yaml")


@pytest.fixture(scope="module")
def paper() -> Map:
    return load_map(PAPER)


def virtual_link(
    paper: Map, scenario: Scenario = DEFAULT_SCENARIO, **kw: object
) -> tuple[Link, VirtualRoomba]:
    dev = build_device(paper, "A:E", scenario)
    port = VirtualPort(dev)
    link = Link("virtual", opener=lambda url, timeout: port, clock=lambda: dev.time_s, **kw)  # type: ignore[arg-type]
    return link, dev


class FakePort:
    """Records writes; reads come from ``reader`` (bytes, or an exception to raise)."""

    def __init__(self, reader: Callable[[], bytes]) -> None:
        self.reader = reader
        self.written = bytearray()
        self.closed = False

    def read(self, size: int = 1) -> bytes:
        return self.reader()

    def write(self, data: bytes, /) -> int:
        self.written += data
        return len(data)

    def close(self) -> None:
        self.closed = True

    def reset_input_buffer(self) -> None:
        return None

    @property
    def in_waiting(self) -> int:
        return 0

    def commands(self) -> list[oi.Command]:
        return oi.decode_commands(bytes(self.written))


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def fake_link(reader: Callable[[], bytes], clock: Clock, **kw: object) -> tuple[Link, FakePort]:
    port = FakePort(reader)
    link = Link("fake", opener=lambda url, timeout: port, clock=clock, **kw)  # type: ignore[arg-type]
    return link, port


def test_connect_starts_in_full_and_close_leaves_passive(paper: Map) -> None:
    link, dev = virtual_link(paper)
    assert dev.mode is OIMode.OFF and not link.is_connected  # a cheap constructor
    link.connect()
    assert dev.mode is OIMode.FULL
    link.start_stream()
    link.drive(left_mm_s=120, right_mm_s=-80)
    assert dev.wheels == WheelCommand(120, -80)
    link.close()
    assert dev.mode is OIMode.PASSIVE and dev.wheels == WheelCommand(0, 0)
    assert dev.stream_ids == ()
    link.close()  # twice is fine


def test_safe_mode_link(paper: Map) -> None:
    link, dev = virtual_link(paper, mode=OIMode.SAFE)
    with link:
        assert dev.mode is OIMode.SAFE


def test_ctrl_c_inside_with_stops_the_wheels(paper: Map) -> None:
    link, dev = virtual_link(paper)
    with pytest.raises(KeyboardInterrupt), link:
        link.start_stream()
        for count, _ in enumerate(link.frames()):
            link.drive(200, 200)
            if count == 10:
                raise KeyboardInterrupt
    assert dev.wheels == WheelCommand(0, 0) and dev.mode is OIMode.PASSIVE


def test_frames_are_decoded_and_wheel_speeds_clamped(paper: Map) -> None:
    link, dev = virtual_link(paper)
    with link:
        link.start_stream(SENSOR_PACKETS)
        link.drive(812.4, -20.6)
        assert dev.wheels == WheelCommand(500, -21)
        frames = []
        for frame in link.frames():
            frames.append(frame)
            if len(frames) == 50:
                break
        stats = link.stats()
    assert frames[-1].mode is OIMode.FULL
    assert set(frames[-1].values) == {m for p in SENSOR_PACKETS for m in oi.members(p)}
    assert stats.frames == 50 and stats.skipped_bytes == 0 and stats.watchdog_stops == 0


def test_watchdog_stops_the_wheels_when_frames_stop_coming() -> None:
    clock = Clock()

    def silence() -> bytes:
        clock.now += 0.01
        return b""

    link, port = fake_link(silence, clock)
    with link:
        link.start_stream((7,))
        link.drive(200, 200)
        before = len(port.commands())
        for _ in range(20):  # 200 ms: still waiting
            link.poll()
        assert len(port.commands()) == before
        link.poll()
        link.poll()  # 220 ms, past 14 frame periods (210 ms): stop
        assert port.commands()[-1] == oi.DriveDirect(0, 0)
        assert link.stats().watchdog_stops == 1
        for _ in range(10):
            link.poll()
        assert link.stats().watchdog_stops == 1  # once, until the next drive


def test_watchdog_counts_frames_not_seconds_for_a_fast_robot() -> None:
    clock = Clock()

    def silence() -> bytes:
        clock.now += 0.001
        return b""

    link, port = fake_link(silence, clock, time_scale=50.0)
    with link:
        link.start_stream((7,))
        link.drive(200, 200)
        for _ in range(5):  # 5 ms wall is 250 ms of robot time at 50x
            link.poll()
        assert port.commands()[-1] == oi.DriveDirect(0, 0)


def test_a_fast_virtual_robot_may_keep_a_real_robots_watchdog_window() -> None:
    # `run --sim` at 50x: a 5 ms stall of a busy machine is not a dead link.
    clock = Clock()

    def silence() -> bytes:
        clock.now += 0.001
        return b""

    link, port = fake_link(
        silence, clock, time_scale=50.0, watchdog_min_s=0.21, frame_timeout_s=50.0
    )
    with link:
        link.start_stream((7,))
        link.drive(200, 200)
        for _ in range(200):  # 200 ms wall: still waiting
            link.poll()
        assert port.commands()[-1] == oi.DriveDirect(200, 200)
        for _ in range(15):  # past 210 ms: stop
            link.poll()
        assert port.commands()[-1] == oi.DriveDirect(0, 0)


def test_watchdog_stops_the_wheels_on_a_stream_of_garbage() -> None:
    clock = Clock()  # the clock stands still: only bytes count
    link, port = fake_link(lambda: b"\x00" * 10, clock)
    with link:
        link.start_stream((7, 29))  # 8-byte frames: 14 frames are 112 bytes
        link.drive(100, 100)
        for _ in range(11):
            link.poll()
        assert port.commands()[-1] == oi.DriveDirect(100, 100)
        link.poll()
        assert port.commands()[-1] == oi.DriveDirect(0, 0)


def test_a_robot_that_sends_nothing_is_a_link_error() -> None:
    clock = Clock()

    def silence() -> bytes:
        clock.now += 0.5
        return b""

    link, port = fake_link(silence, clock)
    with link:
        link.start_stream((7,))
        link.drive(100, 100)
        with pytest.raises(LinkError, match="sent nothing for 2 s"):
            for _ in range(10):
                link.poll()
    assert port.commands()[-1] == oi.START  # and close still said goodbye


class GarbageRobot:
    """A robot that streams ``good`` valid frames of SENSOR_PACKETS, then 40 random bytes
    every 15 ms (issue 10); the clock moves 15 ms a read."""

    def __init__(self, clock: Clock, good: int) -> None:
        self.clock = clock
        self.good = good
        self.rng = np.random.default_rng(10)
        values = {m: 0 for p in SENSOR_PACKETS for m in oi.members(p)}
        self.frame = oi.encode_frame(SENSOR_PACKETS, values)

    def __call__(self) -> bytes:
        self.clock.now += oi.STREAM_PERIOD_S
        if self.good > 0:
            self.good -= 1
            return self.frame
        return self.rng.integers(0, 256, 40, dtype=np.uint8).tobytes()


@pytest.mark.parametrize("good_frames", [0, 100], ids=["from-the-start", "mid-run"])
def test_a_robot_that_streams_garbage_is_a_link_error_after_the_frame_timeout(
    good_frames: int,
) -> None:
    clock = Clock()
    robot = GarbageRobot(clock, good_frames)
    link, port = fake_link(robot, clock)  # the profile's frame_timeout_s: 2 s
    with link:
        link.start_stream(SENSOR_PACKETS)
        link.drive(200, 200)
        frames = 0
        with pytest.raises(LinkError) as err:
            while True:
                frames += len(link.poll())
                link.drive(200, 200)  # a closed loop answers every read
        garbage_s = clock.now - good_frames * oi.STREAM_PERIOD_S
        assert frames == good_frames
        assert 2.0 <= garbage_s < 2.0 + 2 * oi.STREAM_PERIOD_S
        assert "no valid stream frame for 2 s, though" in str(err.value)
        assert "115200 baud" in str(err.value)
        assert port.commands()[-1] == oi.DriveDirect(0, 0)  # stopped before the error
    assert port.commands()[-3:] == [oi.DriveDirect(0, 0), oi.PauseResume(False), oi.START]


def test_the_frame_timeout_is_the_links_to_set() -> None:
    clock = Clock()
    link, _ = fake_link(GarbageRobot(clock, 0), clock, frame_timeout_s=0.5)
    with link, pytest.raises(LinkError, match=r"no valid stream frame for 0\.5 s"):
        link.start_stream(SENSOR_PACKETS)
        while clock.now < 1.0:
            link.poll()
    assert 0.5 <= clock.now < 0.5 + 2 * oi.STREAM_PERIOD_S


def test_a_vanished_port_is_a_link_error_after_trying_to_stop() -> None:
    def gone() -> bytes:
        raise OSError(errno.EIO, "Input/output error")

    link, port = fake_link(gone, Clock())
    link.connect()
    link.start_stream((7,))
    link.drive(300, 300)
    with pytest.raises(LinkError, match="vanished") as err:
        link.poll()
    assert isinstance(err.value.__cause__, OSError)
    assert port.commands()[-1] == oi.DriveDirect(0, 0)
    assert port.closed and not link.is_connected
    link.close()  # nothing left to do, and no error


def test_the_virtual_port_closing_is_a_link_error(paper: Map) -> None:
    link, _ = virtual_link(paper, Scenario(faults=(Fault(FaultKind.CLOSE_PORT, 0.5),)))
    with link, pytest.raises(LinkError, match="vanished"):
        link.start_stream((35,))
        for _ in link.frames():
            link.drive(100, 100)


def test_query_list(paper: Map) -> None:
    link, _ = virtual_link(paper)
    with link:
        assert link.query((35, 43)) == {35: 3, 43: 0}
        link.start_stream((35,))
        with pytest.raises(ProtocolError, match="pause the stream"):
            link.query((35,))
        link.pause_stream()
        assert link.query((35,)) == {35: 3}


def test_query_without_a_reply_times_out() -> None:
    clock = Clock()

    def silence() -> bytes:
        clock.now += 0.1
        return b""

    link, _ = fake_link(silence, clock)
    with link, pytest.raises(ProtocolError, match="no reply"):
        link.query((7,))


def test_streams_that_do_not_fit_115200_baud_are_refused(paper: Map) -> None:
    link, _ = virtual_link(paper)
    with link, pytest.raises(ProtocolError, match="needs 246 bytes"):
        link.start_stream((100, 100, 100))


def test_using_a_link_before_connect_is_a_clear_error() -> None:
    link = Link("fake", opener=lambda url, timeout: FakePort(lambda: b""))  # type: ignore[arg-type,return-value]
    with pytest.raises(LinkError, match="not connected"):
        link.drive(0, 0)
    with pytest.raises(ProtocolError, match="no stream"):
        link.poll()


def test_open_serial_uses_the_oi_settings() -> None:
    port = open_serial("loop://", 0.01)
    try:
        assert port.baudrate == 115200  # type: ignore[attr-defined]
        assert (port.bytesize, port.parity, port.stopbits) == (8, "N", 1)  # type: ignore[attr-defined]
        assert not port.xonxoff  # type: ignore[attr-defined]
    finally:
        port.close()


def test_a_missing_port_is_a_link_error(tmp_path: Path) -> None:
    with pytest.raises(LinkError, match="cannot open the robot's port"):
        Link(str(tmp_path / "ttyUSB9")).connect()
    with pytest.raises(LinkError, match="cannot open"):
        Link("nosuch://x").connect()


def test_over_a_real_pty_against_the_device_in_a_thread(paper: Map) -> None:
    dev = build_device(paper, "a1")
    with start_in_thread(dev, time_scale=20) as running, Link(running.url, time_scale=20) as link:
        link.start_stream((35, 43, 44))
        frames = []
        for frame in link.frames():
            link.drive(150, 150)
            frames.append(frame)
            if len(frames) == 100:
                break
        assert dev.wheels == WheelCommand(150, 150)
    assert dev.mode is OIMode.PASSIVE and dev.wheels == WheelCommand(0, 0)
    assert count_delta(frames[-1][43], frames[0][43]) > 300
    assert link.stats().skipped_bytes == 0


def test_a_pty_that_closes_is_a_link_error_not_a_traceback(paper: Map) -> None:
    scenario = Scenario(faults=(Fault(FaultKind.CLOSE_PORT, 0.6),))
    dev = build_device(paper, "a1", scenario)
    with start_in_thread(dev, time_scale=20) as running:
        link = Link(running.url, time_scale=20)
        with link, pytest.raises(LinkError, match="vanished"):
            link.start_stream((35,))
            for _ in link.frames():
                link.drive(100, 100)
        assert running.stop() is not None and dev.closed


def test_over_socket_a_poll_reads_a_whole_frame_not_one_byte() -> None:
    # pyserial's socket:// in_waiting is only 0 or 1: read one byte a poll, and a client
    # keeps up with about 20x real time at most (issue 10: runs over TCP at --fast lost
    # the line, acting on frames read ever later).
    ids = (7, 29, 43, 44)
    stream = oi.encode_frame(ids, {7: 0, 29: 2600, 43: 10, 44: 20}) * 50
    with socket.create_server(("127.0.0.1", 0)) as server:
        host, port = server.getsockname()[:2]
        link = Link(f"socket://{host}:{port}", frame_timeout_s=60.0)
        link.connect()
        client, _ = server.accept()
        with client:
            try:
                link.start_stream(ids)
                client.sendall(stream)
                frames, polls = 0, 0
                while frames < 50:
                    frames += len(link.poll())
                    polls += 1
            finally:
                link.close()  # before the robot's end: pyserial leaks a socket it cannot shut
    assert frames == 50 and polls == 50

"""The virtual Roomba's device logic, in process: modes, drive, replies, faults, scenarios."""

from __future__ import annotations

import itertools
import math
import threading
from pathlib import Path

import pytest

from roomba_dsl.errors import ScenarioError, UsageError
from roomba_dsl.map.load import load_map
from roomba_dsl.map.model import Map
from roomba_dsl.robot import oi
from roomba_dsl.robot.oi import OIMode
from roomba_dsl.sim.device import VirtualPort, VirtualRoomba, build_device, drive_to_wheels
from roomba_dsl.sim.floor import WheelCommand
from roomba_dsl.sim.scenario import Fault, FaultKind, Scenario, load_scenario, scenario_from_bytes
from roomba_dsl.sim.serve import PtyEndpoint, serve, start_in_thread

PAPER = str(Path(__file__).resolve().parent.parent / "maps" / "paper.yaml")


@pytest.fixture(scope="module")
def paper() -> Map:
    return load_map(PAPER)


def device(paper: Map, start: str = "A:E", **kw: object) -> VirtualRoomba:
    return build_device(paper, start, Scenario(**kw))  # type: ignore[arg-type]


def send(dev: VirtualRoomba, *commands: oi.Command) -> bytes:
    return dev.receive(oi.encode_all(commands))


def ticks(dev: VirtualRoomba, count: int) -> list[bytes]:
    return [dev.tick() for _ in range(count)]


def test_off_until_start(paper: Map) -> None:
    dev = device(paper)
    assert dev.mode is OIMode.OFF
    assert send(dev, oi.FULL, oi.Sensors(35), oi.DriveDirect(100, 100)) == b""
    assert send(dev, oi.START, oi.Sensors(35)) == b"\x01"


def test_drive_in_passive_is_ignored_and_safe_full_obey(paper: Map) -> None:
    dev = device(paper)
    send(dev, oi.START, oi.DriveDirect(100, 100))
    assert dev.wheels == WheelCommand(0, 0)
    send(dev, oi.SAFE, oi.DriveDirect(left_mm_s=-50, right_mm_s=120))
    assert dev.wheels == WheelCommand(-50, 120)
    send(dev, oi.FULL, oi.Drive(200, oi.SPIN_CW_RADIUS))
    assert dev.wheels == WheelCommand(200, -200)
    send(dev, oi.START)  # back to Passive: the motors stop
    assert dev.wheels == WheelCommand(0, 0)


@pytest.mark.parametrize(
    ("velocity", "radius", "wheels"),
    [
        (200, oi.STRAIGHT_RADIUS, (200, 200)),
        (200, 32767, (200, 200)),
        (-150, oi.STRAIGHT_RADIUS, (-150, -150)),
        (100, oi.SPIN_CCW_RADIUS, (-100, 100)),
        (100, oi.SPIN_CW_RADIUS, (100, -100)),
        (200, 500, (153, 247)),  # positive radius turns left: the left wheel is slower
        (200, -500, (247, 153)),
        (500, 200, (130, 500)),  # the outer wheel is held at 500, the radius kept
        (800, 30000, (445, 500)),  # out of range: clamped to 500 mm/s and 2000 mm
    ],
)
def test_drive_radius_to_wheel_speeds(velocity: int, radius: int, wheels: tuple[int, int]) -> None:
    assert drive_to_wheels(velocity, radius, 235.0) == wheels


def test_requested_velocity_packets(paper: Map) -> None:
    dev = device(paper)
    send(dev, oi.START, oi.FULL, oi.Drive(-200, 500))
    reply = send(dev, oi.QueryList((39, 40, 41, 42)))
    assert oi.decode_reply((39, 40, 41, 42), reply) == {39: -200, 40: 500, 41: -247, 42: -153}


def test_sensors_and_query_list_replies_have_spec_sizes(paper: Map) -> None:
    dev = device(paper)
    send(dev, oi.START)
    for pid in [*oi.PACKETS, *oi.GROUPS]:
        assert len(send(dev, oi.Sensors(pid))) == oi.data_size(pid)
    assert dev.receive(bytes([142, 102])) == b""  # not a packet: no reply
    assert len(dev.receive(bytes([149, 3, 7, 102, 29]))) == 3  # unknown ids left out


def test_distance_and_angle_reset_when_read(paper: Map) -> None:
    dev = device(paper, encoders=(0, 0))
    send(dev, oi.START, oi.FULL, oi.DriveDirect(left_mm_s=-100, right_mm_s=100))
    ticks(dev, 100)  # 1.5 s: 150 mm each way
    values = oi.decode_reply((19, 20), send(dev, oi.QueryList((19, 20))))
    assert values[19] == 0
    assert values[20] == pytest.approx(math.degrees(300 / 235), abs=1)
    again = oi.decode_reply((19, 20), send(dev, oi.QueryList((19, 20))))
    assert again == {19: 0, 20: 0}


def test_stream_every_tick_and_pause(paper: Map) -> None:
    dev = device(paper)
    send(dev, oi.START, oi.Stream((35, 43)))
    frames = ticks(dev, 5)
    assert all(oi.checksum_ok(f) and len(f) == oi.frame_length((35, 43)) for f in frames)
    send(dev, oi.PauseResume(False))
    assert ticks(dev, 3) == [b"", b"", b""]
    assert dev.stream_ids == ()
    send(dev, oi.PauseResume(True))
    assert dev.tick() != b""
    send(dev, oi.Stream(()))  # an empty list stops the stream
    assert dev.tick() == b""
    assert dev.frames_sent == 6


def test_a_stream_too_long_for_the_baud_rate_is_not_sent(paper: Map) -> None:
    # sim: the real robot's frames would be corrupt; the device must not fail either.
    dev = device(paper)
    send(dev, oi.START, oi.Stream((100, 100, 100, 106)))
    assert dev.stream_ids == () and ticks(dev, 3) == [b"", b"", b""]
    send(dev, oi.Stream((100,)))
    assert dev.stream_ids == (100,) and all(ticks(dev, 3))


def test_c2_stop_turns_the_oi_off(paper: Map) -> None:
    dev = device(paper)
    send(dev, oi.START, oi.Stream((35,)), oi.Simple(oi.Opcode.STOP))
    assert dev.mode is OIMode.OFF and dev.tick() == b""


def test_safe_mode_falls_back_on_a_wheel_drop(paper: Map) -> None:
    lift = Fault(FaultKind.WHEEL_DROP, from_s=0.3, until_s=0.6)
    dev = device(paper, faults=(lift,))
    send(dev, oi.START, oi.SAFE, oi.DriveDirect(100, 100))
    ticks(dev, 19)
    assert dev.mode is OIMode.SAFE
    ticks(dev, 2)
    assert dev.mode is OIMode.PASSIVE and dev.wheels == WheelCommand(0, 0)


def test_full_mode_ignores_a_wheel_drop(paper: Map) -> None:
    lift = Fault(FaultKind.WHEEL_DROP, from_s=0.0, until_s=1.0)
    dev = device(paper, faults=(lift,))
    send(dev, oi.START, oi.FULL, oi.DriveDirect(100, 100))
    ticks(dev, 10)
    assert dev.mode is OIMode.FULL
    assert dev.values()[7] == 0b1100


def test_passive_falls_asleep_after_idle(paper: Map) -> None:
    dev = device(paper, passive_sleep_s=3.0)
    send(dev, oi.START, oi.Stream((35,)))
    ticks(dev, 199)
    assert dev.mode is OIMode.PASSIVE
    ticks(dev, 1)
    assert dev.mode is OIMode.OFF and dev.tick() == b""


def test_sensor_zero_and_drop_byte_faults(paper: Map) -> None:
    faults = (
        Fault(FaultKind.SENSOR_ZERO, 0.15, 0.3, packets=(29, 44)),
        Fault(FaultKind.DROP_BYTE, 0.45, byte=0),
    )
    dev = device(paper, faults=faults)
    send(dev, oi.START, oi.Stream((29, 44)))
    frames = ticks(dev, 40)
    parser = oi.StreamParser((29, 44))
    decoded = parser.feed(b"".join(frames))
    assert len(decoded) == 39
    assert [f[29] for f in decoded[9:19]] == [0] * 10
    assert decoded[8][29] > 1000 and decoded[19][29] > 1000
    assert len(frames[29]) == oi.frame_length((29, 44)) - 1  # at 0.45 s, header dropped


def test_close_port_fault(paper: Map) -> None:
    dev = device(paper, faults=(Fault(FaultKind.CLOSE_PORT, 0.3),))
    send(dev, oi.START)
    ticks(dev, 19)
    assert not dev.closed
    dev.tick()
    assert dev.closed


def test_virtual_port_runs_in_lock_step(paper: Map) -> None:
    dev = device(paper)
    port = VirtualPort(dev)
    port.write(oi.encode_all([oi.START, oi.Stream((35,))]))
    assert port.read(100) == oi.encode_frame((35,), {35: 1})
    assert dev.ticks == 1
    port.close()
    with pytest.raises(OSError):
        port.read(1)


def test_served_in_a_thread_over_a_pty(paper: Map) -> None:
    import os
    import select
    import tty

    dev = device(paper)
    with start_in_thread(dev, time_scale=20) as running:
        fd = os.open(running.url, os.O_RDWR | os.O_NOCTTY)
        try:
            tty.setraw(fd)
            os.write(fd, bytes([128, 132, 142, 35]))
            ready, _, _ = select.select([fd], [], [], 5.0)
            assert ready and os.read(fd, 1) == b"\x03"
        finally:
            os.close(fd)
    assert running.summary is not None and not running.summary.port_closed
    assert not any(t.name == "virtual-roomba" and t.is_alive() for t in threading.enumerate())


def test_bytes_sent_before_the_stop_still_reach_the_device(paper: Map) -> None:
    # A client's goodbye (wheels stop, Start -> Passive) written just before the owner
    # stops the device must not be lost, or the robot is left in Full mode.
    import os
    import tty

    dev = device(paper)
    endpoint = PtyEndpoint()
    fd = os.open(endpoint.url, os.O_RDWR | os.O_NOCTTY)
    try:
        tty.setraw(fd)
        os.write(fd, oi.encode_all([oi.START, oi.mode_command(OIMode.FULL)]))
        os.write(fd, oi.encode_all([oi.DriveDirect(100, 100), oi.STOP_WHEELS, oi.START]))
        stop = threading.Event()
        stop.set()
        serve(dev, endpoint, time_scale=20, stop=stop)
    finally:
        os.close(fd)
    assert dev.mode is OIMode.PASSIVE
    assert dev.wheels == WheelCommand(0, 0)


class _ClientOnAClock:
    """An endpoint whose client lives on a clock of its own (:meth:`clock`, passed to
    ``serve``): waiting for the client moves that clock on, so a served run takes no
    wall time and gives the same frames every time. The clock counts whole nanoseconds,
    as ``time.monotonic_ns`` does, and every wait moves it on (a ``select`` with no
    timeout takes time too: ``serve`` relies on that after a rounding).

    The client answers each stream frame ``delay_s`` late with ``answer`` until it has
    read ``frames`` frames; then it stops the wheels and reads on without answering,
    and the run ends ``read_on_s`` later.
    """

    url = "clock://client"

    def __init__(self, answer: oi.Command, delay_s: float, frames: int, read_on_s: float) -> None:
        self._now_ns = 0
        self.frames_s: list[float] = []
        """When each stream frame reached the client."""
        self.stopped_s = math.inf
        """When the client sent its stop (it reaches the device ``delay_s`` later)."""
        self.stop = threading.Event()
        self._answer, self._delay_s, self._frames, self._read_on_s = (
            answer,
            delay_s,
            frames,
            read_on_s,
        )
        self._parser = oi.StreamParser((35,))
        self._pending: list[tuple[float, bytes]] = []

    @property
    def now_s(self) -> float:
        return self._now_ns / 1e9

    def clock(self) -> float:
        return self.now_s

    def write(self, data: bytes) -> None:
        """The client writes ``data``; it reaches the device ``delay_s`` from now."""
        self._pending.append((self.now_s + self._delay_s, data))

    def wait(self, timeout_s: float) -> bool:
        due_s = min((at_s for at_s, _ in self._pending), default=math.inf)
        if due_s <= self.now_s + timeout_s:
            self._now_ns = max(self._now_ns, math.ceil(due_s * 1e9))
            return True
        self._now_ns += max(1, math.ceil(timeout_s * 1e9))  # even a poll takes time
        if self.now_s >= self.stopped_s + self._read_on_s:
            self.stop.set()
        return False

    def receive(self) -> bytes:
        came = [data for at_s, data in self._pending if at_s <= self.now_s]
        self._pending = [(at_s, data) for at_s, data in self._pending if at_s > self.now_s]
        return b"".join(came)

    def send(self, data: bytes) -> None:
        for _ in self._parser.feed(data):
            self.frames_s.append(self.now_s)
            if len(self.frames_s) < self._frames:
                self.write(oi.encode(self._answer))
            elif len(self.frames_s) == self._frames:
                self.write(oi.encode(oi.STOP_WHEELS))
                self.stopped_s = self.now_s

    def backlog(self) -> int:
        return 0

    def close(self) -> None:
        return None


def test_faster_than_real_time_a_moving_robot_waits_for_the_clients_answer(paper: Map) -> None:
    # At 50x a tick is 0.3 ms; a client that answers each frame 5 ms late must still
    # see one frame per answer while the wheels turn, not the 16 a wall clock would
    # have simulated meanwhile (the robot would drive on without its commands).
    dev = device(paper, "a1")
    drive = oi.DriveDirect(100, 100)
    client = _ClientOnAClock(drive, delay_s=0.005, frames=30, read_on_s=0.25)
    client.write(oi.encode_all([oi.START, oi.mode_command(OIMode.FULL), oi.Stream((35,)), drive]))
    serve(dev, client, time_scale=50, stop=client.stop, clock=client.clock)
    moving = client.frames_s[:30]
    gaps_s = [later - earlier for earlier, later in itertools.pairwise(moving)]
    # (A frame may follow another at once where the device catches up on a tick due.)
    assert sum(gap_s < 0.004 for gap_s in gaps_s) <= 2, gaps_s
    # Stopped, it does not wait: the client reads on without answering, and a frame
    # comes every tick (a moving robot would send one per ANSWER_WAIT_S, 2 in 0.2 s).
    tick_s = oi.STREAM_PERIOD_S / 50
    begin_s = client.stopped_s + 0.05  # past what was sent before the stop took effect
    stopped = [at_s for at_s in client.frames_s if begin_s < at_s <= begin_s + 0.2]
    assert len(stopped) == pytest.approx(0.2 / tick_s, abs=2)
    assert dev.wheels == WheelCommand(0, 0)


# -- scenario files ------------------------------------------------------------------


def test_a_full_scenario_file_reads(paper: Map, tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(
        "seed: 7\n"
        "encoders: {left: 65500, right: 3}\n"
        "passive_sleep_s: null\n"
        "floor: {tape_width_m: 0.04, wheel_scale: [1.0, 1.01], floor_scale: 0.95}\n"
        "obstacles:\n"
        "  - {x_m: 1.0, y_m: 0.5, radius_m: 0.2}\n"
        "  - {on: a1, at_m: 1.0, from_s: 2, until_s: 4}\n"
        "faults:\n"
        "  - {kind: sensor_zero, packets: [28, 29], from_s: 1, until_s: 2}\n"
        "  - {kind: close_port, at_s: 9}\n"
    )
    s = load_scenario(str(path), paper)
    assert (s.seed, s.encoders, s.passive_sleep_s) == (7, (65500, 3), None)
    assert s.floor.tape_width_m == 0.04 and s.floor.wheel_scale == (1.0, 1.01)
    assert s.obstacles[1].x_m == pytest.approx(1.0) and s.obstacles[1].until_s == 4
    assert s.faults[0].packets == (28, 29)
    assert s.faults[1] == Fault(FaultKind.CLOSE_PORT, 9.0)


def test_an_empty_scenario_is_the_default(paper: Map) -> None:
    assert scenario_from_bytes("s.yaml", b"# nothing\n\n", paper) == Scenario()


def test_scenario_errors_are_all_reported_with_lines(paper: Map) -> None:
    text = (
        b"sead: 1\n"
        b"obstacles:\n"
        b"  - {on: z9, at_m: 1}\n"
        b"  - {radius_m: 0.1}\n"
        b"faults:\n"
        b"  - {kind: drop_bytes, at_s: 1}\n"
        b"  - {kind: sensor_zero, packets: [99]}\n"
        b"floor: {tape_width_m: -1}\n"
    )
    with pytest.raises(ScenarioError) as err:
        scenario_from_bytes("s.yaml", text, paper)
    found = [(d.code, d.span.line if d.span else 0, d.hint) for d in err.value.diagnostics]
    assert ("S001", 1, "did you mean 'seed'?") in found
    assert [c for c, _, _ in found] == ["S001", "S004", "S005", "S004", "S003", "S003"]
    assert ("S004", 6, "did you mean 'drop_byte'?") in found
    assert [line for _, line, _ in found] == [1, 3, 4, 6, 7, 8]  # in the order of the file


# -- seeds and speeds: checked where a device is served -------------------------------


def test_a_seed_that_is_not_one_is_refused_by_the_device(paper: Map) -> None:
    with pytest.raises(UsageError, match="seed -1: a seed is a whole number from 0"):
        build_device(paper, "A:E", Scenario(seed=-1))


class _Closable:
    """An endpoint that only records being closed (serve refuses before any I/O)."""

    url = "loop://"
    closed = False

    def wait(self, timeout_s: float) -> bool:
        raise AssertionError("no I/O for a refused speed")

    def receive(self) -> bytes:
        raise AssertionError("no I/O for a refused speed")

    def send(self, data: bytes) -> None:
        raise AssertionError("no I/O for a refused speed")

    def backlog(self) -> int:
        return 0

    def close(self) -> None:
        self.closed = True


@pytest.mark.parametrize("speed", [0.0, -1.0, math.nan, math.inf, 1.5e6])
def test_a_speed_that_is_not_a_time_scale_is_refused_before_serving(
    paper: Map, speed: float
) -> None:
    device = build_device(paper, "A:E")
    endpoint = _Closable()
    ready: list[str] = []
    with pytest.raises(UsageError, match="must be above 0 and at most 1e"):
        serve(device, endpoint, time_scale=speed, ready=ready.append)
    assert endpoint.closed and not ready
    threads = threading.active_count()
    with pytest.raises(UsageError, match="must be above 0 and at most 1e"):
        start_in_thread(device, time_scale=speed)
    assert threading.active_count() == threads

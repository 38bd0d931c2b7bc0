"""The virtual Roomba: the device side of the Open Interface on a simulated floor.

Three layers, so that each can be used (and tested) alone:

- :class:`VirtualRoomba` is the device: bytes from a client in (:meth:`~VirtualRoomba.receive`
  returns the replies), one 15 ms sensor period at a time (:meth:`~VirtualRoomba.tick`
  returns the stream frame, if any). It has modes Off, Passive, Safe and Full with Safe's
  reflexes, Drive, Drive Direct, Drive PWM, Sensors, Query List, Stream and
  Pause/Resume, and the scenario's faults. No I/O and no clock: simulated time is the
  number of ticks times 15 ms, and every random draw comes from the scenario's seed.
- :class:`VirtualPort` wires a device to a serial-port-like object in the same process,
  in lock step (a read that finds nothing pending runs one tick): instant,
  deterministic, for tests and fast dry runs of the real driver.
- :func:`serve` runs a device on a pseudo-terminal (:class:`PtyEndpoint`) or a TCP port
  (:class:`TcpEndpoint`), pacing simulated time at ``speed`` times the wall clock;
  :func:`start_in_thread` does that in a background thread, and ``roomba-dsl sim-robot``
  in its own process.

Behaviour follows shared/OI.md; choices where the spec is silent are marked "sim:".
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import math
import os
import select
import socket
import struct
import termios
import threading
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass, replace
from types import TracebackType
from typing import Protocol

import numpy as np

from roomba_dsl.errors import UsageError
from roomba_dsl.localize.odometry import encoder_reading
from roomba_dsl.localize.profile import OdometryParams
from roomba_dsl.map.model import DEFAULT_STRIPES, Map, StripeLayout
from roomba_dsl.robot import oi
from roomba_dsl.robot.oi import OIMode, Opcode
from roomba_dsl.sim.floor import Floor, FloorState, Pose, Reading, WheelCommand, start_pose
from roomba_dsl.sim.scenario import DEFAULT_SCENARIO, MAX_SEED, Fault, FaultKind, Scenario

PERIOD_S = oi.STREAM_PERIOD_S
FAST_SPEED = 50.0
MAX_SPEED = 1e6
"""Served time scales (simulated seconds per wall second) are above 0 and below this."""
"""``--fast``: simulated time runs 50 times faster than the wall clock."""
BACKLOG_FRAMES = 4
"""Faster than real time, the device waits for a reader this many frames behind."""
MAX_BURST_TICKS = 20
"""Ticks run back to back at most before the device gives up catching up with the clock."""
ANSWER_WAIT_S = 0.1
"""Faster than real time, a moving robot waits this long (wall time) at most for the
client's answer to a frame before it simulates the next one."""
MAX_OWED = 8
"""Unanswered frames counted at most (a client that fell silent owes no more)."""
ANSWER_PATIENCE = 3
"""Waits that run out in a row before the device stops waiting for a client's answers
(until it answers a frame again)."""
GARBAGE_BYTES = 40
"""A garbage fault sends this many random bytes a tick (a stream frame's worth)."""
DRAIN_READS = 16
"""Reads of client bytes at most after a stop (a goodbye is a few bytes; this bounds it)."""

_DATA_LESS_TO_PASSIVE = frozenset(
    {Opcode.START, Opcode.POWER, Opcode.SPOT, Opcode.CLEAN, Opcode.MAX, Opcode.SEEK_DOCK}
)


def drive_to_wheels(velocity_mm_s: int, radius_mm: int, wheel_base_mm: float) -> tuple[int, int]:
    """Left and right wheel speeds for a Drive command, as the OI turns one into the other.

    The velocity is the centre's; an arc whose outer wheel would exceed 500 mm/s is
    slowed as a whole, keeping its radius. sim: a radius of 0 drives straight.
    """
    v = oi.clamp_speed(velocity_mm_s)
    if radius_mm in (oi.STRAIGHT_RADIUS, 32767, 0):
        return v, v
    if radius_mm == oi.SPIN_CW_RADIUS:
        return v, -v
    if radius_mm == oi.SPIN_CCW_RADIUS:
        return -v, v
    r = max(-oi.MAX_RADIUS_MM, min(oi.MAX_RADIUS_MM, radius_mm))
    half = wheel_base_mm / 2
    left, right = v * (r - half) / r, v * (r + half) / r
    scale = min(1.0, oi.MAX_SPEED_MM_S / max(abs(left), abs(right), 1e-9))
    return round(left * scale), round(right * scale)


class VirtualRoomba:
    """A Roomba 521's Open Interface over a :class:`Floor`; see the module docstring.

    Args:
        floor: the tape and obstacles.
        start: where the robot stands at power-on.
        scenario: seed, faults, encoder start values, Passive sleep.
    Raises:
        UsageError: the scenario's seed is not one (a negative ``--seed``).
    """

    def __init__(self, floor: Floor, start: Pose, scenario: Scenario = DEFAULT_SCENARIO) -> None:
        if not 0 <= scenario.seed <= MAX_SEED:  # a scenario file's is checked; --seed is not
            raise UsageError(
                f"seed {scenario.seed}: a seed is a whole number from 0 to {MAX_SEED}",
                hint="seeds are 0 or more",
            )
        self.floor = floor
        self.scenario = scenario
        self._rng = np.random.default_rng(scenario.seed)
        self._state = FloorState(
            start,
            left_counts=float(scenario.encoders[0]),
            right_counts=float(scenario.encoders[1]),
        )
        self._parser = oi.CommandParser()
        self.mode = OIMode.OFF
        """sim: the robot is powered on and waits for Start, as after pressing power."""
        self._wheels = WheelCommand()
        self._requested = (0, 0, 0, 0)  # velocity, radius, right, left (packets 39..42)
        self._stream: tuple[int, ...] = ()
        self._streaming = False
        self._distance_mm = 0.0
        self._angle_deg = 0.0
        self._idle_s = 0.0
        self._song = 0
        self._dropped: set[int] = set()
        self.ticks = 0
        self.frames_sent = 0
        self.commands_received = 0
        self.closed = False
        """True once a close_port fault fired: the port is gone."""
        self._values = self._packet_values(self.floor.sense(self._state, self._rng))

    # -- what tests and the simulator's users may look at -------------------------

    @property
    def time_s(self) -> float:
        """Simulated time: 15 ms per tick run (`serve` runs none before the first Start)."""
        return self.ticks * PERIOD_S

    @property
    def state(self) -> FloorState:
        """The ground truth: pose, encoders (unwrapped), lifted."""
        return self._state

    @property
    def wheels(self) -> WheelCommand:
        """The wheel speeds the robot is holding."""
        return self._wheels

    @property
    def stream_ids(self) -> tuple[int, ...]:
        """The streamed packet list, while a stream runs (empty when paused or stopped)."""
        return self._stream if self._streaming else ()

    def values(self) -> dict[int, int]:
        """The latest sensor values by packet id (refreshed every tick)."""
        return dict(self._values)

    # -- bytes in -------------------------------------------------------------------

    def receive(self, data: bytes) -> bytes:
        """Take bytes from the client; return the replies (Sensors / Query List data)."""
        out = bytearray()
        for command in self._parser.feed(data):
            self.commands_received += 1
            out += self._handle(command)
        return bytes(out)

    def _handle(self, command: oi.Command) -> bytes:
        if self.mode is OIMode.OFF and command not in (oi.START,):
            return b""  # the OI waits for Start
        self._idle_s = 0.0
        match command:
            case oi.Simple(opcode):
                if opcode in _DATA_LESS_TO_PASSIVE:
                    self._set_mode(OIMode.PASSIVE)
                elif opcode in (Opcode.SAFE, Opcode.CONTROL):
                    self._set_mode(OIMode.SAFE)
                elif opcode is Opcode.FULL:
                    self._set_mode(OIMode.FULL)
                elif opcode is Opcode.STOP:  # C2: OI off, streams stop
                    self._set_mode(OIMode.OFF)
                    self._streaming = False
            case oi.Drive(velocity, radius):
                if self._driving_allowed():
                    left, right = drive_to_wheels(
                        velocity, radius, self.floor.odometry.wheel_base_mm
                    )
                    self._set_wheels(left, right, (velocity, radius, right, left))
            case oi.DriveDirect(left, right):
                if self._driving_allowed():
                    self._set_wheels(left, right, (0, 0, right, left))
            case oi.DrivePwm(left_pwm, right_pwm):
                if self._driving_allowed():
                    # sim: full duty cycle is top speed.
                    left, right = round(left_pwm * 500 / 255), round(right_pwm * 500 / 255)
                    self._set_wheels(left, right, (0, 0, right, left))
            case oi.Play(number):
                if self._driving_allowed():
                    self._song = number
            case oi.Sensors(packet_id):
                if oi.is_packet_id(packet_id):
                    return self._read_out((packet_id,))
            case oi.QueryList(ids):
                # sim: unknown ids are left out of the reply.
                return self._read_out(tuple(i for i in ids if oi.is_packet_id(i)))
            case oi.Stream(ids):
                known = tuple(i for i in ids if oi.is_packet_id(i))
                # sim: a frame that 115200 baud cannot carry in 15 ms is not sent; the
                # real robot's would be corrupt, so a client sees no valid frame either way.
                fits = bool(known) and oi.frame_length(known) <= oi.MAX_FRAME_BYTES
                self._stream = known if fits else ()
                self._streaming = fits
            case oi.PauseResume(resume):
                self._streaming = resume and bool(self._stream)
        return b""

    def _driving_allowed(self) -> bool:
        return self.mode in (OIMode.SAFE, OIMode.FULL)

    def _set_mode(self, mode: OIMode) -> None:
        self.mode = mode
        if mode in (OIMode.OFF, OIMode.PASSIVE):
            self._set_wheels(0, 0, (0, 0, 0, 0))
        self._values[35] = int(mode)

    def _set_wheels(self, left: int, right: int, requested: tuple[int, int, int, int]) -> None:
        self._wheels = WheelCommand(oi.clamp_speed(left), oi.clamp_speed(right))
        self._requested = tuple(max(-32768, min(32767, v)) for v in requested)  # type: ignore[assignment]
        for pid, value in zip((39, 40, 41, 42), self._requested, strict=True):
            self._values[pid] = value

    def _read_out(self, ids: tuple[int, ...]) -> bytes:
        """The data bytes of ``ids`` now; reading distance or angle resets them."""
        values = self._with_odometry(ids)
        return oi.encode_reply(ids, values)

    def _with_odometry(self, ids: tuple[int, ...]) -> dict[int, int]:
        wanted = {m for pid in ids for m in oi.members(pid)}
        values = self._values
        if 19 in wanted or 20 in wanted:
            values = dict(values)
            if 19 in wanted:
                whole = max(-32768, min(32767, math.trunc(self._distance_mm)))
                values[19] = whole
                self._distance_mm -= whole
            if 20 in wanted:
                whole = max(-32768, min(32767, math.trunc(self._angle_deg)))
                values[20] = whole
                self._angle_deg -= whole
        return values

    # -- time -----------------------------------------------------------------------

    def tick(self) -> bytes:
        """Advance one 15 ms sensor period; return the stream frame it sends (or b"")."""
        if self.closed:
            return b""
        time_s = self.time_s
        faults = self.scenario.faults
        lifted = any(f.kind is FaultKind.WHEEL_DROP and f.active(time_s) for f in faults)
        state = self._state if self._state.lifted == lifted else replace(self._state, lifted=lifted)
        before_l, before_r = state.left_counts, state.right_counts
        state = self.floor.step(state, self._wheels, PERIOD_S, self._rng)
        self._state = state
        self.ticks += 1
        time_s = self.time_s
        wheels = self.floor.odometry
        left_mm = (state.left_counts - before_l) * wheels.distance_per_count_mm
        right_mm = (state.right_counts - before_r) * wheels.distance_per_count_mm
        self._distance_mm += (left_mm + right_mm) / 2
        self._angle_deg += math.degrees((right_mm - left_mm) / wheels.wheel_base_mm)
        reading = self.floor.sense(state, self._rng)
        self._values = self._packet_values(reading)
        self._reflexes(reading)
        self._idle_s += PERIOD_S
        sleep_s = self.scenario.passive_sleep_s
        if self.mode is OIMode.PASSIVE and sleep_s is not None and self._idle_s >= sleep_s:
            self._set_mode(OIMode.OFF)  # OI spec: Passive sleeps after 5 minutes idle
            self._streaming = False
        if any(f.kind is FaultKind.CLOSE_PORT and f.started(time_s) for f in faults):
            self.closed = True
            return b""
        if any(f.kind is FaultKind.GARBAGE and f.active(time_s) for f in faults):
            return self._rng.integers(0, 256, GARBAGE_BYTES, dtype=np.uint8).tobytes()
        if not self._streaming:
            return b""
        frame = oi.encode_frame(self._stream, self._with_odometry(self._stream))
        self.frames_sent += 1
        return self._drop_byte(frame, time_s, faults)

    def _drop_byte(self, frame: bytes, time_s: float, faults: tuple[Fault, ...]) -> bytes:
        for index, fault in enumerate(faults):
            if fault.kind is FaultKind.DROP_BYTE and fault.started(time_s):
                if index in self._dropped:
                    continue
                self._dropped.add(index)
                at = len(frame) // 2 if fault.byte is None else min(fault.byte, len(frame) - 1)
                return frame[:at] + frame[at + 1 :]
        return frame

    def _reflexes(self, reading: Reading) -> None:
        if self.mode is not OIMode.SAFE:
            return
        dropped = bool(
            reading.bumps
            & (oi.BumpsWheelDrops.WHEEL_DROP_LEFT | oi.BumpsWheelDrops.WHEEL_DROP_RIGHT)
        )
        forward = self._wheels.left_mm_s + self._wheels.right_mm_s > 0
        if dropped or (any(reading.cliffs) and forward):
            # OI spec: Safe mode stops the motors and falls back to Passive.
            self._set_mode(OIMode.PASSIVE)

    def _packet_values(self, reading: Reading) -> dict[int, int]:
        state = self._state
        moving = self._wheels.left_mm_s != 0 or self._wheels.right_mm_s != 0
        v = {pid: 0 for pid in oi.PACKETS}
        v[7] = int(reading.bumps)
        v[9], v[10], v[11], v[12] = (int(c) for c in reading.cliffs)
        v[22] = 14_800  # sim: a healthy battery, not charging
        v[23] = (
            -(300 + abs(self._wheels.left_mm_s) + abs(self._wheels.right_mm_s)) if moving else -150
        )
        v[24] = 28
        v[25] = 2_500
        v[26] = 2_696
        v[28], v[29], v[30], v[31] = reading.cliff_signals
        v[35] = int(self.mode)
        v[36] = self._song
        v[38] = len(self._stream) if self._streaming else 0
        v[39], v[40], v[41], v[42] = self._requested
        v[43] = encoder_reading(state.left_counts)
        v[44] = encoder_reading(state.right_counts)
        v[45] = int(reading.light_bumper)
        v[46], v[47], v[48], v[49], v[50], v[51] = reading.light_signals
        v[54] = int(math.copysign(60 + abs(self._wheels.left_mm_s) // 3, self._wheels.left_mm_s))
        v[55] = int(math.copysign(60 + abs(self._wheels.right_mm_s) // 3, self._wheels.right_mm_s))
        if not moving:
            v[54] = v[55] = 0
        v[58] = 1 if state.ground_mm > 0.5 else 0  # stasis: really progressing forward
        for fault in self.scenario.faults:
            if fault.kind is FaultKind.SENSOR_ZERO and fault.active(self.time_s):
                for pid in fault.packets:
                    v[pid] = 0
        return v


def build_device(
    world: Map,
    start: str,
    scenario: Scenario = DEFAULT_SCENARIO,
    odometry: OdometryParams | None = None,
    layout: StripeLayout = DEFAULT_STRIPES,
) -> VirtualRoomba:
    """A powered-on virtual Roomba on ``world``'s tape, placed by a ``--start`` spec.

    Args:
        odometry: the robot profile's wheels (default: the packaged Roomba 521's).
        layout: how the map's tape marks are laid (the profile's ``marks``).
    Raises:
        UsageError: ``start`` names nothing on the map.
    """
    floor = Floor.from_map(world, scenario.obstacles, scenario.floor, odometry, layout)
    return VirtualRoomba(floor, start_pose(world, start), scenario)


def default_start(world: Map) -> str:
    """The start used without ``--start``: the first path leaving the first crossroad."""
    for name in sorted(world.crossroads):
        departing = world.departing(name)
        if departing:
            return departing[0].name
    raise UsageError(f"map {world.name!r} has no paths to start on")


# -- in the same process, in lock step --------------------------------------------------


class VirtualPort:
    """A serial-port stand-in wired to a :class:`VirtualRoomba`, in lock step.

    ``write`` hands bytes to the device at once; ``read`` returns what the device has
    sent, and when nothing is pending it first runs one tick (15 ms of simulated time
    pass per empty read, as a real robot keeps time while a client waits). After a
    close_port fault, reads and writes raise ``OSError(EIO)`` like a vanished tty.
    """

    def __init__(self, device: VirtualRoomba) -> None:
        self.device = device
        self._out = bytearray()
        self.is_open = True
        self.timeout: float | None = 0.0

    def _check(self) -> None:
        if self.device.closed or not self.is_open:
            raise OSError(errno.EIO, "the virtual port is closed")

    def write(self, data: bytes) -> int:
        self._check()
        self._out += self.device.receive(bytes(data))
        return len(data)

    def read(self, size: int = 1) -> bytes:
        self._check()
        if not self._out:
            self._out += self.device.tick()
            self._check()
        chunk = bytes(self._out[:size])
        del self._out[:size]
        return chunk

    @property
    def in_waiting(self) -> int:
        return len(self._out)

    def reset_input_buffer(self) -> None:
        self._out.clear()

    def flush(self) -> None:
        return None

    def close(self) -> None:
        self.is_open = False


# -- over a pty or TCP, paced by the wall clock -----------------------------------------


class Endpoint(Protocol):
    """Where a served device's bytes go: a pty master or a TCP connection."""

    url: str
    """What a client passes to ``serial.serial_for_url``."""

    def fileno(self) -> int:
        """The descriptor to wait on for client bytes (or a new client)."""
        ...

    def receive(self) -> bytes:
        """Bytes from the client, after ``fileno`` became readable."""
        ...

    def send(self, data: bytes) -> None:
        """Bytes to the client; dropped (as by a UART) when nobody reads them."""
        ...

    def backlog(self) -> int:
        """Bytes sent but not yet read by the client (0 when unknown)."""
        ...

    def close(self) -> None: ...


class PtyEndpoint:
    """A pseudo-terminal: the device holds the master; clients open :attr:`url`.

    The device also keeps the slave open, so a client may close and reopen the port
    (as a real serial port) without the pty vanishing, and so that it can see how much
    the client has not read yet. The slave is put in raw mode: 19 is XOFF and 3 is
    Ctrl-C to a terminal's line discipline, and both occur in OI frames.
    """

    def __init__(self) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        flags = fcntl.fcntl(self._master, fcntl.F_GETFL)
        fcntl.fcntl(self._master, fcntl.F_SETFL, flags | os.O_NONBLOCK)
        self.url = os.ttyname(self._slave)
        self.dropped_bytes = 0

    def fileno(self) -> int:
        return self._master

    def receive(self) -> bytes:
        try:
            return os.read(self._master, 4096)
        except (BlockingIOError, InterruptedError):
            return b""

    def send(self, data: bytes) -> None:
        try:
            sent = os.write(self._master, data)
        except BlockingIOError:
            sent = 0
        self.dropped_bytes += len(data) - sent

    def backlog(self) -> int:
        raw = fcntl.ioctl(self._slave, termios.FIONREAD, b"\0\0\0\0")
        count: int = struct.unpack("i", raw)[0]
        return count

    def close(self) -> None:
        for fd in (self._master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)


class TcpEndpoint:
    """A TCP server for one client at a time (``socket://host:port`` in pyserial).

    A client that leaves is replaced by the next one to connect; the robot keeps its
    state, as a real one does when its cable is re-plugged. No flow control is known
    over TCP, so :meth:`backlog` is 0.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 0) -> None:
        self._server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._server.bind((host, port))
        except OSError as exc:
            self._server.close()
            raise UsageError(
                f"cannot listen on {host}:{port}: {exc.strerror or exc}",
                hint="pick another port, or 0 for any free one",
            ) from exc
        self._server.listen(1)
        self._client: socket.socket | None = None
        bound_host, bound_port = self._server.getsockname()[:2]
        self.url = f"socket://{bound_host}:{bound_port}"
        self.dropped_bytes = 0

    def fileno(self) -> int:
        return (self._client or self._server).fileno()

    def receive(self) -> bytes:
        if self._client is None:
            self._client, _ = self._server.accept()
            self._client.setblocking(False)
            self._client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            return b""
        try:
            data = self._client.recv(4096)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:
            data = b""
        if not data:  # the client left
            self._client.close()
            self._client = None
        return data

    def send(self, data: bytes) -> None:
        if self._client is None:
            self.dropped_bytes += len(data)
            return
        try:
            sent = self._client.send(data)
        except BlockingIOError:
            sent = 0
        except OSError:
            sent = 0
        self.dropped_bytes += len(data) - sent

    def backlog(self) -> int:
        return 0

    def close(self) -> None:
        if self._client is not None:
            self._client.close()
        self._server.close()


@dataclass(frozen=True, slots=True)
class ServeSummary:
    """How a served run went."""

    simulated_s: float
    wall_s: float
    frames_sent: int
    port_closed: bool
    """True when a close_port fault ended the run."""

    @property
    def speed(self) -> float:
        return self.simulated_s / self.wall_s if self.wall_s > 0 else math.inf


def serve(
    device: VirtualRoomba,
    endpoint: Endpoint,
    *,
    speed: float = 1.0,
    stop: threading.Event | None = None,
    clock: Callable[[], float] = time.monotonic,
    ready: Callable[[str], None] | None = None,
) -> ServeSummary:
    """Run ``device`` on ``endpoint`` until ``stop`` is set or the port closes by a fault.

    Simulated time advances one tick per 15 ms / ``speed`` of ``clock``, from the
    client's first Start on (sim: an OI that is Off has nothing to simulate, so a
    scenario's times do not depend on how long a client takes to open the port). Faster than
    real time, the device also waits while the client is more than
    :data:`BACKLOG_FRAMES` frames behind in reading (where the endpoint can tell), so a
    slow client meets a slower robot rather than a runaway one; if the device itself
    cannot keep up, it runs at most :data:`MAX_BURST_TICKS` ticks at once and then lets
    simulated time fall behind. Waiting is ``select`` on the port with a timeout until
    the next tick: client bytes are handled as soon as they arrive.

    Faster than real time, while its wheels turn, the device does not simulate a frame
    until the client has answered the frames before it, one command a frame (what a
    closed loop sends), waiting up to :data:`ANSWER_WAIT_S` at a time (sim: a real
    robot's 15 ms leave a Pi ample time to answer; at 50x a loaded machine may not
    answer within one 0.3 ms tick, and a robot that drives on without its commands
    overshoots the tape). A stopped robot never waits. After :data:`ANSWER_PATIENCE`
    waits in a row without a command it stops waiting until the next command, so a
    client that sets the wheels once and only reads costs those waits once.

    ``ready`` is called with the endpoint's URL once ``speed`` is accepted, before
    the first tick. The endpoint is closed on return (also on KeyboardInterrupt and
    when ``speed`` is refused).

    Raises:
        UsageError: ``speed`` is not above 0 and below :data:`MAX_SPEED`.
    """
    try:
        _check_speed(speed)
    except UsageError:
        endpoint.close()
        raise
    if ready is not None:
        ready(endpoint.url)
    tick_wall_s = PERIOD_S / speed
    start = clock()
    origin = start  # wall time of tick 0; moved forward when the device waits
    done = 0
    answers = _Answers(device)
    stopped = WheelCommand()
    try:
        while not device.closed and not (stop is not None and stop.is_set()):
            now = clock()
            due = math.floor((now - origin) / tick_wall_s) - done
            if due > 0:
                frame_bytes = oi.frame_length(device.stream_ids) if device.stream_ids else 0
                if speed > 1 and frame_bytes and endpoint.backlog() > BACKLOG_FRAMES * frame_bytes:
                    due = 0
                if device.mode is OIMode.OFF:
                    due = 0  # nothing to simulate before Start: scenario times count from it
                if due > MAX_BURST_TICKS or due == 0:
                    origin = now - done * tick_wall_s  # let simulated time fall behind
                    due = min(due, MAX_BURST_TICKS)
                throttle = speed > 1 and frame_bytes > 0
                for i in range(due):
                    if i:
                        # Catching up: the client's commands come first, and a client
                        # that falls behind in reading holds the device back (a closed
                        # loop must not see its commands applied many ticks late).
                        _handle_client(device, endpoint, 0.0)
                        if throttle and endpoint.backlog() > BACKLOG_FRAMES * frame_bytes:
                            origin = clock() - done * tick_wall_s
                            break
                    if throttle and device.wheels != stopped:
                        # No new origin: the ticks due stay due (a burst, each one
                        # waiting for its answer, catches up, as far as it may).
                        answers.await_all(endpoint)
                    out = device.tick()
                    done += 1
                    if out:
                        endpoint.send(out)
                        answers.frame_sent()
                    if device.closed:
                        break
                if device.closed:
                    break
            wait = origin + (done + 1) * tick_wall_s - clock()
            _handle_client(device, endpoint, max(0.0, wait))
        # Told to stop: what the client wrote before it let go (its goodbye: wheels
        # stop, Start -> Passive) still reaches the device, as it would a robot's UART.
        for _ in range(DRAIN_READS):
            if device.closed or not _handle_client(device, endpoint, 0.0):
                break
    finally:
        endpoint.close()
    return ServeSummary(device.time_s, clock() - start, device.frames_sent, device.closed)


class _Answers:
    """Which stream frames the client has answered: one command a frame, as a closed
    loop sends its wheel speeds after each (sim pacing faster than real time)."""

    def __init__(self, device: VirtualRoomba) -> None:
        self._device = device
        self._heard = device.commands_received
        self.owed = 0
        """Frames sent that no command has answered yet (at most MAX_OWED)."""
        self.patience = 0
        """Waits still granted; none before the client's first command."""

    def frame_sent(self) -> None:
        self._update()
        self.owed = min(self.owed + 1, MAX_OWED)

    def await_all(self, endpoint: Endpoint) -> None:
        """Wait until every frame sent is answered, or the patience runs out."""
        self._update()
        while self.owed and self.patience:
            before = self._heard
            _handle_client(self._device, endpoint, ANSWER_WAIT_S)
            self._update()
            if self._heard == before:  # no command within the wait
                self.patience -= 1

    def _update(self) -> None:
        new = self._device.commands_received - self._heard
        if new:
            self._heard += new
            self.owed = max(0, self.owed - new)
            self.patience = ANSWER_PATIENCE


def _handle_client(device: VirtualRoomba, endpoint: Endpoint, wait_s: float) -> bool:
    """Wait up to ``wait_s`` for client bytes; hand them to the device, send its reply.

    Returns whether any bytes came.
    """
    readable, _, _ = select.select([endpoint.fileno()], [], [], wait_s)
    if not readable:
        return False
    data = endpoint.receive()
    if not data:
        return False
    reply = device.receive(data)
    if reply:
        endpoint.send(reply)
    return True


class RunningRoomba:
    """A virtual Roomba served from a background thread; a context manager.

    ``url`` is what a client opens; ``device`` is the live device (read its ``state``
    for ground truth). :meth:`stop` ends the thread and closes the port.
    """

    def __init__(self, device: VirtualRoomba, endpoint: Endpoint, speed: float) -> None:
        self.device = device
        self.url = endpoint.url
        self._stop = threading.Event()
        self.summary: ServeSummary | None = None
        self.error: BaseException | None = None

        def run() -> None:
            try:
                self.summary = serve(device, endpoint, speed=speed, stop=self._stop)
            except BaseException as exc:  # handed to the owner in stop()
                self.error = exc

        self._thread = threading.Thread(target=run, name="virtual-roomba", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> ServeSummary | None:
        """Stop serving; returns the summary (None if the thread did not end in time)."""
        self._stop.set()
        self._thread.join(timeout_s)
        if self.error is not None:
            raise self.error
        return self.summary

    def __enter__(self) -> RunningRoomba:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()


def _check_speed(speed: float) -> None:
    # The one check of a served time scale, whichever command asked for it.
    if not 0 < speed < MAX_SPEED:  # also refuses NaN
        raise UsageError(
            f"speed {speed:g}: simulated time per wall time must be above 0 and "
            f"below {MAX_SPEED:g}",
            hint="--speed 20 runs twenty times faster than real time",
        )


def start_in_thread(
    device: VirtualRoomba, *, speed: float = 1.0, transport: str = "pty", port: int = 0
) -> RunningRoomba:
    """Serve ``device`` from a background thread on a new pty (or ``transport="tcp"``).

    Raises:
        UsageError: ``speed`` is not above 0 and below :data:`MAX_SPEED` (before any
            thread or port exists).
    """
    _check_speed(speed)
    endpoint: Endpoint = PtyEndpoint() if transport == "pty" else TcpEndpoint("127.0.0.1", port)
    return RunningRoomba(device, endpoint, speed)

"""The virtual Roomba: the device side of the Open Interface on a simulated floor.

- :class:`VirtualRoomba` is the device: bytes from a client in (:meth:`~VirtualRoomba.receive`
  returns the replies), one 15 ms sensor period at a time (:meth:`~VirtualRoomba.tick`
  returns the stream frame, if any). It has modes Off, Passive, Safe and Full with Safe's
  reflexes, Drive, Drive Direct, Drive PWM, Sensors, Query List, Stream and
  Pause/Resume, and the scenario's faults. No I/O and no clock: simulated time is the
  number of ticks times 15 ms, and every random draw comes from the scenario's seed.
- :class:`VirtualPort` wires a device to a serial-port-like object in the same process,
  in lock step (a read that finds nothing pending runs one tick): instant,
  deterministic, for tests and fast dry runs of the real driver.

Serving a device on a pty or TCP, paced by the wall clock, is :mod:`roomba_dsl.sim.serve`.
Behaviour follows the OI facts in docs/oi.md; choices where the spec is silent are
marked "sim:".
"""

from __future__ import annotations

import errno
import math
from dataclasses import replace

import numpy as np

from roomba_dsl.errors import UsageError
from roomba_dsl.localize.odometry import encoder_reading
from roomba_dsl.localize.profile import OdometryParams
from roomba_dsl.map.model import DEFAULT_STRIPES, Map, StripeLayout
from roomba_dsl.robot import oi
from roomba_dsl.robot.oi import OIMode, Opcode
from roomba_dsl.sim.floor import Floor, FloorPose, FloorState, Reading, WheelCommand, start_pose
from roomba_dsl.sim.scenario import DEFAULT_SCENARIO, MAX_SEED, Fault, FaultKind, Scenario

PERIOD_S = oi.STREAM_PERIOD_S
GARBAGE_BYTES = 40
"""A garbage fault sends this many random bytes a tick (a stream frame's worth)."""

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

    def __init__(
        self, floor: Floor, start: FloorPose, scenario: Scenario = DEFAULT_SCENARIO
    ) -> None:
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
    the_map: Map,
    start: str,
    scenario: Scenario = DEFAULT_SCENARIO,
    odometry: OdometryParams | None = None,
    layout: StripeLayout = DEFAULT_STRIPES,
) -> VirtualRoomba:
    """A powered-on virtual Roomba on ``the_map``'s tape, placed by a ``--start`` spec.

    Args:
        odometry: the robot profile's wheels (default: the packaged Roomba 521's).
        layout: how the map's tape marks are laid (the profile's ``marks``).
    Raises:
        UsageError: ``start`` names nothing on the map.
    """
    floor = Floor.from_map(the_map, scenario.obstacles, scenario.floor, odometry, layout)
    return VirtualRoomba(floor, start_pose(the_map, start), scenario)


def default_start(the_map: Map) -> str:
    """The start used without ``--start``: the first path leaving the first crossroad."""
    for name in sorted(the_map.crossroads):
        departing = the_map.departing(name)
        if departing:
            return departing[0].name
    raise UsageError(f"map {the_map.name!r} has no paths to start on")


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

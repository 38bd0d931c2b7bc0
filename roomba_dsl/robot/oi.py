"""The iRobot Open Interface as pure values: commands to bytes, bytes to sensor frames.

Stage: the byte level under the link and the virtual Roomba. Input: command values or
received bytes; output: bytes to send or decoded values. No port, no clock, no I/O.
The facts are iRobot's Roomba 500 OI specification ("R500") and the Create 2 OI
specification ("C2"), summed up in docs/oi.md; where they differ, the choice is noted.

- :class:`Opcode` / :class:`OIMode` / :class:`BumpsWheelDrops` / :class:`LightBumper`:
  the closed sets of the protocol.
- :data:`PACKETS` (ids 7..58) and :data:`GROUPS` (0..6, 100, 101, 106, 107): sizes and
  signedness of every sensor packet; everything 16-bit is big-endian ("high byte first").
- Command values (:class:`Drive`, :class:`DriveDirect`, :class:`Stream` ...) with
  :func:`encode`, and :class:`CommandParser` (the device side) decoding them back.
- :class:`StreamParser`: chunks of any size in, validated :class:`Frame` values out.
- :func:`decode_reply`: the reply to Sensors / Query List (data bytes only).
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import IntEnum, IntFlag
from functools import lru_cache
from types import MappingProxyType

from roomba_dsl.errors import ProtocolError

BAUD_RATE = 115200
"""The Roomba 500 OI's default rate (8N1, no flow control)."""
STREAM_HEADER = 19
"""First byte of every stream frame."""
STREAM_PERIOD_S = 0.015
"""The OI sends a stream frame, and refreshes its sensors, every 15 ms."""
MAX_FRAME_BYTES = 172
"""About what 115200 baud carries in one 15 ms period; longer frames corrupt the stream."""
MAX_FRAME_N = 255
"""A stream frame's ``n`` (the bytes between it and the checksum) is a single byte."""
MAX_SPEED_MM_S = 500
"""Top wheel speed (and Drive velocity) magnitude."""
MAX_RADIUS_MM = 2000
"""Largest Drive radius that is not a special value."""
STRAIGHT_RADIUS = -32768
"""Drive radius meaning "straight" (0x8000); 0x7FFF (32767) means the same."""
SPIN_CW_RADIUS = -1
"""Drive radius meaning "spin in place clockwise"."""
SPIN_CCW_RADIUS = 1
"""Drive radius meaning "spin in place counter-clockwise"."""


class Opcode(IntEnum):
    """OI command opcodes (R500; ``STOP`` is C2 only)."""

    START = 128
    """Start the OI; any mode -> Passive. Must come first."""
    BAUD = 129
    """Set the baud rate (1 data byte, a code 0..11)."""
    CONTROL = 130
    """Old name of Safe: -> Safe."""
    SAFE = 131
    """-> Safe mode: full control with cliff, wheel-drop and charger reflexes."""
    FULL = 132
    """-> Full mode: full control, no safety reflexes."""
    POWER = 133
    """Power down -> Passive."""
    SPOT = 134
    """Spot cleaning -> Passive."""
    CLEAN = 135
    """Cleaning -> Passive."""
    MAX = 136
    """Max cleaning -> Passive."""
    DRIVE = 137
    """Drive with velocity and radius (4 data bytes)."""
    MOTORS = 138
    """Cleaning motors on/off (1 data byte)."""
    LEDS = 139
    """LED bits, power colour, power intensity (3 data bytes)."""
    SONG = 140
    """Define a song (2N + 2 data bytes)."""
    PLAY = 141
    """Play a song (1 data byte)."""
    SENSORS = 142
    """Request one packet (1 data byte); the reply is its data bytes."""
    SEEK_DOCK = 143
    """Seek the dock -> Passive."""
    PWM_MOTORS = 144
    """Cleaning motor duty cycles (3 data bytes)."""
    DRIVE_DIRECT = 145
    """Wheel speeds, **right** then **left** (4 data bytes)."""
    DRIVE_PWM = 146
    """Wheel PWM, right then left (4 data bytes)."""
    STREAM = 148
    """Start a stream of frames every 15 ms (N + 1 data bytes)."""
    QUERY_LIST = 149
    """Request several packets (N + 1 data bytes)."""
    PAUSE_RESUME = 150
    """Pause (0) or resume (1) the stream (1 data byte)."""
    SCHEDULING_LEDS = 162
    """Scheduling LEDs (2 data bytes)."""
    DIGIT_LEDS_RAW = 163
    """Digit LEDs, raw segments (4 data bytes)."""
    DIGIT_LEDS_ASCII = 164
    """Digit LEDs, ASCII (4 data bytes)."""
    BUTTONS = 165
    """Push buttons (1 data byte)."""
    SCHEDULE = 167
    """Cleaning schedule (15 data bytes)."""
    SET_DAY_TIME = 168
    """Clock (3 data bytes)."""
    STOP = 173
    """C2 only: OI off, streams stop."""


# Fixed data-byte counts; Song, Stream and Query List have a count byte instead.
_DATA_BYTES: Mapping[Opcode, int] = MappingProxyType(
    {
        Opcode.BAUD: 1,
        Opcode.DRIVE: 4,
        Opcode.MOTORS: 1,
        Opcode.LEDS: 3,
        Opcode.PLAY: 1,
        Opcode.SENSORS: 1,
        Opcode.PWM_MOTORS: 3,
        Opcode.DRIVE_DIRECT: 4,
        Opcode.DRIVE_PWM: 4,
        Opcode.PAUSE_RESUME: 1,
        Opcode.SCHEDULING_LEDS: 2,
        Opcode.DIGIT_LEDS_RAW: 4,
        Opcode.DIGIT_LEDS_ASCII: 4,
        Opcode.BUTTONS: 1,
        Opcode.SCHEDULE: 15,
        Opcode.SET_DAY_TIME: 3,
    }
)
_SIMPLE_OPCODES = frozenset(
    {
        Opcode.START,
        Opcode.CONTROL,
        Opcode.SAFE,
        Opcode.FULL,
        Opcode.POWER,
        Opcode.SPOT,
        Opcode.CLEAN,
        Opcode.MAX,
        Opcode.SEEK_DOCK,
        Opcode.STOP,
    }
)
_OPCODES = frozenset(int(op) for op in Opcode)


class OIMode(IntEnum):
    """The OI mode (packet 35)."""

    OFF = 0
    """After power-on, before Start: only Start is accepted."""
    PASSIVE = 1
    """Sensors readable, actuators ignored; sleeps after 5 minutes idle."""
    SAFE = 2
    """Full control; a cliff, a wheel drop or the charger stops it and drops to Passive."""
    FULL = 3
    """Full control, no safety reflexes."""


class BumpsWheelDrops(IntFlag):
    """Packet 7."""

    BUMP_RIGHT = 1
    """The bumper is pressed on the right."""
    BUMP_LEFT = 2
    """The bumper is pressed on the left."""
    WHEEL_DROP_RIGHT = 4
    """The right wheel hangs down (the robot is lifted or over an edge)."""
    WHEEL_DROP_LEFT = 8
    """The left wheel hangs down."""


class LightBumper(IntFlag):
    """Packet 45: which of the six front IR sensors see something."""

    LEFT = 1
    """Left sensor."""
    FRONT_LEFT = 2
    """Front-left sensor."""
    CENTER_LEFT = 4
    """Centre-left sensor."""
    CENTER_RIGHT = 8
    """Centre-right sensor."""
    FRONT_RIGHT = 16
    """Front-right sensor."""
    RIGHT = 32
    """Right sensor."""


# -- the packet table ----------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class PacketSpec:
    """One sensor packet: its id, name, data size and signedness."""

    id: int
    name: str
    size: int
    signed: bool

    @property
    def struct_code(self) -> str:
        """The big-endian :mod:`struct` code of its value."""
        return {(1, False): "B", (1, True): "b", (2, False): "H", (2, True): "h"}[
            (self.size, self.signed)
        ]

    @property
    def low(self) -> int:
        return -(1 << (8 * self.size - 1)) if self.signed else 0

    @property
    def high(self) -> int:
        return (1 << (8 * self.size - 1)) - 1 if self.signed else (1 << (8 * self.size)) - 1


def _spec(pid: int, name: str, size: int = 1, signed: bool = False) -> PacketSpec:
    return PacketSpec(pid, name, size, signed)


PACKETS: Mapping[int, PacketSpec] = MappingProxyType(
    {
        p.id: p
        for p in (
            _spec(7, "bumps_wheel_drops"),
            _spec(8, "wall"),
            _spec(9, "cliff_left"),
            _spec(10, "cliff_front_left"),
            _spec(11, "cliff_front_right"),
            _spec(12, "cliff_right"),
            _spec(13, "virtual_wall"),
            _spec(14, "wheel_overcurrents"),
            _spec(15, "dirt_detect"),
            _spec(16, "unused_16"),
            _spec(17, "ir_opcode"),
            _spec(18, "buttons"),
            _spec(19, "distance_mm", 2, True),
            _spec(20, "angle_deg", 2, True),
            _spec(21, "charging_state"),
            _spec(22, "voltage_mv", 2),
            _spec(23, "current_ma", 2, True),
            _spec(24, "temperature_c", 1, True),  # OI spec: the one signed 1-byte packet
            _spec(25, "battery_charge_mah", 2),
            _spec(26, "battery_capacity_mah", 2),
            _spec(27, "wall_signal", 2),
            _spec(28, "cliff_left_signal", 2),
            _spec(29, "cliff_front_left_signal", 2),
            _spec(30, "cliff_front_right_signal", 2),
            _spec(31, "cliff_right_signal", 2),
            _spec(32, "unused_32"),
            _spec(33, "unused_33", 2),
            _spec(34, "charging_sources"),
            _spec(35, "oi_mode"),
            _spec(36, "song_number"),
            _spec(37, "song_playing"),
            _spec(38, "stream_packets"),
            _spec(39, "requested_velocity_mm_s", 2, True),
            _spec(40, "requested_radius_mm", 2, True),
            _spec(41, "requested_right_velocity_mm_s", 2, True),
            _spec(42, "requested_left_velocity_mm_s", 2, True),
            # R500 calls the encoders unsigned, C2 signed; both wrap at 16 bits. The
            # 521 is a 500-series robot, so unsigned; odometry.count_delta() unwraps them.
            _spec(43, "left_encoder_counts", 2),
            _spec(44, "right_encoder_counts", 2),
            _spec(45, "light_bumper"),
            _spec(46, "light_bump_left_signal", 2),
            _spec(47, "light_bump_front_left_signal", 2),
            _spec(48, "light_bump_center_left_signal", 2),
            _spec(49, "light_bump_center_right_signal", 2),
            _spec(50, "light_bump_front_right_signal", 2),
            _spec(51, "light_bump_right_signal", 2),
            _spec(52, "ir_opcode_left"),
            _spec(53, "ir_opcode_right"),
            _spec(54, "left_motor_current_ma", 2, True),
            _spec(55, "right_motor_current_ma", 2, True),
            _spec(56, "main_brush_current_ma", 2, True),
            _spec(57, "side_brush_current_ma", 2, True),
            _spec(58, "stasis"),
        )
    }
)

GROUPS: Mapping[int, tuple[int, ...]] = MappingProxyType(
    {
        0: tuple(range(7, 27)),
        1: tuple(range(7, 17)),
        2: tuple(range(17, 21)),
        3: tuple(range(21, 27)),
        4: tuple(range(27, 35)),
        5: tuple(range(35, 43)),
        6: tuple(range(7, 43)),
        100: tuple(range(7, 59)),
        101: tuple(range(43, 59)),
        106: tuple(range(46, 52)),
        107: tuple(range(54, 59)),
    }
)
"""Group packets: their members, whose data follow each other in id order."""

CLIFF_SIGNALS = (28, 29, 30, 31)
"""Left, front left, front right, right cliff signals: the four bottom IR sensors."""
LIGHT_BUMP_SIGNALS = (46, 47, 48, 49, 50, 51)
"""Left ... right light bump signals: the six front IR sensors."""
ENCODERS = (43, 44)
"""Left, right encoder counts."""
PACKET_NAMES: Mapping[str, int] = MappingProxyType({p.name: p.id for p in PACKETS.values()})


def is_packet_id(packet_id: int) -> bool:
    """True for a sensor packet or group id the OI knows."""
    return packet_id in PACKETS or packet_id in GROUPS


def members(packet_id: int) -> tuple[int, ...]:
    """The single packets whose data a packet id carries (itself, or a group's members).

    Raises:
        ValueError: ``packet_id`` is not a packet or group id.
    """
    if packet_id in PACKETS:
        return (packet_id,)
    if packet_id in GROUPS:
        return GROUPS[packet_id]
    raise ValueError(_unknown_id(packet_id))


def data_size(packet_id: int) -> int:
    """Data bytes of one packet or group (26 for group 0, 2 for packet 29 ...)."""
    return sum(PACKETS[m].size for m in members(packet_id))


def _unknown_id(packet_id: int) -> str:
    return (
        f"unknown sensor packet id {packet_id} "
        "(the OI has 7..58 and the groups 0..6, 100, 101, 106, 107)"
    )


def clamp_speed(speed_mm_s: float) -> int:
    """A wheel speed rounded to whole mm/s and limited to +-500, as the OI takes it."""
    return max(-MAX_SPEED_MM_S, min(MAX_SPEED_MM_S, round(speed_mm_s)))


# -- commands -------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Simple:
    """A command without data bytes: Start, Safe, Full, Power, the cleaning ones, Stop."""

    opcode: Opcode


@dataclass(frozen=True, slots=True)
class Baud:
    """Change the baud rate; ``code`` 0..11 (11 = 115200)."""

    code: int


@dataclass(frozen=True, slots=True)
class Drive:
    """Drive at ``velocity_mm_s`` along a circle of ``radius_mm`` (positive turns left).

    Radius specials: :data:`STRAIGHT_RADIUS` (0x8000) or 32767 (0x7FFF) straight,
    -1 spin clockwise, +1 spin counter-clockwise. A "straight" written as a big radius
    gets clamped to 2000 mm by the robot, a wide arc: use :meth:`straight`.
    """

    velocity_mm_s: int
    radius_mm: int

    @classmethod
    def straight(cls, velocity_mm_s: int) -> Drive:
        return cls(velocity_mm_s, STRAIGHT_RADIUS)

    @property
    def is_straight(self) -> bool:
        return self.radius_mm in (STRAIGHT_RADIUS, 32767)


@dataclass(frozen=True, slots=True)
class DriveDirect:
    """Each wheel's speed; on the wire the **right** wheel comes first."""

    left_mm_s: int
    right_mm_s: int


@dataclass(frozen=True, slots=True)
class DrivePwm:
    """Each wheel's PWM duty -255..255; on the wire the right wheel comes first."""

    left_pwm: int
    right_pwm: int


@dataclass(frozen=True, slots=True)
class Motors:
    """Cleaning motor bits."""

    bits: int


@dataclass(frozen=True, slots=True)
class Leds:
    """LED bits, power LED colour (0 green .. 255 red) and intensity."""

    bits: int
    power_color: int
    power_intensity: int


@dataclass(frozen=True, slots=True)
class Song:
    """Define song ``number`` as (note 31..127, duration in 1/64 s) pairs (1..16 notes)."""

    number: int
    notes: tuple[tuple[int, int], ...]


@dataclass(frozen=True, slots=True)
class Play:
    """Play a defined song (Safe or Full only)."""

    number: int


@dataclass(frozen=True, slots=True)
class Sensors:
    """Ask for one packet or group; the reply is its data bytes only."""

    packet_id: int


@dataclass(frozen=True, slots=True)
class QueryList:
    """Ask for several packets; the reply is their data bytes in request order."""

    packet_ids: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class Stream:
    """Stream these packets every 15 ms until paused (an empty list stops the stream)."""

    packet_ids: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class PauseResume:
    """Pause (False) or resume (True) the stream; the packet list is kept."""

    resume: bool


@dataclass(frozen=True, slots=True)
class Other:
    """A command this toolchain does not interpret (schedule, digit LEDs ...)."""

    opcode: Opcode
    data: bytes


Command = (
    Simple
    | Baud
    | Drive
    | DriveDirect
    | DrivePwm
    | Motors
    | Leds
    | Song
    | Play
    | Sensors
    | QueryList
    | Stream
    | PauseResume
    | Other
)

START = Simple(Opcode.START)
SAFE = Simple(Opcode.SAFE)
FULL = Simple(Opcode.FULL)
STOP_WHEELS = DriveDirect(0, 0)

_MODE_COMMANDS: Mapping[OIMode, Simple] = MappingProxyType(
    {OIMode.PASSIVE: START, OIMode.SAFE: SAFE, OIMode.FULL: FULL}
)


def mode_command(mode: OIMode) -> Simple:
    """The command that puts a started OI into ``mode`` (Start for Passive).

    Raises:
        ValueError: for Off, which no command reaches on a 500-series robot.
    """
    if mode not in _MODE_COMMANDS:
        raise ValueError("no OI command puts the robot in Off mode")
    return _MODE_COMMANDS[mode]


def _check(name: str, value: int, low: int, high: int) -> None:
    if not low <= value <= high:
        raise ValueError(f"{name} must be in {low}..{high}, not {value}")


def _check_ids(name: str, ids: Sequence[int], allow_empty: bool) -> None:
    if not ids and not allow_empty:
        raise ValueError(f"{name} needs at least one packet id")
    if len(ids) > 255:
        raise ValueError(f"{name} takes at most 255 packet ids, not {len(ids)}")
    for pid in ids:
        if not is_packet_id(pid):
            raise ValueError(_unknown_id(pid))


def encode(command: Command) -> bytes:
    """The bytes that send ``command``.

    Raises:
        ValueError: a value is outside the range the OI accepts (a speed above
            500 mm/s, an unknown packet id ...); nothing is clamped silently.
    """
    match command:
        case Simple(opcode):
            if opcode not in _SIMPLE_OPCODES:
                raise ValueError(f"{opcode.name} takes data bytes; use its own command class")
            return bytes((opcode,))
        case Baud(code):
            _check("baud code", code, 0, 11)
            return bytes((Opcode.BAUD, code))
        case Drive(velocity, radius):
            _check("velocity_mm_s", velocity, -MAX_SPEED_MM_S, MAX_SPEED_MM_S)
            if radius not in (STRAIGHT_RADIUS, 32767):
                _check("radius_mm", radius, -MAX_RADIUS_MM, MAX_RADIUS_MM)
            return struct.pack(">Bhh", Opcode.DRIVE, velocity, radius)
        case DriveDirect(left, right):
            _check("left_mm_s", left, -MAX_SPEED_MM_S, MAX_SPEED_MM_S)
            _check("right_mm_s", right, -MAX_SPEED_MM_S, MAX_SPEED_MM_S)
            # OI spec: right wheel first.
            return struct.pack(">Bhh", Opcode.DRIVE_DIRECT, right, left)
        case DrivePwm(left, right):
            _check("left_pwm", left, -255, 255)
            _check("right_pwm", right, -255, 255)
            return struct.pack(">Bhh", Opcode.DRIVE_PWM, right, left)
        case Motors(bits):
            _check("motor bits", bits, 0, 255)
            return bytes((Opcode.MOTORS, bits))
        case Leds(bits, color, intensity):
            for name, value in (("led bits", bits), ("power colour", color)):
                _check(name, value, 0, 255)
            _check("power intensity", intensity, 0, 255)
            return bytes((Opcode.LEDS, bits, color, intensity))
        case Song(number, notes):
            _check("song number", number, 0, 15)
            _check("song length", len(notes), 1, 16)
            out = bytearray((Opcode.SONG, number, len(notes)))
            for note, duration in notes:
                _check("note", note, 31, 127)
                _check("note duration", duration, 0, 255)
                out += bytes((note, duration))
            return bytes(out)
        case Play(number):
            _check("song number", number, 0, 15)
            return bytes((Opcode.PLAY, number))
        case Sensors(packet_id):
            _check_ids("Sensors", (packet_id,), allow_empty=False)
            return bytes((Opcode.SENSORS, packet_id))
        case QueryList(ids):
            _check_ids("Query List", ids, allow_empty=False)
            return bytes((Opcode.QUERY_LIST, len(ids), *ids))
        case Stream(ids):
            _check_ids("Stream", ids, allow_empty=True)
            return bytes((Opcode.STREAM, len(ids), *ids))
        case PauseResume(resume):
            return bytes((Opcode.PAUSE_RESUME, 1 if resume else 0))
        case Other(opcode, data):
            size = _DATA_BYTES.get(opcode)
            if size is None or len(data) != size:
                raise ValueError(f"{opcode.name} takes {size} data bytes, not {len(data)}")
            return bytes((opcode, *data))
    raise TypeError(f"not an OI command: {command!r}")  # pragma: no cover - typing


def encode_all(commands: Iterable[Command]) -> bytes:
    """The bytes of several commands, in order."""
    return b"".join(encode(c) for c in commands)


class CommandParser:
    """The device side: bytes from a client in, whole commands out.

    Feed it chunks of any size; an opcode without all its data bytes waits for them,
    as the OI does. Bytes that are not an opcode where one is expected are skipped
    and counted in ``ignored`` (the robot ignores them too). Values are decoded as
    sent, not range-checked: the device decides what to do with a 600 mm/s request.
    """

    __slots__ = ("_buffer", "ignored")

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.ignored = 0

    def feed(self, chunk: bytes) -> list[Command]:
        """Append ``chunk``; return the commands it completed, in order."""
        self._buffer += chunk
        buf = self._buffer
        out: list[Command] = []
        pos = 0
        while pos < len(buf):
            op = buf[pos]
            if op not in _OPCODES:
                self.ignored += 1
                pos += 1
                continue
            size = self._needed(Opcode(op), buf, pos)
            if size is None or pos + 1 + size > len(buf):
                break
            out.append(_decode_command(Opcode(op), bytes(buf[pos + 1 : pos + 1 + size])))
            pos += 1 + size
        del buf[:pos]
        return out

    @staticmethod
    def _needed(op: Opcode, buf: bytearray, pos: int) -> int | None:
        """Data bytes ``op`` at ``pos`` takes, or None while its count byte is missing."""
        if op in _SIMPLE_OPCODES:
            return 0
        if op in _DATA_BYTES:
            return _DATA_BYTES[op]
        if pos + 1 >= len(buf):
            return None
        if op is Opcode.SONG:
            if pos + 2 >= len(buf):
                return None
            return 2 + 2 * buf[pos + 2]
        return 1 + buf[pos + 1]  # Stream, Query List: N then N ids


def _decode_command(op: Opcode, data: bytes) -> Command:
    if op in _SIMPLE_OPCODES:
        return Simple(op)
    match op:
        case Opcode.BAUD:
            return Baud(data[0])
        case Opcode.DRIVE:
            velocity, radius = struct.unpack(">hh", data)
            return Drive(velocity, radius)
        case Opcode.DRIVE_DIRECT:
            right, left = struct.unpack(">hh", data)
            return DriveDirect(left_mm_s=left, right_mm_s=right)
        case Opcode.DRIVE_PWM:
            right, left = struct.unpack(">hh", data)
            return DrivePwm(left_pwm=left, right_pwm=right)
        case Opcode.MOTORS:
            return Motors(data[0])
        case Opcode.LEDS:
            return Leds(data[0], data[1], data[2])
        case Opcode.SONG:
            notes = tuple((data[i], data[i + 1]) for i in range(2, len(data), 2))
            return Song(data[0], notes)
        case Opcode.PLAY:
            return Play(data[0])
        case Opcode.SENSORS:
            return Sensors(data[0])
        case Opcode.QUERY_LIST:
            return QueryList(tuple(data[1:]))
        case Opcode.STREAM:
            return Stream(tuple(data[1:]))
        case Opcode.PAUSE_RESUME:
            return PauseResume(data[0] != 0)
    return Other(op, data)


def decode_commands(data: bytes) -> list[Command]:
    """Every whole command in ``data`` (a trailing partial command is dropped)."""
    return CommandParser().feed(data)


# -- sensor data ----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Layout:
    """How the data bytes of a packet list decode: one struct and the ids it yields."""

    ids: tuple[int, ...]
    value_ids: tuple[int, ...]
    data: struct.Struct
    frame: struct.Struct
    frame_length: int
    id_positions: tuple[tuple[int, int], ...]
    value_slots: tuple[int, ...]


@lru_cache(maxsize=256)
def _layout(ids: tuple[int, ...]) -> _Layout:
    value_ids: list[int] = []
    data_codes: list[str] = []
    frame_codes = ["B", "B"]  # header, n
    id_positions: list[tuple[int, int]] = []
    value_slots: list[int] = []
    offset = 2
    for pid in ids:
        id_positions.append((offset, pid))
        frame_codes.append("B")
        offset += 1
        for m in members(pid):
            spec = PACKETS[m]
            value_ids.append(m)
            data_codes.append(spec.struct_code)
            value_slots.append(len(frame_codes))
            frame_codes.append(spec.struct_code)
            offset += spec.size
    frame_codes.append("B")  # checksum
    return _Layout(
        ids=ids,
        value_ids=tuple(value_ids),
        data=struct.Struct(">" + "".join(data_codes)),
        frame=struct.Struct(">" + "".join(frame_codes)),
        frame_length=offset + 1,
        id_positions=tuple(id_positions),
        value_slots=tuple(value_slots),
    )


def reply_size(packet_ids: Sequence[int]) -> int:
    """Bytes of the reply to Sensors / Query List for ``packet_ids``.

    Raises:
        ValueError: an unknown packet id.
    """
    return sum(data_size(pid) for pid in packet_ids)


def frame_length(packet_ids: Sequence[int]) -> int:
    """Bytes of one stream frame for ``packet_ids``: header, n, ids, data, checksum.

    Raises:
        ValueError: an unknown packet id.
    """
    return _layout(tuple(packet_ids)).frame_length


def decode_reply(packet_ids: Sequence[int], data: bytes) -> dict[int, int]:
    """Values of a Sensors / Query List reply, keyed by single packet id.

    Groups are expanded into their members.

    Raises:
        ValueError: an unknown packet id.
        ProtocolError: ``data`` is not exactly as long as the reply must be.
    """
    layout = _layout(tuple(packet_ids))
    if len(data) != layout.data.size:
        raise ProtocolError(
            f"a reply to packets {list(packet_ids)} has {layout.data.size} bytes, got {len(data)}"
        )
    return dict(zip(layout.value_ids, layout.data.unpack(data), strict=True))


def encode_reply(packet_ids: Sequence[int], values: Mapping[int, int]) -> bytes:
    """The data bytes of packets ``packet_ids`` (groups expanded) with ``values``.

    Raises:
        ValueError: an unknown id, a missing value or a value outside its packet's range.
    """
    layout = _layout(tuple(packet_ids))
    try:
        return layout.data.pack(*(values[m] for m in layout.value_ids))
    except KeyError as exc:
        raise ValueError(f"no value for packet {exc.args[0]}") from exc
    except struct.error as exc:
        raise ValueError(f"a packet value is out of range: {exc}") from exc


def _stream_layout(packet_ids: Sequence[int]) -> _Layout:
    layout = _layout(tuple(packet_ids))
    n = layout.frame_length - 3
    if n > MAX_FRAME_N:
        raise ValueError(
            f"a stream frame of packets {list(packet_ids)} would need n = {n}; "
            f"n is one byte, so a frame carries at most {MAX_FRAME_N} (and 115200 baud "
            f"about {MAX_FRAME_BYTES} bytes a frame in 15 ms)"
        )
    return layout


def encode_frame(packet_ids: Sequence[int], values: Mapping[int, int]) -> bytes:
    """One stream frame carrying ``values`` for ``packet_ids``, checksum included.

    Raises:
        ValueError: as :func:`encode_reply`, or the frame is longer than ``n`` can say.
    """
    layout = _stream_layout(packet_ids)
    args: list[int] = [STREAM_HEADER, layout.frame_length - 3]
    try:
        for pid in packet_ids:
            args.append(pid)
            args.extend(values[m] for m in members(pid))
        args.append(0)
        packed = layout.frame.pack(*args)
    except KeyError as exc:
        raise ValueError(f"no value for packet {exc.args[0]}") from exc
    except struct.error as exc:
        raise ValueError(f"a packet value is out of range: {exc}") from exc
    return packed[:-1] + bytes(((-sum(packed)) & 0xFF,))


def checksum_ok(frame: bytes) -> bool:
    """True when the low byte of the sum of every byte, checksum included, is 0."""
    return sum(frame) & 0xFF == 0


@dataclass(frozen=True, slots=True)
class Frame:
    """One validated stream frame: values keyed by single packet id (groups expanded).

    ``offset`` is where the frame's header byte was in the whole stream fed so far.
    """

    values: Mapping[int, int]
    offset: int = 0

    def __getitem__(self, packet_id: int) -> int:
        return self.values[packet_id]

    def __contains__(self, packet_id: object) -> bool:
        return packet_id in self.values

    @property
    def cliff_signals(self) -> tuple[int, int, int, int]:
        """Packets 28..31: left, front left, front right, right (KeyError if absent)."""
        v = self.values
        return (v[28], v[29], v[30], v[31])

    @property
    def encoders(self) -> tuple[int, int]:
        """Packets 43, 44: left and right encoder counts (KeyError if absent)."""
        return (self.values[43], self.values[44])

    @property
    def bumps(self) -> BumpsWheelDrops:
        """Packet 7 (KeyError if absent)."""
        return BumpsWheelDrops(self.values[7])

    @property
    def light_bumper(self) -> LightBumper:
        """Packet 45 (KeyError if absent)."""
        return LightBumper(self.values[45])

    @property
    def mode(self) -> OIMode:
        """Packet 35 (KeyError if absent)."""
        return OIMode(self.values[35])


@dataclass(slots=True)
class ParserStats:
    """What a :class:`StreamParser` has seen so far."""

    frames: int = 0
    skipped_bytes: int = 0
    """Bytes that were not part of a valid frame (junk, corrupt frames, commands)."""
    bad_checksums: int = 0
    """Candidate frames whose length and ids matched but whose checksum did not."""


@dataclass(slots=True)
class StreamParser:
    """Validated stream frames from a byte stream cut into chunks of any size.

    A candidate frame starts at a 19; it is accepted only if the next byte ``n``
    matches the requested list, the ids come in the requested order and the checksum
    (every byte, header included) sums to 0 mod 256. Any failure restarts the search
    one byte after the false header, so a 19 inside a payload or as a checksum never
    costs more than that frame.

    Args:
        packet_ids: the list the Stream command requested, in order.
        start_offset: the stream position of the first byte fed (for ``Frame.offset``).
    Raises:
        ValueError: (on construction) an unknown packet id, an empty list, or a frame
            longer than its ``n`` byte can say.
    """

    packet_ids: tuple[int, ...]
    start_offset: int = 0
    stats: ParserStats = field(default_factory=ParserStats)
    _buffer: bytearray = field(default_factory=bytearray, repr=False)
    _consumed: int = field(default=0, repr=False)
    _layout: _Layout = field(init=False, repr=False)

    def __post_init__(self) -> None:
        _check_ids("a stream", self.packet_ids, allow_empty=False)
        self._layout = _stream_layout(self.packet_ids)
        self._consumed = self.start_offset

    @property
    def frame_length(self) -> int:
        return self._layout.frame_length

    @property
    def pending(self) -> int:
        """Bytes held back, waiting for the rest of a possible frame."""
        return len(self._buffer)

    def feed(self, chunk: bytes) -> list[Frame]:
        """Append ``chunk``; return every frame it completed, in order."""
        buf = self._buffer
        buf += chunk
        layout = self._layout
        length = layout.frame_length
        n_byte = length - 3
        ids = layout.id_positions
        unpack = layout.frame.unpack_from
        slots = layout.value_slots
        value_ids = layout.value_ids
        stats = self.stats
        out: list[Frame] = []
        pos = 0
        end = len(buf)
        while True:
            start = buf.find(STREAM_HEADER, pos)
            if start < 0:
                stats.skipped_bytes += end - pos
                pos = end
                break
            stats.skipped_bytes += start - pos
            pos = start
            if pos + 1 < end and buf[pos + 1] != n_byte:
                stats.skipped_bytes += 1
                pos += 1
                continue
            if pos + length > end:
                break  # wait for more bytes
            if any(buf[pos + off] != pid for off, pid in ids):
                stats.skipped_bytes += 1
                pos += 1
                continue
            if sum(buf[pos : pos + length]) & 0xFF:
                stats.bad_checksums += 1
                stats.skipped_bytes += 1
                pos += 1
                continue
            fields = unpack(buf, pos)
            out.append(
                Frame(
                    dict(zip(value_ids, [fields[s] for s in slots], strict=True)),
                    self._consumed + pos,
                )
            )
            stats.frames += 1
            pos += length
        del buf[:pos]
        self._consumed += pos
        return out

    def flush(self) -> int:
        """Count the held-back bytes as skipped (end of input); returns how many."""
        left = len(self._buffer)
        self.stats.skipped_bytes += left
        self._consumed += left
        self._buffer.clear()
        return left

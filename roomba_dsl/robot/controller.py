"""The paper's line-following controller (Sec. 2, Fig. 3) as a pure step function.

Stage: the robot's reflexes, between the sensor stream and the wheels. Input: the
controller state and one validated stream frame (:class:`~roomba_dsl.robot.oi.Frame`
with packets 7, 28..31, 35, 43, 44, 45); output: the next state, the two wheel speeds
to command and the events of that frame (:func:`step`). No port, no clock, no I/O: the
clock is the stream itself, one frame every 15 ms (the profile's ``sample_period_s``),
so the same code runs in real time on a Roomba and faster than real time against the
virtual one, and a recorded stream replays exactly.

The state machine (every threshold, speed and distance from the robot profile's
``controller`` section, :class:`~roomba_dsl.localize.profile.ControllerParams`):

- **follow** (the paper's *follow line*): the two front bottom sensors (cliff signals
  29, 30) against the threshold P = 1900 (below: tape). Neither sees the line: straight
  on at ``follow_speed_mm_s``. One sees it: the wheel on that side slows by ``dv``
  (``correction_dv_mm_s``) and the other speeds up by ``dv``, which turns the robot
  toward the line. Both see it: straight on (a crossing line under the front).
- **approach**: a side bottom sensor (28 or 31) saw a line. The robot drives straight
  on for ``crossroad_approach_m`` (the side sensors are ahead of the wheel axis, so it
  then stands over the crossing), noting which side sensors saw a line meanwhile. Both
  sides: a **crossroad** (the paper's criterion; the window lets a robot that arrives a
  few degrees askew see one side a moment before the other). One side only: a
  **corner** of the tape on that side, taken like a turn (below), since the paper's
  ``dv`` steering cannot take a right angle. Detection is disabled for
  ``crossroad_holdoff_s`` and ``crossroad_holdoff_m`` after leaving a crossroad (both
  must pass), so the crossing just left is not found again.
- **at_crossroad**: stopped; the caller asks the executor for the action and passes it
  to :func:`begin_action`.
- **turn**: a spot rotation at ``turn_speed_mm_s`` (left and back counter-clockwise,
  right clockwise) that ignores the lines for the first ``turn_gate_deg`` (back: 180
  minus that; a corner: ``corner_gate_deg``), so the straight-on arm is not taken for
  the new line, and ends when the leading front sensor has seen the new line and left it
  again: the line then lies between the two front sensors. Forward is no manoeuvre:
  follow with the holdoff. No line within ``turn_limit_deg``: line lost.
- **stripes**: while following, both front sensors on tape for at most
  ``stripe_max_m`` with neither side sensor on it is a stripe of a tape mark (a crossing
  line is longer, and reaches the side sensors); the robot drives straight on over it
  as over any line under both front sensors. Stripes less than ``stripe_break_m`` of
  bare floor apart make one mark. At a crossroad the mark whose last stripe ended within
  the read window before the approach is the count read (``stripes_read``), else 0:
  the marks just behind the robot, for the other direction, are too far back.
- **search** (bounded): no front sensor saw the line for ``line_lost_m`` of travel.
  Centred, neither front sensor sees the tape, so this also happens on a long straight
  run; the search costs those a few degrees of wiggle. It spins up to ``search_deg``
  toward the side the line was last seen, then as far to the other side; a front
  sensor on the line ends it (back to follow); otherwise **line lost**: stop.
- **stopped** (the paper's *end state*, or a fault): wheels 0 for good.

In every state: a wheel drop (packet 7 bits 2, 3) stops for good (Full mode has no
reflexes of its own); a bottom sensor reading below ``sensor_fault_below`` (200) is a
sensor fault (the paper's -1) and stops for good; the OI mode (35) falling to Passive
or Off stops for good (the robot no longer obeys: in Safe mode, tape under a cliff
sensor does this). While moving, an obstacle (bumper bits 0, 1 of packet 7, or any light
bumper bit of packet 45) stops the robot; it waits until nothing has been seen for
``obstacle_clear_s``, then goes on with what it was doing.

Odometry: the step keeps the encoder counts (43, 44, across the 16-bit wrap) and the
travel and rotation they imply, which the manoeuvres measure themselves by. Poses
(paper eq. 1-5) are the odometry module's job; the caller keeps the raw counts of a
segment and integrates them once (see :mod:`roomba_dsl.robot.oirobot`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum

from roomba_dsl.localize.odometry import count_delta
from roomba_dsl.localize.profile import RobotProfile
from roomba_dsl.map.model import Action, CrossroadKind, Map
from roomba_dsl.robot.oi import BumpsWheelDrops, Frame, OIMode


class Mode(Enum):
    """The controller's state (the paper's Fig. 3, with its manoeuvres spelled out)."""

    FOLLOW = "follow"
    """Following the line with the two front sensors."""
    APPROACH = "approach"
    """A side sensor saw a line: driving on to stand over it, watching both sides."""
    AT_CROSSROAD = "at_crossroad"
    """Stopped over a crossroad, waiting for :func:`begin_action`."""
    TURN = "turn"
    """A spot rotation onto a new line (a turn action, or a corner of the tape)."""
    SEARCH = "search"
    """The bounded search for a line not seen for a while."""
    STOPPED = "stopped"
    """Stopped for good: the end state, or a fault."""


class EventKind(Enum):
    """What a frame made happen."""

    CROSSROAD = "crossroad"
    """Stopped over a crossroad (both side sensors saw the crossing line)."""
    CORNER = "corner"
    """A corner of the tape (one side sensor only): turning onto it."""
    TURN_DONE = "turn_done"
    """A turn found the new line; following it."""
    OBSTACLE = "obstacle"
    """Stopped for an obstacle (bumper or light bumper)."""
    OBSTACLE_GONE = "obstacle_gone"
    """The obstacle has not been seen for ``obstacle_clear_s``: going on."""
    SEARCH = "search"
    """No front sensor saw the line for ``line_lost_m``: searching."""
    LINE_FOUND = "line_found"
    """The search found the line; following it."""
    LINE_LOST = "line_lost"
    """The search, or a turn, found no line: stopped."""
    SENSOR_FAULT = "sensor_fault"
    """A bottom sensor read below ``sensor_fault_below`` (the paper's -1): stopped."""
    WHEEL_DROP = "wheel_drop"
    """A wheel dropped (lifted, or over an edge): stopped."""
    MODE_LOST = "mode_lost"
    """The OI fell back to Passive or Off, so it no longer obeys: stopped."""


STOPPING_EVENTS = frozenset(
    {
        EventKind.LINE_LOST,
        EventKind.SENSOR_FAULT,
        EventKind.WHEEL_DROP,
        EventKind.MODE_LOST,
    }
)
"""Events after which the controller stays in :attr:`Mode.STOPPED`."""


@dataclass(frozen=True, slots=True)
class ControllerEvent:
    """One event, with a note for a person where there is something to say."""

    kind: EventKind
    detail: str = ""


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    """The profile's controller section in the units the step works in (built once)."""

    line_threshold: int
    fault_below: int
    speed_mm_s: float
    dv_mm_s: float
    turn_speed_mm_s: float
    holdoff_frames: int
    holdoff_m: float
    approach_m: float
    turn_gate_rad: float
    back_gate_rad: float
    corner_gate_rad: float
    turn_limit_rad: float
    line_lost_m: float
    search_rad: float
    clear_frames: int
    stripe_max_m: float
    """Both front sensors on tape for at most this travel (and no side sensor): a stripe
    of a tape mark, not a crossing line."""
    stripe_break_m: float
    """Bare floor longer than this between two stripes starts a new mark."""
    read_window_m: tuple[float, float]
    """A mark is read at a crossroad when its last stripe ended this far (from .. to)
    before the side sensors met the crossing line."""
    max_stripes: int
    half_m_per_count: float
    """Half the wheel travel of one encoder count (centre travel = sum of counts x this)."""
    rad_per_count: float
    """Heading change of one count of difference between the wheels."""
    period_s: float

    @classmethod
    def from_profile(cls, profile: RobotProfile) -> ControllerConfig:
        c = profile.controller
        odo = profile.odometry
        marks = profile.marks
        period = odo.sample_period_s
        return cls(
            line_threshold=c.line_threshold,
            fault_below=c.sensor_fault_below,
            speed_mm_s=c.follow_speed_mm_s,
            dv_mm_s=c.correction_dv_mm_s,
            turn_speed_mm_s=c.turn_speed_mm_s,
            holdoff_frames=math.ceil(c.crossroad_holdoff_s / period - 1e-9),
            holdoff_m=c.crossroad_holdoff_m,
            approach_m=c.crossroad_approach_m,
            turn_gate_rad=math.radians(c.turn_gate_deg),
            back_gate_rad=math.radians(180.0 - c.turn_gate_deg),
            corner_gate_rad=math.radians(c.corner_gate_deg),
            turn_limit_rad=math.radians(c.turn_limit_deg),
            line_lost_m=c.line_lost_m,
            search_rad=math.radians(c.search_deg),
            clear_frames=max(1, math.ceil(c.obstacle_clear_s / period - 1e-9)),
            # A stripe reads a little longer than it is (the sensor's spot), a crossing
            # line (5 cm of tape) far longer; the last stripe ends about offset_m plus
            # the side sensors' lag behind the front ones (3 cm) before the approach.
            stripe_max_m=marks.stripe_m + marks.gap_m / 2,
            stripe_break_m=2 * marks.gap_m,
            read_window_m=(0.5 * marks.offset_m, 1.3 * marks.offset_m),
            max_stripes=marks.max_stripes,
            half_m_per_count=odo.distance_per_count_m / 2.0,
            rad_per_count=odo.distance_per_count_m / odo.wheel_base_m,
            period_s=period,
        )


@dataclass(frozen=True, slots=True)
class ControllerState:
    """Everything the controller remembers between frames (build with :func:`start`).

    ``travel_m`` and ``rotation_rad`` are the odometry since the start (centre travel,
    counter-clockwise heading change); the manoeuvres compare them with their marks.
    """

    mode: Mode
    frame: int
    """Frames stepped since the start: the clock (``frame * period_s``)."""
    left_count: int
    right_count: int
    travel_m: float = 0.0
    rotation_rad: float = 0.0
    armed_frame: int = 0
    """Crossroad (and corner) detection waits for this frame ..."""
    armed_m: float = 0.0
    """... and for this travel."""
    line_seen_m: float = 0.0
    """Travel when a front sensor last saw the line."""
    line_side: int = 0
    """Where a single front sensor last saw it: +1 left, -1 right, 0 not yet."""
    mark_m: float = 0.0
    """Travel when the current approach began."""
    mark_rad: float = 0.0
    """Rotation when the current turn or search began."""
    turn_dir: int = 1
    """+1 counter-clockwise (left), -1 clockwise (right)."""
    gate_rad: float = 0.0
    leading_seen: bool = False
    seen_left: bool = False
    seen_right: bool = False
    search_phase: int = 0
    obstacle: bool = False
    """Stopped for an obstacle (the mode is kept, to go on with it)."""
    clear_frames: int = 0
    """Frames in a row without the obstacle."""
    stripe_on_m: float = -1.0
    """Travel when both front sensors went onto tape (negative: they are not)."""
    stripe_count: int = 0
    """Stripes of the mark being passed (bare floor of ``stripe_break_m`` ends it)."""
    stripe_end_m: float = -math.inf
    """Travel when the last stripe ended."""
    stripes_read: int = 0
    """The mark read at the last crossroad: its stripes, 0 for none."""


@dataclass(frozen=True, slots=True)
class StepResult:
    """What one frame gives: the next state, the wheel speeds, the events."""

    state: ControllerState
    left_mm_s: float
    right_mm_s: float
    events: tuple[ControllerEvent, ...] = ()


_MOVING = frozenset({Mode.FOLLOW, Mode.APPROACH, Mode.TURN, Mode.SEARCH})
_WHEEL_DROPS = BumpsWheelDrops.WHEEL_DROP_LEFT | BumpsWheelDrops.WHEEL_DROP_RIGHT
_BUMPS = BumpsWheelDrops.BUMP_LEFT | BumpsWheelDrops.BUMP_RIGHT
_SENSOR_NAMES = ("left", "front left", "front right", "right")
_NOT_OBEYING = (int(OIMode.OFF), int(OIMode.PASSIVE))


def start(frame: Frame, config: ControllerConfig) -> ControllerState:
    """The state at the first frame: following, with crossroad detection held off
    (the robot may stand on the crossing it starts from)."""
    left, right = frame.encoders
    return ControllerState(
        mode=Mode.FOLLOW,
        frame=0,
        left_count=left,
        right_count=right,
        armed_frame=config.holdoff_frames,
        armed_m=config.holdoff_m,
    )


def begin_action(
    state: ControllerState, action: Action, config: ControllerConfig
) -> ControllerState:
    """Start ``action`` at the crossroad the robot stands over.

    Forward follows on (with the holdoff); left, right and back are turns.

    Raises:
        ValueError: the robot is not at a crossroad.
    """
    if state.mode is not Mode.AT_CROSSROAD:
        raise ValueError(f"an action needs the robot at a crossroad, not in {state.mode.value}")
    if action is Action.FORWARD:
        return _follow(state, config)
    direction = -1 if action is Action.RIGHT else 1
    gate = config.back_gate_rad if action is Action.BACK else config.turn_gate_rad
    return _turn(state, direction, gate)


def stop(state: ControllerState) -> ControllerState:
    """The end state: wheels 0 from the next frame on."""
    return replace(state, mode=Mode.STOPPED, obstacle=False)


def step(state: ControllerState, frame: Frame, config: ControllerConfig) -> StepResult:
    """One 15 ms frame: the state after it, the wheel speeds to command, its events.

    Raises:
        KeyError: the frame lacks one of packets 7, 28..31, 43, 44, 45.
    """
    v = frame.values
    left, right = v[43], v[44]
    dl = count_delta(left, state.left_count)
    dr = count_delta(right, state.right_count)
    s = replace(
        state,
        frame=state.frame + 1,
        left_count=left,
        right_count=right,
        travel_m=state.travel_m + (dl + dr) * config.half_m_per_count,
        rotation_rad=state.rotation_rad + (dr - dl) * config.rad_per_count,
    )
    mode = s.mode
    if mode is Mode.STOPPED:
        return StepResult(s, 0.0, 0.0)

    # -- in every state: faults stop for good ------------------------------------
    bumps = v[7]
    if bumps & _WHEEL_DROPS:
        return _halt(s, EventKind.WHEEL_DROP, "a wheel dropped: the robot is lifted or at an edge")
    signals = (v[28], v[29], v[30], v[31])
    low = min(signals)
    if low < config.fault_below:
        which = _SENSOR_NAMES[signals.index(low)]
        return _halt(
            s,
            EventKind.SENSOR_FAULT,
            f"the {which} bottom sensor read {low} (below {config.fault_below}): a sensor fault",
        )
    oi_mode = v.get(35)
    if oi_mode in _NOT_OBEYING:
        return _halt(
            s,
            EventKind.MODE_LOST,
            f"the robot fell back to {OIMode(oi_mode).name.title()} mode and no longer obeys "
            "(in Safe mode, tape under a cliff sensor does this: run in Full mode)",
        )
    if mode not in _MOVING:
        return StepResult(s, 0.0, 0.0)

    # -- while moving: obstacles stop and wait ------------------------------------
    if bumps & _BUMPS or v[45]:
        if s.obstacle:
            return StepResult(replace(s, clear_frames=0), 0.0, 0.0)
        what = "bumper" if bumps & _BUMPS else "light bumper"
        return StepResult(
            replace(s, obstacle=True, clear_frames=0),
            0.0,
            0.0,
            (ControllerEvent(EventKind.OBSTACLE, f"obstacle ahead ({what}): waiting"),),
        )
    events: tuple[ControllerEvent, ...] = ()
    if s.obstacle:
        if s.clear_frames + 1 < config.clear_frames:
            return StepResult(replace(s, clear_frames=s.clear_frames + 1), 0.0, 0.0)
        # The line was out of sight while standing: do not count that as lost.
        s = replace(s, obstacle=False, clear_frames=0, line_seen_m=s.travel_m)
        events = (ControllerEvent(EventKind.OBSTACLE_GONE, "the obstacle is gone: going on"),)

    line = (
        signals[0] < config.line_threshold,
        signals[1] < config.line_threshold,
        signals[2] < config.line_threshold,
        signals[3] < config.line_threshold,
    )
    if mode is Mode.FOLLOW:
        result = _step_follow(s, line, config)
    elif mode is Mode.APPROACH:
        result = _step_approach(s, line, config)
    elif mode is Mode.TURN:
        result = _step_turn(s, line, config)
    else:
        result = _step_search(s, line, config)
    if events:
        return StepResult(result.state, result.left_mm_s, result.right_mm_s, events + result.events)
    return result


# -- the states ----------------------------------------------------------------------

_Line = tuple[bool, bool, bool, bool]


def _step_follow(s: ControllerState, line: _Line, config: ControllerConfig) -> StepResult:
    side_left, front_left, front_right, side_right = line
    speed = config.speed_mm_s
    if (side_left or side_right) and s.frame >= s.armed_frame and s.travel_m >= s.armed_m:
        approach = replace(
            s,
            mode=Mode.APPROACH,
            mark_m=s.travel_m,
            seen_left=side_left,
            seen_right=side_right,
            stripe_on_m=-1.0,  # what the front sensors are on is the crossing line
        )
        return StepResult(approach, speed, speed)
    on_stripe = front_left and front_right and not (side_left or side_right)
    if on_stripe != (s.stripe_on_m >= 0):
        s = _stripe_edge(s, on_stripe, config)
    if front_left or front_right:
        side = s.line_side
        if front_left != front_right:
            side = 1 if front_left else -1
        s = replace(s, line_seen_m=s.travel_m, line_side=side)
    elif s.travel_m - s.line_seen_m >= config.line_lost_m:
        search = replace(s, mode=Mode.SEARCH, mark_rad=s.rotation_rad, search_phase=0)
        note = f"no line seen for {config.line_lost_m:g} m: searching"
        direction = s.line_side or 1
        search = replace(search, turn_dir=direction)
        turn = config.turn_speed_mm_s * direction
        return StepResult(search, -turn, turn, (ControllerEvent(EventKind.SEARCH, note),))
    dv = config.dv_mm_s
    if front_left and not front_right:  # the line is to the left: slow the left wheel
        return StepResult(s, speed - dv, speed + dv)
    if front_right and not front_left:
        return StepResult(s, speed + dv, speed - dv)
    return StepResult(s, speed, speed)


def _step_approach(s: ControllerState, line: _Line, config: ControllerConfig) -> StepResult:
    seen_left = s.seen_left or line[0]
    seen_right = s.seen_right or line[3]
    if s.travel_m - s.mark_m < config.approach_m:
        if seen_left != s.seen_left or seen_right != s.seen_right:
            s = replace(s, seen_left=seen_left, seen_right=seen_right)
        return StepResult(s, config.speed_mm_s, config.speed_mm_s)
    if seen_left and seen_right:
        low, high = config.read_window_m
        read = s.stripe_count if low <= s.mark_m - s.stripe_end_m <= high else 0
        stopped = replace(
            s,
            mode=Mode.AT_CROSSROAD,
            seen_left=False,
            seen_right=False,
            stripes_read=read,
            stripe_count=0,
        )
        return StepResult(stopped, 0.0, 0.0, (ControllerEvent(EventKind.CROSSROAD),))
    direction = 1 if seen_left else -1
    turn = _turn(replace(s, seen_left=False, seen_right=False), direction, config.corner_gate_rad)
    side = "left" if direction > 0 else "right"
    speed = config.turn_speed_mm_s * direction
    return StepResult(
        turn, -speed, speed, (ControllerEvent(EventKind.CORNER, f"a corner to the {side}"),)
    )


def _step_turn(s: ControllerState, line: _Line, config: ControllerConfig) -> StepResult:
    turned = (s.rotation_rad - s.mark_rad) * s.turn_dir
    if turned >= s.gate_rad:
        leading = line[1] if s.turn_dir > 0 else line[2]
        if leading:
            if not s.leading_seen:
                s = replace(s, leading_seen=True)
        elif s.leading_seen and not (line[1] or line[2]):
            done = _follow(s, config)
            speed = config.speed_mm_s
            return StepResult(done, speed, speed, (ControllerEvent(EventKind.TURN_DONE),))
    if turned >= config.turn_limit_rad:
        return _halt(
            s,
            EventKind.LINE_LOST,
            f"turned {math.degrees(turned):.0f} degrees without finding a line",
        )
    speed = config.turn_speed_mm_s * s.turn_dir
    return StepResult(s, -speed, speed)


def _step_search(s: ControllerState, line: _Line, config: ControllerConfig) -> StepResult:
    if line[1] or line[2]:
        found = replace(s, mode=Mode.FOLLOW, line_seen_m=s.travel_m)
        return StepResult(found, 0.0, 0.0, (ControllerEvent(EventKind.LINE_FOUND),))
    swept = (s.rotation_rad - s.mark_rad) * s.turn_dir
    direction = s.turn_dir
    if s.search_phase == 0 and swept >= config.search_rad:
        s = replace(s, search_phase=1)
    if s.search_phase == 1:
        if swept <= -config.search_rad:
            return _halt(
                s,
                EventKind.LINE_LOST,
                f"no line within {math.degrees(config.search_rad):.0f} degrees either side",
            )
        direction = -direction
    speed = config.turn_speed_mm_s * direction
    return StepResult(s, -speed, speed)


def _stripe_edge(s: ControllerState, on: bool, config: ControllerConfig) -> ControllerState:
    """Both front sensors went onto tape (``on``) or off it: count a stripe when the
    stretch was short enough to be one."""
    if on:
        return replace(s, stripe_on_m=s.travel_m)
    if s.travel_m - s.stripe_on_m > config.stripe_max_m:
        return replace(s, stripe_on_m=-1.0)  # a line crossed askew, not a stripe
    count = s.stripe_count + 1
    if s.stripe_on_m - s.stripe_end_m > config.stripe_break_m:
        count = 1  # the first stripe of another mark
    return replace(
        s,
        stripe_on_m=-1.0,
        stripe_count=min(count, config.max_stripes),
        stripe_end_m=s.travel_m,
    )


# -- transitions ---------------------------------------------------------------------


def _follow(s: ControllerState, config: ControllerConfig) -> ControllerState:
    """Follow the line, with crossroad detection held off for a while."""
    return replace(
        s,
        mode=Mode.FOLLOW,
        armed_frame=s.frame + config.holdoff_frames,
        armed_m=s.travel_m + config.holdoff_m,
        line_seen_m=s.travel_m,
        leading_seen=False,
        stripe_on_m=-1.0,
        stripe_count=0,
    )


def _turn(s: ControllerState, direction: int, gate_rad: float) -> ControllerState:
    return replace(
        s,
        mode=Mode.TURN,
        mark_rad=s.rotation_rad,
        turn_dir=direction,
        gate_rad=gate_rad,
        leading_seen=False,
    )


def _halt(s: ControllerState, kind: EventKind, detail: str) -> StepResult:
    return StepResult(
        replace(s, mode=Mode.STOPPED, obstacle=False), 0.0, 0.0, (ControllerEvent(kind, detail),)
    )


# -- what the line follower cannot see ---------------------------------------------------


@dataclass(frozen=True, slots=True)
class BlindCrossroad:
    """A crossroad of a map that this controller does not stop at, and why."""

    crossroad: str
    reason: str


_BLIND_BECAUSE = {
    CrossroadKind.DEAD_END: "a dead end: the end of a line reads as a lost line",
    CrossroadKind.STRAIGHT: "on a straight line: nothing crosses it",
    CrossroadKind.BEND: "a bend: it reads as a corner of the tape",
}


def blind_crossroads(the_map: Map) -> tuple[BlindCrossroad, ...]:
    """The crossroads of ``the_map`` that the line follower drives through or past.

    A crossroad is seen where both side sensors cross a line: a 4-way crossing, or a
    T-junction met from its stem. A T-junction met along its bar has a line on one side
    only (a corner, to the controller), a bend is a corner, a crossroad on a straight
    line has nothing crossing it, and the end of a line cannot be told from a centred
    robot (both front sensors off the tape).
    """
    out: list[BlindCrossroad] = []
    for name in the_map.crossroads:
        shape = the_map.crossroad_shape(name)
        if shape.kind is CrossroadKind.T_JUNCTION:
            along_bar = [
                dp.name for dp in the_map.arriving(name) if not the_map.arrival_seen(dp.name)
            ]
            out.append(
                BlindCrossroad(
                    name,
                    "a T-junction: arriving along its bar ("
                    + " or ".join(sorted(along_bar))
                    + "), it reads as a corner",
                )
            )
        elif shape.kind in _BLIND_BECAUSE:
            out.append(BlindCrossroad(name, _BLIND_BECAUSE[shape.kind]))
    return tuple(out)

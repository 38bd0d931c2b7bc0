"""OIRobot: the executor's Robot on a Roomba's Open Interface, real or virtual.

Stage: the run-time edge between the executor and the serial link. It streams the
line follower's packets (:data:`~roomba_dsl.robot.link.SENSOR_PACKETS`), runs the pure
controller (:mod:`roomba_dsl.robot.controller`) on every frame, commands the wheel
speeds it returns (every frame: the link's watchdog stops the wheels when frames stop
coming, and the next command re-arms it), and keeps the raw encoder counts of the
segment being driven. At a crossroad, or when the drive ends otherwise, the counts
become the segment's odometry through the one implementation of the paper's eq. 1-5
(:func:`~roomba_dsl.localize.odometry.samples_from_counts`).

Segments look like the topological simulator's: ``t, x, y, phi`` rows from the pose at
the crossroad left (before the turn: the spot rotation is part of the segment, as in
:mod:`roomba_dsl.sim.noise`) to the crossroad reached, continuing the previous
segment's pose, so odometry is continuous over a run and the same Localizer reads
both. Time is the stream's: 15 ms a frame from the first frame.

Lifecycle: ``connect()`` (or ``with``) opens the link (Start and the mode: Full by
default, see docs/robot.md), starts the stream and waits for the first frame;
``close()`` stops the wheels and returns the robot to Passive, also on Ctrl-C. A
vanished port ends the drive as :attr:`SegmentEnd.LINK_LOST` with the link's
message (the link has tried to stop the wheels); it is not raised, so the executor
ends the run cleanly and the trip log keeps everything up to there.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType

import numpy as np

from roomba_dsl.errors import LinkError, RobotError
from roomba_dsl.execute.robot import Segment, SegmentEnd
from roomba_dsl.localize.odometry import Pose, samples_from_counts
from roomba_dsl.localize.profile import RobotProfile
from roomba_dsl.map.model import Action, Turn
from roomba_dsl.robot import controller as ctl
from roomba_dsl.robot.controller import ControllerConfig, ControllerState, Event, EventKind, Mode
from roomba_dsl.robot.link import SENSOR_PACKETS, Link
from roomba_dsl.robot.oi import Frame

_ENDS = {
    EventKind.CROSSROAD: SegmentEnd.CROSSROAD,
    EventKind.LINE_LOST: SegmentEnd.LINE_LOST,
    EventKind.SENSOR_FAULT: SegmentEnd.SENSOR_FAULT,
    EventKind.WHEEL_DROP: SegmentEnd.WHEEL_DROP,
    # The robot stopped obeying: to the executor, the link to a robot it can drive is gone.
    EventKind.MODE_LOST: SegmentEnd.LINK_LOST,
}

Truth = Callable[[], "tuple[str | None, Turn | None]"]
"""For a simulator: the directed path really arrived on, and the turn really taken at
the crossroad before it (None where unknown). Called at each crossroad; logged and
scored by the executor, never decided on."""


@dataclass(frozen=True, slots=True)
class RobotEvent:
    """A controller event as the robot saw it, for live progress."""

    time_s: float
    event: Event


class OIRobot:
    """A Robot (see :class:`roomba_dsl.execute.robot.Robot`) over a :class:`Link`.

    Args:
        link: an unconnected link (``connect`` connects it).
        profile: the controller's thresholds and speeds, the odometry's geometry.
        on_event: called with every controller event (obstacle, corner, search ...).
        max_segment_s: stream seconds one drive may take before it ends as
            LINE_LOST (None: no limit; an obstacle that stays is waited for forever).
        truth: the ground truth of a simulator (see :data:`Truth`).
    """

    def __init__(
        self,
        link: Link,
        profile: RobotProfile,
        *,
        on_event: Callable[[RobotEvent], None] | None = None,
        max_segment_s: float | None = None,
        truth: Truth | None = None,
    ) -> None:
        self.link = link
        self.profile = profile
        self.config = ControllerConfig.from_profile(profile)
        self._on_event = on_event
        self._max_segment_s = max_segment_s
        self._truth = truth
        self._state: ControllerState | None = None
        self._pending: list[Frame] = []
        self._pose = Pose(0.0, 0.0, 0.0)
        self._times: list[float] = []
        self._lefts: list[int] = []
        self._rights: list[int] = []
        self.frames = 0
        """Frames stepped since connect."""

    # -- lifecycle ---------------------------------------------------------------

    def connect(self) -> None:
        """Open the link (Start, mode), start the stream, wait for the first frame.

        Raises:
            LinkError: the port cannot be opened, or the robot sends nothing.
        """
        self.link.connect()
        try:
            self.link.start_stream(SENSOR_PACKETS)
            first = self._next_frame()
        except BaseException:
            self.link.close()
            raise
        self._state = ctl.start(first, self.config)
        self._times = [0.0]
        self._lefts, self._rights = [first[43]], [first[44]]

    def close(self) -> None:
        """Stop the wheels, return the robot to Passive, close the port (never raises)."""
        if self._state is not None:
            self._state = ctl.stop(self._state)
        self.link.close()

    def __enter__(self) -> OIRobot:
        self.connect()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    @property
    def state(self) -> ControllerState:
        if self._state is None:
            raise RobotError("the robot is not connected: call connect() or use `with`")
        return self._state

    @property
    def time_s(self) -> float:
        """Stream time of the last frame stepped."""
        return self.state.frame * self.config.period_s

    @property
    def pose(self) -> Pose:
        """The odometry pose at the end of the last segment."""
        return self._pose

    # -- the Robot protocol -------------------------------------------------------

    def drive_to_crossroad(self) -> Segment:
        """Follow the line (after any turn begun by :meth:`perform`) to the next
        crossroad; see the module docstring for the segment's form."""
        if self.state.mode is Mode.AT_CROSSROAD:
            raise RobotError("the robot stands at a crossroad: perform() an action first")
        if self.state.mode is Mode.STOPPED:
            return self._segment(SegmentEnd.END, 0, "the robot was stopped")
        limit = None
        if self._max_segment_s is not None:
            limit = self.state.frame + round(self._max_segment_s / self.config.period_s)
        obstacles = 0
        try:
            while True:
                frame = self._next_frame()
                events = self._step(frame)
                for event in events:
                    if event.kind is EventKind.OBSTACLE:
                        obstacles += 1
                    end = _ENDS.get(event.kind)
                    if end is not None:
                        if end is not SegmentEnd.CROSSROAD:
                            self._stop_wheels()
                        return self._segment(end, obstacles, event.detail)
                if limit is not None and self.state.frame >= limit:
                    self._state = ctl.stop(self.state)
                    self._stop_wheels()
                    return self._segment(
                        SegmentEnd.LINE_LOST,
                        obstacles,
                        f"no crossroad within {self._max_segment_s:g} s",
                    )
        except LinkError as exc:
            self._state = ctl.stop(self.state)
            return self._segment(SegmentEnd.LINK_LOST, obstacles, str(exc))

    def perform(self, action: Action) -> None:
        """Begin ``action`` at this crossroad; the next drive carries it out.

        Raises:
            RobotError: the robot is not at a crossroad.
        """
        try:
            self._state = ctl.begin_action(self.state, action, self.config)
        except ValueError as exc:
            raise RobotError(str(exc)) from exc

    def wait(self, seconds: float) -> None:
        """Stand still for ``seconds`` of stream time (the frames keep being read, so
        the encoders, the faults and the link's health stay watched).

        A vanished port ends the wait early; the next drive reports it.
        """
        frames = round(seconds / self.config.period_s)
        try:
            for _ in range(frames):
                self._step(self._next_frame())
        except LinkError:
            return

    def stop(self) -> None:
        """The end state: wheels stopped; safe at any time and after the port vanished."""
        if self._state is not None:
            self._state = ctl.stop(self._state)
        self._stop_wheels()

    # -- internals -----------------------------------------------------------------

    def _next_frame(self) -> Frame:
        while not self._pending:
            self._pending = self.link.poll()
            self._pending.reverse()
        return self._pending.pop()

    def _step(self, frame: Frame) -> tuple[Event, ...]:
        result = ctl.step(self.state, frame, self.config)
        self._state = state = result.state
        self.frames += 1
        self._times.append(state.frame * self.config.period_s)
        self._lefts.append(state.left_count)
        self._rights.append(state.right_count)
        if state.mode is not Mode.STOPPED:
            self.link.drive(result.left_mm_s, result.right_mm_s)
        if result.events and self._on_event is not None:
            for event in result.events:
                self._on_event(RobotEvent(state.frame * self.config.period_s, event))
        return result.events

    def _segment(self, end: SegmentEnd, obstacles: int, detail: str) -> Segment:
        """The readings since the last crossroad as a segment; the next one starts here."""
        samples = samples_from_counts(
            np.asarray(self._times),
            np.asarray(self._lefts),
            np.asarray(self._rights),
            self.profile.odometry,
            self._pose,
        )
        last = samples[-1]
        self._pose = Pose(float(last[1]), float(last[2]), float(last[3]))
        self._times, self._lefts, self._rights = (
            [self._times[-1]],
            [self._lefts[-1]],
            [self._rights[-1]],
        )
        true_path: str | None = None
        true_turn: Turn | None = None
        stripes: int | None = None
        if end is SegmentEnd.CROSSROAD:
            stripes = self.state.stripes_read
            if self._truth is not None:
                true_path, true_turn = self._truth()
        return Segment(
            samples,
            end,
            obstacles=obstacles,
            true_path=true_path,
            true_turn=true_turn,
            detail=detail,
            stripes=stripes,
        )

    def _stop_wheels(self) -> None:
        # The port may be gone; the link has then already tried to stop the wheels.
        with contextlib.suppress(LinkError):
            self.link.stop()

"""A run on a robot over the Open Interface: the robot connected, the mission driven.

The wiring behind ``roomba-dsl run`` and ``record``, as :mod:`roomba_dsl.execute.dryrun`
is the topological simulator's: :func:`connect` opens an :class:`OIRobot` on a serial
port, or on the virtual Roomba (device, pty, link and floor truth) served from a thread
of this process; :class:`RobotRun` builds what the closed loop needs of a compiled
mission before anything drives, then drives it on a connected robot.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Self

from roomba_dsl.contract import Segment, SegmentEnd
from roomba_dsl.errors import RobotError, UsageError
from roomba_dsl.execute.executor import execute
from roomba_dsl.execute.legs import check_open_loop, legs_from_plan, make_replanner
from roomba_dsl.execute.pilot import Leg, PilotConfig, Replanner
from roomba_dsl.execute.result import CrossroadReport, RunResult
from roomba_dsl.execute.triplog import TripLogWriter
from roomba_dsl.localize.bayes import Localizer
from roomba_dsl.localize.profile import RobotProfile
from roomba_dsl.map.model import Map
from roomba_dsl.mission.load import CompiledMission
from roomba_dsl.mission.model import Plan
from roomba_dsl.robot.link import WATCHDOG_FRAMES, Link
from roomba_dsl.robot.oi import STREAM_PERIOD_S, OIMode
from roomba_dsl.robot.oirobot import OIRobot, RobotEvent, Truth
from roomba_dsl.sim import serve
from roomba_dsl.sim.device import build_device
from roomba_dsl.sim.pace import FAST_TIME_SCALE
from roomba_dsl.sim.scenario import DEFAULT_SCENARIO, Scenario
from roomba_dsl.sim.truth import FloorTruth

SIM_FRAME_TIMEOUT_WALL_S = 1.0
"""On the virtual Roomba, a second of wall-clock time without a valid frame ends the
run at least (not the profile's 2 robot seconds, which at 50x are 40 ms: a virtual
robot sharing a busy machine may pause that long)."""
SIM_WATCHDOG_WALL_S = WATCHDOG_FRAMES * STREAM_PERIOD_S
"""The virtual robot's link watchdog waits as long in wall time as a real robot's: a
busy machine's stall is not a dead link (at 50x, 14 frames are 4 ms)."""
SIM_SWITCH_INTERVAL_S = 0.0005
"""Thread hand-over interval while the virtual Roomba runs in this process."""


@dataclass(frozen=True, slots=True)
class VirtualFloor:
    """The virtual Roomba to start: its floor (the map's tape), where it stands, its
    scenario and its pace."""

    the_map: Map
    start: str
    """A ``--start`` spec: a directed path (``d1``, ``d1@0.5``) or ``A:E``."""
    scenario: Scenario = DEFAULT_SCENARIO
    time_scale: float = FAST_TIME_SCALE
    """Simulated seconds per wall second."""

    @property
    def marked(self) -> bool:
        """The floor has the crossroad marks the line follower needs at dead ends,
        bends and T-junctions (the default floor has them)."""
        return self.scenario.floor.mark_length_m > 0


@dataclass(frozen=True, slots=True)
class Connection:
    """An open robot and what to say about it."""

    robot: OIRobot
    description: str


@contextlib.contextmanager
def connect(
    where: str | VirtualFloor,
    profile: RobotProfile,
    *,
    mode: OIMode = OIMode.FULL,
    on_event: Callable[[RobotEvent], None] | None = None,
    max_segment_s: float | None = None,
) -> Iterator[Connection]:
    """Connect to the robot on the port ``where`` names, or start the virtual one and
    connect to it; always closes it again: wheels stopped, robot in Passive, the
    virtual one's thread ended.

    Raises:
        UsageError: the port cannot be opened; the virtual pace is out of range.
        RobotError: the robot does not answer.
    """
    if isinstance(where, VirtualFloor):
        with _connect_virtual(where, profile, mode, on_event, max_segment_s) as conn:
            yield conn
        return
    link = Link(where, mode=mode, frame_timeout_s=profile.link.frame_timeout_s)
    robot = OIRobot(link, profile, on_event=on_event, max_segment_s=max_segment_s)
    with robot:
        yield Connection(robot, f"{where}, {mode.name.title()} mode")


@contextlib.contextmanager
def _connect_virtual(
    floor: VirtualFloor,
    profile: RobotProfile,
    mode: OIMode,
    on_event: Callable[[RobotEvent], None] | None,
    max_segment_s: float | None,
) -> Iterator[Connection]:
    time_scale = floor.time_scale
    device = build_device(floor.the_map, floor.start, floor.scenario)
    # The virtual Roomba's thread and the controller share the interpreter: at 50x, the
    # default 5 ms hand-over between threads would be 17 frames of command latency.
    switch_s = sys.getswitchinterval()
    sys.setswitchinterval(min(switch_s, SIM_SWITCH_INTERVAL_S))
    try:
        with serve.start_in_thread(device, time_scale=time_scale) as running:
            link = Link(
                running.url,
                mode=mode,
                # Past about 80x the virtual robot falls behind the pace asked for; the
                # watchdog then must not take its late frames for a dead link.
                time_scale=min(time_scale, FAST_TIME_SCALE),
                watchdog_min_s=SIM_WATCHDOG_WALL_S,
                frame_timeout_s=max(
                    profile.link.frame_timeout_s, SIM_FRAME_TIMEOUT_WALL_S * time_scale
                ),
            )
            truth: Truth = FloorTruth(floor.the_map, lambda: device.state.pose)
            robot = OIRobot(
                link, profile, on_event=on_event, max_segment_s=max_segment_s, truth=truth
            )
            with robot:
                yield Connection(
                    robot,
                    f"the virtual Roomba on {running.url} ({time_scale:g}x real time, "
                    f"starting at {floor.start}), {mode.name.title()} mode",
                )
    finally:
        sys.setswitchinterval(switch_s)


@dataclass(frozen=True)
class RobotRun:
    """A compiled mission set up for a robot: the legs, the filter and the replanner,
    built before connecting (the filter's bank may take a while, and nothing drives
    meanwhile)."""

    mission_file: str
    map_file: str
    plan: Plan
    the_map: Map
    legs: tuple[Leg, ...]
    localizer: Localizer
    replan: Replanner
    config: PilotConfig

    @classmethod
    def prepare(
        cls, mission_file: str, compiled: CompiledMission, profile: RobotProfile, *, open_loop: bool
    ) -> Self:
        """Build what the closed loop needs of ``compiled``.

        Raises:
            UsageError: open loop with ``start unknown``.
        """
        plan, the_map = compiled.plan, compiled.the_map
        if open_loop:
            check_open_loop(plan)
        return cls(
            mission_file=mission_file,
            map_file=compiled.map_file,
            plan=plan,
            the_map=the_map,
            legs=legs_from_plan(plan, the_map),
            localizer=Localizer.build(the_map, profile),
            replan=make_replanner(the_map),
            config=PilotConfig(open_loop=open_loop),
        )

    def drive(
        self,
        conn: Connection,
        *,
        log: TripLogWriter | None = None,
        on_crossroad: Callable[[CrossroadReport], None] | None = None,
    ) -> RunResult:
        """Run the mission on the connected robot; with ``log``, first write (and flush)
        what is run, on which robot. The caller closes the log with the outcome."""
        if log:
            log.event(
                "run",
                mission=self.mission_file,
                map=self.map_file,
                robot=conn.description,
                start=self.plan.start,
            )
            log.flush()
        return execute(
            self.legs,
            self.the_map,
            conn.robot,
            self.localizer,
            self.replan,
            start=self.plan.start,
            config=self.config,
            log=log,
            on_crossroad=on_crossroad,
        )


def recording_start(the_map: Map, path: str) -> str:
    """Where the robot stands to record directed path ``path``: on its departure
    crossroad, facing it (a ``--start`` spec).

    Raises:
        UsageError: the map has no directed path ``path``.
    """
    if path not in the_map.directed_paths:
        raise UsageError(
            f"{path}: no directed path of that name in map {the_map.name!r}",
            hint="directed paths: " + ", ".join(sorted(the_map.directed_paths)),
        )
    departs = the_map.directed_paths[path].departs
    return f"{departs.crossroad}:{departs.branch.name}"


def record(robot: OIRobot, path: str) -> Segment:
    """Drive from the crossroad the robot stands on to the next one: the odometry of ``path``.

    Raises:
        RobotError: the drive ended before a crossroad (nothing is worth writing).
    """
    segment = robot.drive_to_crossroad()
    if segment.end is not SegmentEnd.CROSSROAD:
        raise RobotError(
            f"recording {path} stopped before a crossroad: {segment.end.value}"
            + (f" ({segment.detail})" if segment.detail else "")
            + "; nothing written"
        )
    return segment

"""`roomba-dsl run` and `record`: the implementation behind robot_cmd's parsers.

Kept apart so that other commands start without the robot stack (numpy, serial,
the planner and the filter).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace

from roomba_dsl.cli.inputs import CompiledMission, compile_mission_file
from roomba_dsl.cli.render import (
    belief_text,
    decision_notes,
    decision_text,
    print_diagnostics,
    warn_kept_partial,
)
from roomba_dsl.cli.robot_cmd import SIM_SPEED
from roomba_dsl.cli.stop_signals import StopSignals
from roomba_dsl.errors import RobotError, UsageError
from roomba_dsl.execute.dryrun import make_replanner
from roomba_dsl.execute.executor import CrossroadReport, RunResult, execute
from roomba_dsl.execute.legs import check_open_loop, legs_from_plan
from roomba_dsl.execute.pilot import PilotConfig
from roomba_dsl.execute.robot import SegmentEnd
from roomba_dsl.execute.triplog import TripLogWriter, check_log_path
from roomba_dsl.localize.bayes import Localizer
from roomba_dsl.localize.profile import MarkParams, RobotProfile, load_profile
from roomba_dsl.localize.shape import path_length
from roomba_dsl.map.load import load_map
from roomba_dsl.map.model import Map
from roomba_dsl.map.recording import write_recording
from roomba_dsl.robot.controller import BlindCrossroad, EventKind, blind_crossroads
from roomba_dsl.robot.link import WATCHDOG_FRAMES, Link
from roomba_dsl.robot.oi import STREAM_PERIOD_S, OIMode
from roomba_dsl.robot.oirobot import OIRobot, RobotEvent, Truth

SIM_FRAME_TIMEOUT_WALL_S = 1.0
"""With ``--sim``, a second of wall-clock time without a valid frame ends the run at
least (not the profile's 2 robot seconds, which at 50x are 40 ms: a virtual robot
sharing a busy machine may pause that long)."""
SIM_WATCHDOG_WALL_S = WATCHDOG_FRAMES * STREAM_PERIOD_S
"""The virtual robot's link watchdog waits as long in wall time as a real robot's: a
busy machine's stall is not a dead link (at 50x, 14 frames are 4 ms)."""

MAX_BLIND_SHOWN = 10
"""Crossroads named in the warning about those the line follower cannot see."""
SIM_SWITCH_INTERVAL_S = 0.0005
"""Thread hand-over interval while the virtual Roomba runs in this process."""

_QUIET_EVENTS = frozenset(
    {
        EventKind.CROSSROAD,
        EventKind.CORNER,
        EventKind.TURN_DONE,
        EventKind.SEARCH,
        EventKind.LINE_FOUND,
    }
)
"""Routine controller events, shown only with --verbose (a crossroad has its own line;
a search that finds the line at once is how a centred robot checks it is on it)."""


# -- connecting --------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Connection:
    """An open robot and what to say about it."""

    robot: OIRobot
    description: str


def _check_sim_options(args: argparse.Namespace) -> None:
    if args.sim:
        return
    for name in ("start", "scenario", "seed", "speed"):
        if getattr(args, name, None) is not None:
            raise UsageError(
                f"--{name} is for the virtual Roomba", hint="add --sim, or drop --" + name
            )


@contextlib.contextmanager
def _open_robot(
    args: argparse.Namespace,
    world: Map | None,
    start: str | None,
    profile: RobotProfile,
    on_event: Callable[[RobotEvent], None] | None,
) -> Iterator[_Connection]:
    """Connect to the robot (starting the virtual one first for --sim); always closes
    it again: wheels stopped, robot in Passive, the virtual one's thread ended."""
    mode = OIMode.SAFE if args.mode == "safe" else OIMode.FULL
    if not args.sim:
        link = Link(args.port, mode=mode, frame_timeout_s=profile.link.frame_timeout_s)
        robot = OIRobot(link, profile, on_event=on_event, max_segment_s=args.max_segment_s)
        with robot:
            yield _Connection(robot, f"{args.port}, {mode.name.title()} mode")
        return

    from roomba_dsl.sim import virtual_roomba as vr
    from roomba_dsl.sim.scenario import Scenario, load_scenario
    from roomba_dsl.sim.truth import FloorTruth

    assert world is not None and start is not None
    scenario = load_scenario(args.scenario, world) if args.scenario else Scenario()
    if args.seed is not None:
        scenario = replace(scenario, seed=args.seed)
    speed = SIM_SPEED if args.speed is None else args.speed
    device = vr.build_device(world, start, scenario)
    # The virtual Roomba's thread and the controller share the interpreter: at 50x, the
    # default 5 ms hand-over between threads would be 17 frames of command latency.
    switch_s = sys.getswitchinterval()
    sys.setswitchinterval(min(switch_s, SIM_SWITCH_INTERVAL_S))
    try:
        with vr.start_in_thread(device, speed=speed) as running:
            link = Link(
                running.url,
                mode=mode,
                # Past about 80x the virtual robot falls behind the pace asked for; the
                # watchdog then must not take its late frames for a dead link.
                speed=min(speed, SIM_SPEED),
                watchdog_min_s=SIM_WATCHDOG_WALL_S,
                frame_timeout_s=max(profile.link.frame_timeout_s, SIM_FRAME_TIMEOUT_WALL_S * speed),
            )
            truth: Truth = FloorTruth(world, lambda: device.state.pose)
            robot = OIRobot(
                link, profile, on_event=on_event, max_segment_s=args.max_segment_s, truth=truth
            )
            with robot:
                yield _Connection(
                    robot,
                    f"the virtual Roomba on {running.url} ({speed:g}x real time, "
                    f"starting at {start}), {mode.name.title()} mode",
                )
    finally:
        sys.setswitchinterval(switch_s)


# -- run -----------------------------------------------------------------------------------


def run_command(args: argparse.Namespace) -> int:
    """`roomba-dsl run`."""
    _check_sim_options(args)
    if args.log:
        check_log_path(args.log)  # before anything drives: a run must not end in a failed rename
    compiled = compile_mission_file(args.mission, args.map)
    if not args.json:
        print_diagnostics(compiled.warnings)
    world = compiled.the_map
    if not args.json and not _sim_floor_marked(args, world):
        _warn_blind(blind_crossroads(world), world.name)
    plan = compiled.plan
    profile = load_profile(args.profile)
    if not args.json and not args.sim:
        _list_tape_marks(world, profile.marks)
    start = None
    if args.sim:
        from roomba_dsl.sim.virtual_roomba import default_start

        start = args.start or plan.start or default_start(world)
    if args.open_loop:
        check_open_loop(plan)
    show = _Display(args.json, args.verbose)
    with StopSignals() as stop:
        result = _drive_mission(args, compiled, start, profile, show, stop)
    try:
        if args.json:
            print(json.dumps(result.to_json(show.times_s), indent=2))
        else:
            show.summary(result, args.log)
    except OSError:
        if stop.exit_code is None:
            raise
        # SIGHUP from a closed SSH session: the terminal is gone; the log has the outcome.
    if stop.exit_code is not None:
        return stop.exit_code  # 130, 143 or 129: the shell's word for "killed by a signal"
    return 0 if result.truly_succeeded else 1


def _drive_mission(
    args: argparse.Namespace,
    compiled: CompiledMission,
    start: str | None,
    profile: RobotProfile,
    show: _Display,
    stop: StopSignals,
) -> RunResult:
    """Connect, open the trip log, execute, close the log with the outcome.

    The log is opened once the robot answers: a robot that cannot be reached leaves no
    file behind (and no stale ``.partial`` for the next run to keep)."""
    plan, world = compiled.plan, compiled.the_map
    # Before connecting: the filter's bank may take a while, and nothing drives meanwhile.
    legs = legs_from_plan(plan, world)
    localizer = Localizer.build(world, profile)
    replan = make_replanner(world)
    with _open_robot(args, world, start, profile, show.event) as conn:
        show.robot = conn.robot
        log = _open_log(args.log) if args.log else None
        try:
            if log:
                log.event(
                    "run",
                    mission=args.mission,
                    map=compiled.map_file,
                    robot=conn.description,
                    start=plan.start,
                )
                log.flush()
            show.header(args.mission, world.name, conn.description)
            result = execute(
                legs,
                world,
                conn.robot,
                localizer,
                replan,
                start=plan.start,
                config=PilotConfig(open_loop=args.open_loop),
                log=log,
                on_crossroad=show.crossroad,
            )
            stop.hold()  # the wheels are stopped; a late signal must not cost the log its end
            if log:
                log.close(result.verdict)
        finally:
            if log:
                log.abort()  # a no-op after close(); keeps FILE.partial if the run broke
    return result


def _open_log(path: str) -> TripLogWriter:
    log = TripLogWriter(path)
    warn_kept_partial(log)
    return log


def _sim_floor_marked(args: argparse.Namespace, world: Map) -> bool:
    """True for --sim with the virtual floor's crossroad marks (the default)."""
    if not args.sim:
        return False
    if not args.scenario:
        return True
    from roomba_dsl.sim.scenario import load_scenario

    return load_scenario(args.scenario, world).floor.mark_length_m > 0


def _warn_blind(blind: Sequence[BlindCrossroad], map_name: str) -> None:
    """Say which crossroads the line follower sees only on a marked floor (stderr)."""
    if not blind:
        return
    print(
        f"warning: the line follower stops at {len(blind)} crossroad"
        f"{'s' if len(blind) > 1 else ''} of map {map_name} only if the floor is marked "
        "there (see docs/robot.md):",
        file=sys.stderr,
    )
    for item in blind[:MAX_BLIND_SHOWN]:
        print(f"  {item.crossroad}: {item.reason}", file=sys.stderr)
    if len(blind) > MAX_BLIND_SHOWN:
        print(f"  ... and {len(blind) - MAX_BLIND_SHOWN} more", file=sys.stderr)
    print(
        "  hint: tape a short bar across each dead end and stubs at each bend and "
        "T-junction, so that both side sensors cross a line there (the virtual floor "
        "of --sim has them)",
        file=sys.stderr,
    )


def _list_tape_marks(world: Map, marks: MarkParams) -> None:
    """Say which tape marks the floor must carry, and how they are laid (stderr); the
    virtual floor of --sim lays them itself."""
    by_crossroad: dict[tuple[str, int], list[str]] = {}
    for name, count in sorted(world.arrival_marks.items()):
        key = (world.directed_paths[name].destination, count)
        by_crossroad.setdefault(key, []).append(name)
    if not by_crossroad:
        return
    print(
        f"the floor needs {len(by_crossroad)} tape mark{'s' if len(by_crossroad) > 1 else ''} "
        "(see docs/maps.md, Tape marks):",
        file=sys.stderr,
    )
    for (crossroad, count), arrivals in sorted(by_crossroad.items()):
        stripes = f"{count} stripe{'s' if count > 1 else ''}"
        print(f"  {crossroad}: {stripes} on {', '.join(arrivals)}", file=sys.stderr)
    print(
        f"  each stripe {marks.stripe_m * 100:g} cm along the line and {marks.across_m * 100:g} "
        f"cm across it, {marks.gap_m * 100:g} cm apart, the nearest "
        f"{marks.offset_m * 100:g} cm before the crossroad's centre",
        file=sys.stderr,
    )


class _Display:
    """Live progress on the terminal: one line per crossroad, controller events between."""

    def __init__(self, quiet: bool, verbose: bool) -> None:
        self.quiet = quiet
        self.verbose = verbose
        self.robot: OIRobot | None = None
        self.times_s: list[float] = []
        """Stream time at each crossroad reached."""

    def header(self, mission: str, map_name: str, description: str) -> None:
        if self.quiet:
            return
        print(f"{mission}: map {map_name}, {description}")
        print(f"{'#':>3} {'time':>8}  {'at':<9} {'belief (top 3)':<40} {'decision':<14} truth")
        sys.stdout.flush()

    def event(self, event: RobotEvent) -> None:
        if self.quiet or (event.event.kind in _QUIET_EVENTS and not self.verbose):
            return
        note = event.event.detail or event.event.kind.value.replace("_", " ")
        print(f"    {event.time_s:7.2f}s  {note}")
        sys.stdout.flush()

    def crossroad(self, report: CrossroadReport) -> None:
        time_s = self.robot.time_s if self.robot else 0.0
        self.times_s.append(time_s)
        if self.quiet:
            return
        at_name, at_p = report.top_crossroads[0]
        belief = belief_text(report.top)
        decision = report.decision
        what = decision_text(decision.action, decision.outcome.value if decision.outcome else None)
        notes = decision_notes(decision)
        truth = report.true_path or ""
        if report.true_turn:
            truth += f" ({report.true_turn})"
        print(
            f"{report.index:>3} {time_s:7.2f}s  {at_name} {at_p:.2f}{'':<2} {belief:<40} "
            f"{what:<14} {truth}{notes}"
        )
        sys.stdout.flush()

    def summary(self, result: RunResult, log_file: str | None) -> None:
        acc = result.localization_accuracy
        print(
            f"outcome: {result.verdict} after {result.crossroads} crossroads, "
            f"{result.replans} replans, {result.localize_steps} localizing steps"
            + (f", localization accuracy {acc:.0%}" if acc is not None else "")
            + (f" ({result.detail})" if result.detail else "")
        )
        if log_file:
            print(f"wrote {log_file}")


# -- record ----------------------------------------------------------------------------


def record_command(args: argparse.Namespace) -> int:
    """`roomba-dsl record`."""
    _check_sim_options(args)
    world: Map | None = None
    start = None
    if args.map:
        world = load_map(args.map)
        if args.path not in world.directed_paths:
            raise UsageError(
                f"{args.path}: no directed path of that name in map {world.name!r}",
                hint="directed paths: " + ", ".join(sorted(world.directed_paths)),
            )
        departs = world.directed_paths[args.path].departs
        start = f"{departs.crossroad}:{departs.branch.name}"
        arrives = world.directed_paths[args.path].destination
        if not args.json and not _sim_floor_marked(args, world):
            _warn_blind([b for b in blind_crossroads(world) if b.crossroad == arrives], world.name)
    elif args.sim:
        raise UsageError("record --sim needs --map: the virtual floor is made from the map")
    _check_out_path(args.out)
    profile = load_profile(args.profile)
    show = _Display(args.json, verbose=False)
    # A stop signal raises StopRequest out of the drive; main gives it 130, 143 or 129.
    with StopSignals(), _open_robot(args, world, start, profile, show.event) as conn:
        if not args.json:
            print(f"recording {args.path}: {conn.description}")
            sys.stdout.flush()
        segment = conn.robot.drive_to_crossroad()
    if segment.end is not SegmentEnd.CROSSROAD:
        raise RobotError(
            f"recording {args.path} stopped before a crossroad: {segment.end.value}"
            + (f" ({segment.detail})" if segment.detail else "")
            + "; nothing written"
        )
    samples = segment.samples
    try:
        write_recording(args.out, samples)
    except OSError as exc:
        raise UsageError(f"{args.out}: cannot write: {exc.strerror or exc}") from exc
    length_m = path_length(samples[:, 1:3])
    report = {
        "path": args.path,
        "file": args.out,
        "rows": int(samples.shape[0]),
        "length_m": round(length_m, 4),
        "duration_s": round(float(samples[-1, 0] - samples[0, 0]), 3),
        "obstacles": segment.obstacles,
        "true_path": segment.true_path,
    }
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        truth = ""
        if segment.true_path is not None:
            truth = f"; the virtual robot really drove {segment.true_path}"
        print(
            f"wrote {args.out}: {args.path}, {length_m:.2f} m in "
            f"{report['duration_s']:.1f} s, {report['rows']} rows{truth}"
        )
    if segment.true_path is not None and segment.true_path != args.path:
        print(
            f"warning: the virtual robot drove {segment.true_path}, not {args.path}",
            file=sys.stderr,
        )
        return 1
    return 0


def _check_out_path(path: str) -> None:
    """A usage error now, not after the drive: ``path`` is a folder or has none."""
    if os.path.isdir(path):
        raise UsageError(f"{path}: is a folder", hint=f"e.g. --out {path}/PATH_NAME.csv")
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise UsageError(f"{path}: no such folder {directory}")

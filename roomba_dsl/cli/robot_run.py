"""`roomba-dsl run` and `record`: the implementation behind robot_cmd's parsers.

Kept apart so that other commands start without the robot stack (numpy, serial,
the planner and the filter).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sys
from collections.abc import Callable, Sequence

from roomba_dsl.cli.render import (
    belief_text,
    decision_notes,
    decision_text,
    print_diagnostics,
    warn_kept_partial,
)
from roomba_dsl.cli.stop_signals import StopSignals
from roomba_dsl.errors import UsageError
from roomba_dsl.execute.executor import CrossroadReport, RunResult
from roomba_dsl.execute.legs import check_open_loop
from roomba_dsl.execute.session import (
    Connection,
    RobotRun,
    VirtualFloor,
    connect,
    record,
    recording_start,
)
from roomba_dsl.execute.triplog import TripLogWriter, check_log_path
from roomba_dsl.localize.profile import MarkParams, RobotProfile, load_profile
from roomba_dsl.localize.shape import path_length
from roomba_dsl.map.load import load_map
from roomba_dsl.map.model import Map
from roomba_dsl.map.recording import write_recording
from roomba_dsl.mission.load import CompiledMission, compile_mission_file
from roomba_dsl.robot.controller import BlindCrossroad, EventKind, blind_crossroads
from roomba_dsl.robot.oi import OIMode
from roomba_dsl.robot.oirobot import OIRobot, RobotEvent
from roomba_dsl.sim.device import default_start
from roomba_dsl.sim.pace import FAST_TIME_SCALE
from roomba_dsl.sim.scenario import scenario_for_run

MAX_BLIND_SHOWN = 10
"""Crossroads named in the warning about those the line follower cannot see."""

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


def _check_sim_options(args: argparse.Namespace) -> None:
    if args.sim:
        return
    for name in ("start", "scenario", "seed", "speed"):
        if getattr(args, name, None) is not None:
            raise UsageError(
                f"--{name} is for the virtual Roomba", hint="add --sim, or drop --" + name
            )


def _robot_at(
    args: argparse.Namespace, the_map: Map | None, start: str | None
) -> str | VirtualFloor:
    """The port --port names, or the virtual Roomba --sim starts on ``the_map`` at
    ``start`` (default: the first path leaving the first crossroad)."""
    if not args.sim:
        return str(args.port)
    assert the_map is not None
    scenario = scenario_for_run(args.scenario, the_map, args.seed)
    time_scale = FAST_TIME_SCALE if args.speed is None else args.speed
    return VirtualFloor(the_map, start or default_start(the_map), scenario, time_scale)


def _connect(
    args: argparse.Namespace,
    where: str | VirtualFloor,
    profile: RobotProfile,
    on_event: Callable[[RobotEvent], None],
) -> contextlib.AbstractContextManager[Connection]:
    mode = OIMode.SAFE if args.mode == "safe" else OIMode.FULL
    return connect(where, profile, mode=mode, on_event=on_event, max_segment_s=args.max_segment_s)


# -- run -----------------------------------------------------------------------------------


def run_command(args: argparse.Namespace) -> int:
    """`roomba-dsl run`."""
    _check_sim_options(args)
    if args.log:
        check_log_path(args.log)  # before anything drives: a run must not end in a failed rename
    compiled = compile_mission_file(args.mission, args.map)
    if not args.json:
        print_diagnostics(compiled.warnings)
    the_map, plan = compiled.the_map, compiled.plan
    where = _robot_at(args, the_map, args.start or plan.start)
    if not args.json and not _floor_marked(where):
        _warn_blind(blind_crossroads(the_map), the_map.name)
    profile = load_profile(args.profile)
    if not args.json and not args.sim:
        _list_tape_marks(the_map, profile.marks)
    if args.open_loop:
        check_open_loop(plan)
    show = _Display(args.json, args.verbose)
    with StopSignals() as stop:
        show.stop = stop
        result = _drive_mission(args, compiled, where, profile, show, stop)
    stop.hold()  # the robot is stopped: output lost from here on stops nothing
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
    where: str | VirtualFloor,
    profile: RobotProfile,
    show: _Display,
    stop: StopSignals,
) -> RunResult:
    """Connect, open the trip log, execute, close the log with the outcome.

    The log is opened once the robot answers: a robot that cannot be reached leaves no
    file behind (and no stale ``.partial`` for the next run to keep)."""
    run = RobotRun.prepare(args.mission, compiled, profile, open_loop=args.open_loop)
    with _connect(args, where, profile, show.event) as conn:
        show.robot = conn.robot
        show.header(args.mission, run.the_map.name, conn.description)
        log = _open_log(args.log) if args.log else None
        try:
            result = run.drive(conn, log=log, on_crossroad=show.crossroad)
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


def _floor_marked(where: str | VirtualFloor) -> bool:
    """True for the virtual floor with its crossroad marks (the default)."""
    return isinstance(where, VirtualFloor) and where.marked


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


def _list_tape_marks(the_map: Map, marks: MarkParams) -> None:
    """Say which tape marks the floor must carry, and how they are laid (stderr); the
    virtual floor of --sim lays them itself."""
    by_crossroad: dict[tuple[str, int], list[str]] = {}
    for name, count in sorted(the_map.arrival_marks.items()):
        key = (the_map.directed_paths[name].destination, count)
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
    """Live progress on the terminal: one line per crossroad, controller events between.

    Output that cannot be written stops the run (:meth:`StopSignals.trip`): EIO is a
    terminal gone with its SSH session, as SIGHUP says, EPIPE a reader that left."""

    def __init__(self, quiet: bool, verbose: bool) -> None:
        self.quiet = quiet
        self.verbose = verbose
        self.robot: OIRobot | None = None
        self.stop: StopSignals | None = None
        """Tripped when the output is lost (None: the output is not watched)."""
        self.times_s: list[float] = []
        """Stream time at each crossroad reached."""

    def header(self, mission: str, map_name: str, description: str) -> None:
        self._say(
            f"{mission}: map {map_name}, {description}\n"
            f"{'#':>3} {'time':>8}  {'at':<9} {'belief (top 3)':<40} {'decision':<14} truth"
        )

    def event(self, event: RobotEvent) -> None:
        if event.event.kind in _QUIET_EVENTS and not self.verbose:
            return
        note = event.event.detail or event.event.kind.value.replace("_", " ")
        self._say(f"    {event.time_s:7.2f}s  {note}")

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
        self._say(
            f"{report.index:>3} {time_s:7.2f}s  {at_name} {at_p:.2f}{'':<2} {belief:<40} "
            f"{what:<14} {truth}{notes}"
        )

    def summary(self, result: RunResult, log_file: str | None) -> None:
        acc = result.localization_accuracy
        self._say(
            f"outcome: {result.verdict} after {result.crossroads} crossroads, "
            f"{result.replans} replans, {result.localize_steps} localizing steps"
            + (f", localization accuracy {acc:.0%}" if acc is not None else "")
            + (f" ({result.detail})" if result.detail else "")
            + (f"\nwrote {log_file}" if log_file else "")
        )

    def _say(self, text: str) -> None:
        if self.quiet:
            return
        try:
            print(text, flush=True)
        except OSError as exc:
            self.quiet = True  # nothing more reaches anyone
            if self.stop is None:
                raise
            self.stop.trip(signal.SIGPIPE if isinstance(exc, BrokenPipeError) else signal.SIGHUP)


# -- record ----------------------------------------------------------------------------


def record_command(args: argparse.Namespace) -> int:
    """`roomba-dsl record`."""
    _check_sim_options(args)
    the_map: Map | None = None
    start = None
    if args.map:
        the_map = load_map(args.map)
        start = recording_start(the_map, args.path)
    elif args.sim:
        raise UsageError("record --sim needs --map: the virtual floor is made from the map")
    where = _robot_at(args, the_map, start)
    if the_map is not None and not args.json and not _floor_marked(where):
        arrives = the_map.directed_paths[args.path].destination
        blind = [b for b in blind_crossroads(the_map) if b.crossroad == arrives]
        _warn_blind(blind, the_map.name)
    _check_out_path(args.out)
    profile = load_profile(args.profile)
    show = _Display(args.json, verbose=False)
    # A stop signal raises StopRequest out of the drive; main gives it 130, 143 or 129.
    with StopSignals() as show.stop, _connect(args, where, profile, show.event) as conn:
        if not args.json:
            print(f"recording {args.path}: {conn.description}", flush=True)
        segment = record(conn.robot, args.path)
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

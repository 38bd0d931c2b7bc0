"""Mission commands: `compile`.

`roomba-dsl compile MISSION [--map MAP] [--json | --actions] [--plot FILE]` reads the mission, finds
its map (``--map`` wins over the mission's ``map`` statement; a clash is a warning),
compiles it and prints one line per step and the totals, the plan as JSON, or the
paper's action-code row; ``--plot`` also draws the route on the map. Exit 0
compiled, 1 the mission (or its map) is wrong, 2 a file cannot be read or no map was
given.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import sys
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

from roomba_dsl.cli.args import OUTPUT_FILE
from roomba_dsl.cli.json_text import dumps_indented
from roomba_dsl.cli.render import diagnostics_json, print_diagnostics
from roomba_dsl.errors import Diagnostic, DiagnosticsError
from roomba_dsl.mission.model import (
    DriveTask,
    EventKind,
    FollowTask,
    GoTask,
    Plan,
    PlanEvent,
    Step,
    Task,
    WaitTask,
)

if TYPE_CHECKING:
    from roomba_dsl.execute.legs import Outlook
    from roomba_dsl.map.model import Map
    from roomba_dsl.mission.load import CompiledMission


OUTLOOK_SECONDS = 1.5
"""Estimated CPU seconds of the closed-loop outlook above which `compile` skips it
(``--outlook`` forces it), so that a mid-size map compiles as fast as a large one."""
POLICY_S = 5e-6
"""CPU seconds a goal's policy takes per directed path (3,480 paths x 97 goals: 1.3 s;
440 x 64: 0.14 s; 39,608 x 1: 0.2-0.5 s)."""
DISTRIBUTION_S = 1.5e-5
"""CPU seconds the distribution of crossroads takes per directed path and leg, twice
(the outlook's, and the pilot's budget): 3,488 paths x 100 legs: 5.2 s; 440 x 100: 0.7 s."""


def register(top: Any, groups: dict[str, Any]) -> None:
    """Add the mission commands."""
    del groups
    p = top.add_parser(
        "compile",
        help="compile a mission into the action to take at every crossroad",
        description="Compile a mission script against its map: parse, check, plan the "
        "routes, and print the action at every crossroad. Exit 0 ok, 1 the mission is "
        "wrong, 2 a file cannot be read.",
    )
    p.add_argument("mission", metavar="MISSION", help="the .mission file")
    p.add_argument(
        "--map", metavar="MAP", help="the map file (wins over the mission's `map` statement)"
    )
    out = p.add_mutually_exclusive_group()
    out.add_argument("--json", action="store_true", help="print the plan (or the errors) as JSON")
    out.add_argument(
        "--actions",
        action="store_true",
        help="print only the action codes (1 forward, 2 back, 3 left, 4 right)",
    )
    p.add_argument(
        "--plot",
        type=OUTPUT_FILE,
        metavar="FILE",
        help="also draw the route on the map, with the step and action at each crossroad "
        "(PNG, SVG or PDF)",
    )
    p.add_argument(
        "--outlook",
        action="store_true",
        help="compute the closed-loop outlook (a policy per `go`) even where it is skipped "
        f"by default (estimated over {OUTLOOK_SECONDS:g} s: many goals on a large map)",
    )
    p.add_argument(
        "--strict",
        action="store_true",
        help="report crossroads the robot may not confirm on arrival (W501) as errors",
    )
    p.add_argument("--profile", metavar="FILE", help="robot profile YAML (default Roomba 521)")
    p.set_defaults(handler=_compile)


def _compile(args: argparse.Namespace) -> int:
    with _collector_paused():
        return _compile_and_print(args)


def _compile_and_print(args: argparse.Namespace) -> int:
    # Imported here so other commands start without the planner (numpy) and lark.
    from roomba_dsl.mission.load import compile_mission_file

    if args.plot:
        from roomba_dsl.viz import require_plotting

        require_plotting("--plot", args.plot)
    try:
        compiled = compile_mission_file(args.mission, args.map)
    except DiagnosticsError as exc:
        if not args.json:
            raise
        print(diagnostics_json(exc.diagnostics))
        return exc.exit_code
    plan = compiled.plan
    lookalikes = _lookalikes(compiled, args)
    warnings = (*compiled.warnings, *lookalikes)
    if args.strict and lookalikes:
        if args.json:
            print(diagnostics_json(warnings))
        else:
            print_diagnostics(warnings)
        return 1
    if args.plot:
        from roomba_dsl.viz.plan_plot import plot_plan

        plot_plan(compiled.the_map, plan, args.plot, title=args.mission)
        print(f"wrote {args.plot}", file=sys.stderr)  # stdout stays the plan
    skipped = _outlook_skipped(compiled.plan, compiled.the_map, forced=args.outlook)
    outlook = None if skipped else _outlook(compiled.plan, compiled.the_map)
    if args.json:
        doc = plan.to_json()
        doc["closed_loop"] = (
            None
            if outlook is None
            else {
                "expected_crossroads": round(outlook.expected_crossroads, 3),
                "budget_crossroads": outlook.budget,
                "p_done_within_budget": round(outlook.p_done_within_budget, 6),
            }
        )
        doc["closed_loop_skipped"] = skipped
        doc["mission"] = args.mission
        doc["map_file"] = compiled.map_file
        doc["warnings"] = [w.to_json() for w in warnings]
        print(dumps_indented(doc))
        return 0
    print_diagnostics(warnings)
    if args.actions:
        if plan.localize_first:
            print("the route is planned after localizing: no actions yet", file=sys.stderr)
        print(" ".join(str(a.code) for a in plan.actions))
        return 0
    _print_plan(plan, args.mission, compiled.map_file)
    if outlook is not None:
        print(
            f"closed loop: {outlook.expected_crossroads:.2f} crossroads expected (its policies, "
            f"every mis-turn paid for), gives up after {outlook.budget} crossroads, "
            f"p(done within)={outlook.p_done_within_budget:.6f}"
        )
    elif skipped:
        print(f"closed loop: {skipped}")
    return 0


@contextlib.contextmanager
def _collector_paused() -> Iterator[None]:
    """The cyclic collector off while a compile runs, and what it built moved to the
    oldest generation after (freeze, then unfreeze: no scan): the map and the plan are
    a million objects without cycles that the young generations' collections would
    scan, each once, for nothing (about 0.1 s of CPU for 100 goals on a
    10,000-crossroad map). The collector is left as it was found."""
    was_on = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        gc.unfreeze()
        if was_on:
            gc.enable()


def _lookalikes(compiled: CompiledMission, args: argparse.Namespace) -> list[Diagnostic]:
    """W501 for the crossroads the mission must confirm (errors with ``--strict``)."""
    from roomba_dsl.cli.lookalikes import check_lookalikes, mission_needs, mission_span
    from roomba_dsl.fileio import read_input_bytes
    from roomba_dsl.localize.profile import load_profile
    from roomba_dsl.map.yamlio import MAX_BYTES

    data = read_input_bytes(compiled.map_file, "map file", limit=MAX_BYTES + 1)
    found, _ = check_lookalikes(
        compiled.map_file,
        data,
        compiled.the_map,
        load_profile(args.profile),
        mission_needs(compiled.plan),
        strict=args.strict,
        anywhere_span=mission_span(compiled.plan),
        mission=True,
    )
    return found


def _outlook_skipped(plan: Plan, the_map: Map, *, forced: bool) -> str | None:
    """Why the outlook is not computed (None: it is): its estimated work, a policy per
    goal and the distribution over every leg, both in proportion to the map."""
    goals = len({step.goal for step in plan.steps if step.goal is not None})
    legs = sum(1 for task in plan.tasks if isinstance(task, GoTask))
    paths = len(the_map.directed_paths)
    seconds = paths * (goals * POLICY_S + legs * DISTRIBUTION_S)
    if forced or seconds <= OUTLOOK_SECONDS:
        return None
    return (
        f"outlook skipped: about {seconds:.1f} s of work ({paths:,} directed paths, "
        f"{goals} goals, {legs} `go` legs); --outlook computes it"
    )


def _outlook(plan: Plan, the_map: Map) -> Outlook | None:
    from roomba_dsl.execute.legs import closed_loop_outlook

    return closed_loop_outlook(plan, the_map)


def _print_plan(plan: Plan, mission: str, map_file: str) -> None:
    print(f"{mission}: map {plan.map_name} ({map_file}), optimizing {plan.cost.value}")
    if plan.localize_first:
        print("start unknown: the robot localizes first; then, planned from where it is:")
        for task in plan.tasks[1:]:
            print(f"  line {task.span.line}: {_describe(task)}")
        return
    if plan.start is not None:
        note = " (assumed: no `start`)" if plan.start_assumed else ""
        print(f"start: arriving on {plan.start}{note}")
    rows: list[tuple[str, ...] | str] = []
    for item in plan.timeline():
        if isinstance(item, Step):
            rows.append(_step_row(item))
        else:
            rows.append(_event_text(item))
    widths = [max((len(r[i]) for r in rows if isinstance(r, tuple)), default=0) for i in range(5)]
    for row in rows:
        if isinstance(row, str):
            print(f"  {row}")
        else:
            print(
                "  "
                + "  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip()
            )
    steps = len(plan.steps)
    print(
        f"{steps} step{'s' if steps != 1 else ''}, {plan.length_m:.2f} m, "
        f"p_success={plan.p_success_text} (every turn as planned, open loop)"
    )


def _step_row(step: Step) -> tuple[str, ...]:
    return (
        step.crossroad,
        f"arrive {step.arrive_on}",
        f"{step.action.word} ({step.action.code})",
        f"depart {step.depart_on}",
        f"p={step.p:.2f}",
    )


def _event_text(event: PlanEvent) -> str:
    if event.kind is EventKind.WAIT:
        return f"wait {event.seconds:g} s"
    return str(event.kind.value)


def _describe(task: Task) -> str:
    if isinstance(task, GoTask):
        goal = task.goal
        text = f"go to {goal.crossroad}"
        if goal.via:
            text += " via " + ", ".join(goal.via)
        if goal.avoid:
            text += " avoid " + ", ".join(goal.avoid.names())
        return text + f" (optimize {goal.cost.value})"
    match task:
        case FollowTask(paths=paths):
            return "follow " + " ".join(paths)
        case DriveTask(actions=actions):
            return "drive " + " ".join(a.word for a in actions)
        case WaitTask(seconds=seconds):
            return f"wait {seconds:g} s"
    return type(task).__name__.removesuffix("Task").lower()

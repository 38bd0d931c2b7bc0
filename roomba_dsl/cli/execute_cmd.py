"""`roomba-dsl dry-run`: a mission on the simulated robot, once (a readable log) or many
times (Monte Carlo), closed loop or open loop."""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING, Any

from roomba_dsl.cli.args import OUTPUT_FILE, SEED, FloatRange, IntRange
from roomba_dsl.cli.dryrun_trials import monte_carlo, require_cluster
from roomba_dsl.cli.render import (
    belief_text,
    decision_notes,
    decision_text,
    print_diagnostics,
    warn_kept_partial,
)
from roomba_dsl.errors import Diagnostic, MissionError, Span, UsageError

if TYPE_CHECKING:
    from roomba_dsl.execute.dryrun import DryRun
    from roomba_dsl.execute.result import CrossroadReport
    from roomba_dsl.execute.triplog import TripLogWriter
    from roomba_dsl.mission.load import CompiledMission


MAX_TRIALS = 1_000_000
"""The most trials one dry-run takes: 10-20 minutes on two cores (10,000 take about
5 s); the 95 % interval of a success rate is then within 0.1 %."""
TRIALS = IntRange(1, MAX_TRIALS, hint="10,000 trials give a success rate to about 1 %")
CONNECT_TIMEOUT_S = 10.0
"""How long --cluster tries to reach the scheduler, and waits for its first worker,
before saying so: a mistyped address fails in seconds, not in Dask's default 30 s."""
CONNECT_TIMEOUT = FloatRange(0, 3600, low_included=False, hint="e.g. 30 for a slow network")


def register(top: Any, groups: dict[str, Any]) -> None:
    """Add `dry-run`."""
    del groups
    p = top.add_parser(
        "dry-run",
        help="run a mission on the simulated robot (once, or --trials N Monte Carlo)",
        description="Compile a mission and run it on the topological simulator: turns "
        "drawn from the map's reliability table, noisy odometry, the Bayes filter and "
        "replanning of the real executor. Exit 0 when it succeeded (Monte Carlo: always, "
        "the figures are the result), 1 when the mission is wrong or the single trial "
        "failed, 2 for usage errors, 130 when interrupted. Several missions: the same "
        "trials of each, a row (a JSON object) per mission.",
    )
    p.add_argument("missions", nargs="+", metavar="MISSION", help="one or more .mission files")
    p.add_argument("--map", metavar="MAP", help="the map file (wins over each mission's own `map`)")
    p.add_argument(
        "--seed", type=SEED, default=0, metavar="N", help="seed of the first trial (default 0)"
    )
    p.add_argument(
        "--trials",
        type=TRIALS,
        default=1,
        metavar="N",
        help=f"number of trials (default 1, at most {MAX_TRIALS:,})",
    )
    p.add_argument(
        "--open-loop",
        action="store_true",
        help="run the plan blind: no belief checks, no replanning (paper Sec. 5)",
    )
    p.add_argument(
        "--perfect-turns",
        action="store_true",
        help="the robot always takes the commanded turn (odometry still drifts)",
    )
    p.add_argument("--perfect-odometry", action="store_true", help="no odometry noise")
    p.add_argument("--profile", metavar="FILE", help="robot profile YAML (default Roomba 521)")
    p.add_argument(
        "--plot",
        type=OUTPUT_FILE,
        metavar="FILE",
        help="draw the trial (or the histogram) to PNG/SVG",
    )
    p.add_argument("--log", metavar="FILE", help="write the single trial's trip log (JSONL)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument(
        "--cluster",
        metavar="ADDRESS",
        help="run the trials on the Dask cluster whose scheduler is at ADDRESS "
        "(e.g. tcp://host:8786); needs roomba-dsl[cluster] here and on the workers",
    )
    p.add_argument(
        "--connect-timeout",
        type=CONNECT_TIMEOUT,
        default=CONNECT_TIMEOUT_S,
        metavar="S",
        help=f"--cluster: seconds to reach the scheduler and a worker "
        f"(default {CONNECT_TIMEOUT_S:g})",
    )
    p.set_defaults(handler=_dry_run)


def _dry_run(args: argparse.Namespace) -> int:
    _check_options(args)
    # Imported here: every other command starts faster without the planner, the
    # filter and the simulator (lark and numpy are most of the start-up).
    from roomba_dsl.mission.load import compile_mission_file

    compiled = [compile_mission_file(mission, args.map) for mission in args.missions]
    runs = [(m, _prepare(args, m, c)) for m, c in zip(args.missions, compiled, strict=True)]
    if len(runs) == 1 and args.trials == 1 and not args.cluster:
        return _single(args, *runs[0], compiled[0].map_file)
    return monte_carlo(args, runs)


def _check_options(args: argparse.Namespace) -> None:
    """Usage errors and output paths, before any mission is read or trial run."""
    several = len(args.missions) > 1
    if args.cluster and args.trials == 1 and not several:
        raise UsageError(
            "--cluster shares out Monte Carlo trials", hint="add --trials N, e.g. --trials 10000"
        )
    if args.log and args.trials > 1:
        raise UsageError("--log writes one trial's trip log", hint="drop --trials or --log")
    if args.log and several:
        raise UsageError("--log writes one mission's trip log", hint="give one mission")
    if args.plot and several:
        raise UsageError("--plot draws one mission", hint="give one mission, or drop --plot")
    if args.log:
        from roomba_dsl.execute.triplog import check_log_path

        check_log_path(args.log)  # before the trial: it must not end in a failed rename
    if args.plot:
        from roomba_dsl.viz import require_plotting

        require_plotting("--plot", args.plot)
    if args.cluster:
        require_cluster()


def _prepare(args: argparse.Namespace, mission: str, compiled: CompiledMission) -> DryRun:
    """``compiled`` set up for the simulator with the options; its warnings printed.
    Raises MissionError (E308) when it drives nowhere."""
    from roomba_dsl.execute.dryrun import DryRun
    from roomba_dsl.localize.profile import load_profile
    from roomba_dsl.mission.model import DRIVING_TASKS
    from roomba_dsl.sim.noise import NoiseModel

    if not any(isinstance(task, DRIVING_TASKS) for task in compiled.plan.tasks):
        raise MissionError(
            [
                Diagnostic(
                    "E308",
                    "the mission has nothing to drive",
                    Span(mission, 1, 1),
                    "add a `go`, `follow` or `drive` statement",
                )
            ]
        )
    if not args.json:
        print_diagnostics(compiled.warnings)
    noise = NoiseModel.noiseless() if args.perfect_odometry else NoiseModel()
    return DryRun.prepare(
        compiled.plan,
        compiled.the_map,
        load_profile(args.profile),
        open_loop=args.open_loop,
        noise=noise,
        perfect_turns=args.perfect_turns,
    )


def _single(args: argparse.Namespace, mission: str, run: DryRun, map_file: str) -> int:
    from roomba_dsl.execute.triplog import TripLogWriter

    log = TripLogWriter(args.log) if args.log else None
    if log:
        warn_kept_partial(log)
        # The record `run --log` writes too: localize warns when given another map.
        log.event("run", mission=mission, map=map_file, robot="dry-run", seed=args.seed)
    try:
        return _single_logged(args, mission, run, log)
    finally:
        if log:
            log.abort()  # a no-op after close(); keeps FILE.partial if the run broke


def _single_logged(
    args: argparse.Namespace, mission: str, run: DryRun, log: TripLogWriter | None
) -> int:
    show = None if args.json else _print_crossroad
    if show:
        mode = "open loop" if args.open_loop else "closed loop"
        print(f"{mission}: one trial, seed {args.seed}, {mode}, map {run.the_map.name}")
        print(f"{'#':>3}  {'true path':<10} {'real turn':<9} {'belief (top 3)':<44} decision")
    result = run.trial(
        args.seed,
        log=log,
        on_crossroad=show,
        keep_samples=bool(args.plot),
    )
    if log:
        log.close(result.verdict)
    if args.plot:
        from roomba_dsl.viz.trip_plot import plot_trial

        plot_trial(
            run.the_map,
            result,
            args.plot,
            title=f"{mission} (seed {args.seed})",
            arrive_confidence=None if args.open_loop else run.config.arrive_confidence,
        )
    if args.json:
        print(json.dumps(result.to_json(), indent=2))
    else:
        acc = result.localization_accuracy
        if result.drift_m is not None:
            print(f"odometry drift at the end: {result.drift_m:.2f} m")
        print(
            f"outcome: {result.verdict} after {result.crossroads} crossroads, "
            f"{result.replans} replans, {result.localize_steps} localizing steps"
            + (f", localization accuracy {acc:.0%}" if acc is not None else "")
        )
        if result.detail:
            print(result.detail)
        if args.plot:
            print(f"wrote {args.plot}")
        if args.log:
            print(f"wrote {args.log}")
    return 0 if result.truly_succeeded else 1


def _print_crossroad(report: CrossroadReport) -> None:
    belief = belief_text(report.top)
    decision = report.decision
    what = decision_text(decision.action, decision.outcome.value if decision.outcome else None)
    notes = decision_notes(decision)
    turn = report.true_turn or "-"
    print(f"{report.index:>3}  {report.true_path or '?':<10} {turn:<9} {belief:<44} {what}{notes}")

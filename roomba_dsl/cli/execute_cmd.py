"""`roomba-dsl dry-run`: a mission on the simulated robot, once (a readable log) or many
times (Monte Carlo), closed loop or open loop."""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import TYPE_CHECKING, Any

from roomba_dsl.cli.args import OUTPUT_FILE, SEED, IntRange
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
    from roomba_dsl.execute.stats import Summary
    from roomba_dsl.execute.triplog import TripLogWriter


MAX_TRIALS = 1_000_000
"""The most trials one dry-run takes: 10-20 minutes on two cores (10,000 take about
5 s); the 95 % interval of a success rate is then within 0.1 %."""
TRIALS = IntRange(1, MAX_TRIALS, hint="10,000 trials give a success rate to about 1 %")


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
        "failed, 2 for usage errors, 130 when interrupted.",
    )
    p.add_argument("mission", metavar="MISSION")
    p.add_argument("--map", metavar="MAP", help="the map file (wins over the mission's)")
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
    p.set_defaults(handler=_dry_run)


def _dry_run(args: argparse.Namespace) -> int:
    # Imported here: every other command starts faster without the planner, the
    # filter and the simulator (lark and numpy are most of the start-up).
    from roomba_dsl.execute.dryrun import DryRun
    from roomba_dsl.localize.profile import load_profile
    from roomba_dsl.mission.load import compile_mission_file
    from roomba_dsl.mission.model import DRIVING_TASKS
    from roomba_dsl.sim.noise import NoiseModel

    if args.log and args.trials > 1:
        raise UsageError("--log writes one trial's trip log", hint="drop --trials or --log")
    if args.log:
        from roomba_dsl.execute.triplog import check_log_path

        check_log_path(args.log)  # before the trial: it must not end in a failed rename
    if args.plot:
        from roomba_dsl.viz import require_plotting

        require_plotting("--plot", args.plot)
    compiled = compile_mission_file(args.mission, args.map)
    if not any(isinstance(task, DRIVING_TASKS) for task in compiled.plan.tasks):
        raise MissionError(
            [
                Diagnostic(
                    "E308",
                    "the mission has nothing to drive",
                    Span(args.mission, 1, 1),
                    "add a `go`, `follow` or `drive` statement",
                )
            ]
        )
    if not args.json:
        print_diagnostics(compiled.warnings)
    noise = NoiseModel.noiseless() if args.perfect_odometry else NoiseModel()
    run = DryRun.prepare(
        compiled.plan,
        compiled.the_map,
        load_profile(args.profile),
        open_loop=args.open_loop,
        noise=noise,
        perfect_turns=args.perfect_turns,
    )
    if args.trials == 1:
        return _single(args, run, compiled.map_file)
    return _monte_carlo(args, run)


def _single(args: argparse.Namespace, run: DryRun, map_file: str) -> int:
    from roomba_dsl.execute.triplog import TripLogWriter

    log = TripLogWriter(args.log) if args.log else None
    if log:
        warn_kept_partial(log)
        # The record `run --log` writes too: localize warns when given another map.
        log.event("run", mission=args.mission, map=map_file, robot="dry-run", seed=args.seed)
    try:
        return _single_logged(args, run, log)
    finally:
        if log:
            log.abort()  # a no-op after close(); keeps FILE.partial if the run broke


def _single_logged(args: argparse.Namespace, run: DryRun, log: TripLogWriter | None) -> int:
    show = None if args.json else _print_crossroad
    if show:
        mode = "open loop" if args.open_loop else "closed loop"
        print(f"{args.mission}: one trial, seed {args.seed}, {mode}, map {run.the_map.name}")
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
            title=f"{args.mission} (seed {args.seed})",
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


class _Progress:
    """A progress bar on stderr, when stderr is a terminal."""

    def __init__(self) -> None:
        self.enabled = sys.stderr.isatty()
        self.last = 0.0
        self.start = time.monotonic()

    def __call__(self, done: int, total: int) -> None:
        now = time.monotonic()
        if not self.enabled or (now - self.last < 0.1 and done < total):
            return
        self.last = now
        width = 30
        filled = int(width * done / total)
        rate = done / max(now - self.start, 1e-9)
        sys.stderr.write(
            f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} trials ({rate:.0f}/s)"
        )
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _monte_carlo(args: argparse.Namespace, run: DryRun) -> int:
    progress = _Progress()
    summary, complete = run.trials(args.trials, args.seed, progress=progress)
    if progress.enabled and not complete:
        sys.stderr.write("\n")
    if args.plot:
        from roomba_dsl.viz.trip_plot import plot_histogram

        plot_histogram(summary, args.plot, title=f"{args.mission}: {summary.trials} trials")
    if args.json:
        doc = summary.to_json()
        doc["complete"] = complete
        doc["open_loop"] = args.open_loop
        print(json.dumps(doc, indent=2))
    else:
        _print_summary(args, summary, complete)
    return 0 if complete else 130


def _print_summary(args: argparse.Namespace, s: Summary, complete: bool) -> None:
    mode = "open loop" if args.open_loop else "closed loop"
    note = "" if complete else f" (interrupted: {s.trials} of {args.trials} trials)"
    seeds = f"{args.seed}..{args.seed + s.trials - 1}"
    print(f"{args.mission}: {s.trials} trials, {mode}, seeds {seeds}{note}")
    ci = f"{s.ci95[0]:.2%} .. {s.ci95[1]:.2%}"
    print(f"  success rate          {s.success_rate:.2%}  (95% CI {ci})")
    print(f"  crossroads driven     mean {s.mean_crossroads:.2f}, max {s.max_crossroads}")
    print(f"  replans per trial     {s.replans_per_trial:.2f}")
    print(f"  localizing steps      {s.localize_steps_per_trial:.2f} per trial")
    if s.localization_accuracy is not None:
        print(f"  localization accuracy {s.localization_accuracy:.2%} of crossroads")
    if s.drift_mean_m is not None and s.drift_p90_m is not None:
        drift = f"mean {s.drift_mean_m:.2f} m, 90th percentile {s.drift_p90_m:.2f} m"
        print(f"  odometry drift at end {drift}")
    outcomes = ", ".join(f"{k} {v}" for k, v in s.outcomes.items())
    print(f"  outcomes              {outcomes}")
    if args.plot:
        print(f"wrote {args.plot}")

"""The Monte Carlo side of `dry-run`: the trials of one or several missions, on this
machine or on a Dask cluster (``--cluster``), with a progress bar, then one mission's
summary or a table with a row per mission (``--json``: today's object, or a list of
them, each with its ``"mission"``)."""

from __future__ import annotations

import argparse
import importlib.util
import json
from collections.abc import Sequence
from typing import TYPE_CHECKING

from roomba_dsl.cli.progress import Progress
from roomba_dsl.errors import UsageError

if TYPE_CHECKING:
    from roomba_dsl.execute.dryrun import DryRun
    from roomba_dsl.execute.stats import Summary
    from roomba_dsl.execute.sweep import MissionSummary


def require_cluster() -> None:
    """Raise UsageError unless Dask distributed (the ``[cluster]`` extra) is installed:
    checked before any work, like the plotting extra."""
    if importlib.util.find_spec("distributed") is None:
        raise UsageError(
            "--cluster needs Dask distributed, which is not installed",
            hint="pip install 'roomba-dsl[cluster]' (on this machine and on every worker)",
        )


def monte_carlo(args: argparse.Namespace, runs: Sequence[tuple[str, DryRun]]) -> int:
    """Run ``args.trials`` trials of each mission, print what ran; 0, or 130 after Ctrl-C."""
    progress = Progress()
    bar = progress.trials
    if args.cluster:
        from roomba_dsl.execute.cluster import sweep_on_cluster

        done = sweep_on_cluster(
            args.cluster,
            runs,
            args.trials,
            args.seed,
            bar,
            connect_timeout_s=args.connect_timeout,
        )
    else:
        from roomba_dsl.execute.sweep import sweep_here

        done = sweep_here(runs, args.trials, args.seed, bar)
    complete = len(done) == len(runs) and all(part.complete for part in done)
    progress.done()  # the bar of an interrupted sweep
    if args.plot:  # one mission only (checked before the trials)
        from roomba_dsl.viz.trip_plot import plot_histogram

        s = done[0].summary
        plot_histogram(s, args.plot, title=f"{done[0].mission}: {s.trials} trials")
    if args.json:
        docs = [_doc(args, part) for part in done]
        print(json.dumps(docs[0] if len(runs) == 1 else docs, indent=2))
    elif len(runs) == 1:
        _print_summary(args, done[0].mission, done[0].summary, complete)
    else:
        _print_table(args, done, [name for name, _ in runs])
    return 0 if complete else 130


def _doc(args: argparse.Namespace, part: MissionSummary) -> dict[str, object]:
    doc = part.summary.to_json()
    doc["complete"] = part.complete
    doc["open_loop"] = args.open_loop
    return doc if len(args.missions) == 1 else {"mission": part.mission, **doc}


def _print_summary(args: argparse.Namespace, mission: str, s: Summary, complete: bool) -> None:
    mode = "open loop" if args.open_loop else "closed loop"
    note = "" if complete else f" (interrupted: {s.trials} of {args.trials} trials)"
    seeds = f"{args.seed}..{args.seed + s.trials - 1}"
    print(f"{mission}: {s.trials} trials, {mode}, seeds {seeds}{note}")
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


_COLUMNS = ("trials", "success", "95% CI", "crossroads", "replans", "accuracy", "outcomes")


def _print_table(
    args: argparse.Namespace, done: Sequence[MissionSummary], asked: list[str]
) -> None:
    """A row per mission that ran; after a Ctrl-C, which trials and missions did not."""
    mode = "open loop" if args.open_loop else "closed loop"
    last = args.seed + args.trials - 1
    print(f"{len(asked)} missions, {args.trials} trials each, {mode}, seeds {args.seed}..{last}")
    rows = [[part.mission, *_cells(part.summary)] for part in done]
    header = ["mission", *_COLUMNS]
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(len(header) - 1)]
    for row in [header, *rows]:
        cells = [row[0].ljust(widths[0])]
        cells += [cell.rjust(width) for cell, width in zip(row[1:-1], widths[1:], strict=True)]
        print("  ".join([*cells, row[-1]]).rstrip())
    cut = [f"{p.mission} ({p.summary.trials} of {args.trials})" for p in done if not p.complete]
    ran = {part.mission for part in done}
    skipped = [name for name in asked if name not in ran]
    if cut or skipped:
        print("interrupted: " + "; ".join([*cut, *(f"{name} not run" for name in skipped)]))


def _cells(s: Summary) -> list[str]:
    accuracy = "-" if s.localization_accuracy is None else f"{s.localization_accuracy:.2%}"
    return [
        str(s.trials),
        f"{s.success_rate:.2%}",
        f"{s.ci95[0]:.2%}..{s.ci95[1]:.2%}",
        f"{s.mean_crossroads:.2f}",
        f"{s.replans_per_trial:.2f}",
        accuracy,
        ", ".join(f"{k} {v}" for k, v in s.outcomes.items()),
    ]

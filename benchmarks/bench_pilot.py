"""Figure: the pilot's per-crossroad decision cost in the closed loop (issue 14).

What every driver pays at every crossroad of every trial besides the filter and the
robot: :func:`roomba_dsl.execute.step.crossroad` (the pilot decides from the belief,
the trip records it). Two missions, as the dry-run figures use them:

- ``paper-table3.mission`` (a `follow` chain on the paper's map);
- a 10-goal `go` mission on a generated grid, seeded as benchmarks/bench_scaling.py
  builds it (its legs act through their policies).

Seeded single trials (:meth:`DryRun.trial` with reports, not timed) give each
crossroad's belief and true path. Those crossroads are replayed through ``crossroad``
from the first state, and each decision is checked against the recorded one (the
replay decides exactly what the trial decided). Each repeat takes a fresh pilot: the
policies solved once, but what it memoizes of them and of routes read afresh. Prints
the median and range of CPU microseconds per crossroad over the repeats: a first pass
(the worst case), and the same crossroads again through the same pilot (a long dry-run
meets mostly paths its pilot has met before). The beliefs are made before timing, so
the figure leaves out making them (:class:`Belief`).

    .venv/bin/python benchmarks/bench_pilot.py [--grid 100] [--repeats 7]
        [--paper-trials 300] [--grid-trials 6]

Measured (CPU, median of 7 repeats, two runs each, load 4-7 on 2 cores; "before" is
main 9f54009 under the same script, ``PYTHONPATH`` on an export of it): paper-table3
5.66 and 5.94 µs before, 4.30-4.77 µs after; 10 goals on 100x100, 10.7 and 9.7 µs
before, 4.5 µs again after (6.7-7.0 µs on the first pass, which reads each policy
move once).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

from bench_scaling import _goals as mission_text  # the very mission it dry-runs

from roomba_dsl.execute.acting import LegPolicy
from roomba_dsl.execute.dryrun import DryRun
from roomba_dsl.execute.legs import make_replanner
from roomba_dsl.execute.pilot import Belief, Decision, Pilot
from roomba_dsl.execute.result import RunResult
from roomba_dsl.execute.step import Trip, crossroad
from roomba_dsl.localize.profile import load_profile
from roomba_dsl.map.generate import generate_grid
from roomba_dsl.map.load import map_from_document
from roomba_dsl.map.yamlio import dump_yaml
from roomba_dsl.mission.load import compile_mission_file

ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True, slots=True)
class Recorded:
    """One trial's crossroads as the pilot met them, and what it decided."""

    beliefs: tuple[Belief, ...]
    true_paths: tuple[str | None, ...]
    decisions: tuple[Decision, ...]

    @classmethod
    def of(cls, result: RunResult) -> Recorded:
        reports = result.reports
        return cls(
            tuple(
                Belief(r.top[0][0], r.top[0][1], r.top_crossroads[0][0], r.top_crossroads[0][1])
                for r in reports
            ),
            tuple(r.true_path for r in reports),
            tuple(r.decision for r in reports),
        )


def _fresh_pilot(run: DryRun) -> Pilot:
    """``run``'s pilot with nothing learnt: its `go` legs' policies (solved once) read
    afresh (:class:`LegPolicy` keeps the answers it has read), a new replanner (it
    memoizes its routes)."""
    legs = tuple(
        replace(leg, policy=LegPolicy(leg.policy.policy)) if leg.policy else leg for leg in run.legs
    )
    return Pilot(legs, run.the_map, make_replanner(run.the_map), run.config)


def _replay(pilot: Pilot, run: DryRun, trials: list[Recorded]) -> tuple[float, float]:
    """Every recorded crossroad through ``pilot``: (wall s, CPU s)."""
    first = run.first_state()
    wall, cpu = time.perf_counter(), time.process_time()
    for trial in trials:
        trip = Trip(first)
        for belief, true_path in zip(trial.beliefs, trial.true_paths, strict=True):
            crossroad(pilot, trip, belief, true_path)
    return time.perf_counter() - wall, time.process_time() - cpu


def _check(run: DryRun, trials: list[Recorded]) -> None:
    """The replay decides what each trial decided, crossroad by crossroad."""
    pilot = _fresh_pilot(run)
    for trial in trials:
        trip = Trip(run.first_state())
        for belief, true_path, want in zip(
            trial.beliefs, trial.true_paths, trial.decisions, strict=True
        ):
            got = crossroad(pilot, trip, belief, true_path)
            if got != want:
                raise SystemExit(f"replay decided {got}, the trial {want}")


def _line(what: str, us: list[float]) -> str:
    return f"{what} {statistics.median(us):.2f} us ({min(us):.2f}-{max(us):.2f})"


def measure(name: str, run: DryRun, seeds: range, repeats: int) -> None:
    recorded_at = time.perf_counter()
    trials = [Recorded.of(run.trial(seed, keep_reports=True)) for seed in seeds]
    recorded_s = time.perf_counter() - recorded_at
    _check(run, trials)
    count = sum(len(trial.beliefs) for trial in trials)
    times: dict[str, list[float]] = {"cold": [], "warm": []}
    for _ in range(repeats):
        pilot = _fresh_pilot(run)
        for kind in times:  # the same pilot again: what it has read, it has
            _, cpu_s = _replay(pilot, run, trials)
            times[kind].append(cpu_s / count * 1e6)
    print(
        f"{name}: {len(trials)} trials, {count} crossroads "
        f"[recorded in {recorded_s:.1f} s, not timed]\n"
        f"  decision per crossroad, cpu: {_line('first pass', times['cold'])}, "
        f"{_line('again', times['warm'])}",
        flush=True,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", type=int, default=100, help="grid side (0: skip)")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--paper-trials", type=int, default=300)
    parser.add_argument("--grid-trials", type=int, default=6)
    args = parser.parse_args(argv)
    print("command: .venv/bin/python benchmarks/bench_pilot.py " + " ".join(sys.argv[1:]))
    profile = load_profile()
    paper = compile_mission_file(str(ROOT / "examples/missions/paper-table3.mission"), None)
    run = DryRun.prepare(paper.plan, paper.the_map, profile)
    measure("paper-table3.mission", run, range(args.paper_trials), args.repeats)
    if args.grid:
        size = args.grid
        with tempfile.TemporaryDirectory() as tmp:
            grid = Path(tmp) / f"grid{size}.yaml"
            document = generate_grid(size, size, seed=0)
            grid.write_text(dump_yaml(document))
            mission = Path(tmp) / f"goals10-{size}.mission"
            mission.write_text(mission_text(map_from_document(document), 10))
            compiled = compile_mission_file(str(mission), str(grid))
        run = DryRun.prepare(compiled.plan, compiled.the_map, profile)
        measure(f"10 goals, {size}x{size}", run, range(args.grid_trials), args.repeats)
    print(
        f"(median, min-max of {args.repeats} repeats; load average "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

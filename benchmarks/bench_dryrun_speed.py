"""Figure: how fast `dry-run --trials N` runs (issue 6: 10,000 trials of a 12-crossroad
mission on the paper map in under 10 s).

The mission is examples/missions/paper-table3.mission (start on d2, follow 11 paths:
12 crossroads planned; closed loop drives about 19 per trial because of mis-turns).
Timed: `DryRun.trials` (the lock-step Monte Carlo), closed and open loop, in one process
and split over two worker processes; median wall time of ``--repeats`` runs, trials per
second and crossroad steps (trials x crossroads driven) per second, and the median CPU
time of the run (this process and its workers): on a shared machine the wall time is
mostly the other load, the CPU time mostly the run's own work. Compiling the
mission and building the filter are timed apart (once per run of the command). With
``--cli`` also the whole command, `roomba-dsl dry-run ... --trials N --json`, start-up
included.

Issue 14's target is 3 s for the closed loop on this 2-core machine. Measured (load
average 2-3, medians of 3): closed loop 4.92 s on two workers (9.62 s CPU), 9.64 s in
one process; open loop 3.80 s and 5.87 s; the whole command 5.77 s closed, 4.07 s open.
Before issue 14's changes (quiet machine): 5.10 s (10.07 s CPU), 9.59 s; 3.53 s, 6.03 s.
At a load average of 4.4: 10.51 s CPU on two workers (16.9 s wall), 9.94 s CPU in
one process; open loop 5.99 s and 5.57 s CPU.

    python benchmarks/bench_dryrun_speed.py [--trials 10000] [--repeats 3] [--cli]
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

from roomba_dsl.execute.dryrun import DryRun
from roomba_dsl.localize.profile import load_profile
from roomba_dsl.mission.load import compile_mission_file

ROOT = Path(__file__).resolve().parent.parent
MISSION = ROOT / "examples" / "missions" / "paper-table3.mission"


def _cpu_s() -> float:
    """CPU seconds so far of this process and its finished children (the workers)."""
    own, children = (
        resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
    )
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=10_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cli", action="store_true", help="also time the whole command")
    args = parser.parse_args()
    cli = " --cli" if args.cli else ""
    print(
        f"command: python benchmarks/bench_dryrun_speed.py --trials {args.trials} "
        f"--repeats {args.repeats}{cli}"
    )
    started = time.perf_counter()
    compiled = compile_mission_file(str(MISSION), None)
    profile = load_profile()
    runs = {
        loop: DryRun.prepare(compiled.plan, compiled.the_map, profile, open_loop=loop == "open")
        for loop in ("closed", "open")
    }
    print(
        f"{MISSION.name}: {len(compiled.plan.steps) + 1} crossroads planned; compile and "
        f"prepare both loops: {time.perf_counter() - started:.2f} s"
    )
    print(
        f"{'loop':<7} {'workers':>7} {'wall s (median)':>16} {'runs':>22} "
        f"{'trials/s':>9} {'steps/s':>9} {'cpu s':>6} {'crossroads':>10} {'success':>8}"
    )
    for loop, run in runs.items():
        for workers in (1, 2):
            walls, cpus = [], []
            for _ in range(args.repeats):
                started, cpu_started = time.perf_counter(), _cpu_s()
                summary, _ = run.trials(args.trials, 0, workers=workers)
                walls.append(time.perf_counter() - started)
                cpus.append(_cpu_s() - cpu_started)
            wall = statistics.median(walls)
            steps = sum(summary.crossroads)
            shown = " ".join(f"{w:.2f}" for w in walls)
            print(
                f"{loop:<7} {workers:>7} {wall:>16.2f} {shown:>22} {args.trials / wall:>9.0f} "
                f"{steps / wall:>9.0f} {statistics.median(cpus):>6.2f} "
                f"{summary.mean_crossroads:>10.2f} "
                f"{summary.success_rate:>8.2%}"
            )
    if args.cli:
        for loop in ("closed", "open"):
            command = [
                sys.executable,
                "-m",
                "roomba_dsl",
                "dry-run",
                str(MISSION.relative_to(ROOT)),
                "--trials",
                str(args.trials),
                "--json",
                *(["--open-loop"] if loop == "open" else []),
            ]
            walls = []
            for _ in range(args.repeats):
                started = time.perf_counter()
                subprocess.run(command, cwd=ROOT, check=True, capture_output=True)
                walls.append(time.perf_counter() - started)
            shown = " ".join(f"{w:.2f}" for w in walls)
            print(
                f"whole command, {loop} loop: {statistics.median(walls):.2f} s median "
                f"({shown}): roomba-dsl dry-run {MISSION.relative_to(ROOT)} --trials "
                f"{args.trials} --json{' --open-loop' if loop == 'open' else ''}"
            )


if __name__ == "__main__":
    main()

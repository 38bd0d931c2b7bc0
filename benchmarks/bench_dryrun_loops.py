"""Figure: open-loop versus closed-loop success of example missions (issue 6).

1,000 trials each (seeds 0..999) on the topological simulator with the paper's Table 1
turns and the calibrated odometry noise: the paper's map (paper-rounds: 6 crossroads
planned; paper-table3: the 12-path drive of the paper's Table 3) and the warehouse
delivery. Target: closed loop >= 99% where open loop is near the product of the step
reliabilities (the plan's p_success).

    python benchmarks/bench_dryrun_loops.py [--trials 1000]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from roomba_dsl.execute.dryrun import DryRun
from roomba_dsl.localize.profile import load_profile
from roomba_dsl.mission.load import compile_mission_file

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ("paper-rounds.mission", "paper-table3.mission", "deliver.mission")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--trials", type=int, default=1000)
    args = parser.parse_args()
    print(f"command: python benchmarks/bench_dryrun_loops.py --trials {args.trials}")
    profile = load_profile()
    header = (
        f"{'mission':<22} {'steps':>5} {'p_success':>9}  {'open loop':>22}  "
        f"{'closed loop':>22}  {'crossroads':>10}  {'replans':>7}  {'s':>5}"
    )
    print(header)
    for name in MISSIONS:
        compiled = compile_mission_file(str(ROOT / "examples" / "missions" / name), None)
        row = []
        start = time.perf_counter()
        for open_loop in (True, False):
            run = DryRun.prepare(compiled.plan, compiled.the_map, profile, open_loop=open_loop)
            summary, _ = run.trials(args.trials, 0)
            row.append(summary)
        elapsed = time.perf_counter() - start
        opened, closed = row
        print(
            f"{name:<22} {len(compiled.plan.steps):>5} {compiled.plan.p_success:>9.3f}  "
            f"{opened.success_rate:>7.1%} [{opened.ci95[0]:.1%}-{opened.ci95[1]:.1%}]  "
            f"{closed.success_rate:>7.1%} [{closed.ci95[0]:.1%}-{closed.ci95[1]:.1%}]  "
            f"{closed.mean_crossroads:>10.2f}  {closed.replans_per_trial:>7.2f}  {elapsed:>5.1f}"
        )
        print(
            f"{'':<22} closed-loop outcomes: {closed.outcomes}; localization accuracy "
            f"{closed.localization_accuracy:.2%}"
        )


if __name__ == "__main__":
    main()

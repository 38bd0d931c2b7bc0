"""Does the Bayes filter believe the line follower's odometry? Missions on the virtual floor.

Runs each mission --seeds times (seeds 0, 1, ...) with the closed-loop executor on an
OIRobot driving the virtual Roomba in lock step (VirtualPort: the device in this
process, deterministic), and reports the runs that succeeded, p(true path) at every
crossroad after the first (whose segment is a part of a path: the robot starts on it),
and the shape cost J of the true path against the map's reference (the likelihood's
gate is the profile's ``gate_m``).

Run:

    .venv/bin/python benchmarks/bench_robot_localize.py [--seeds 10] [MISSION ...]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from roomba_dsl.execute.dryrun import make_replanner
from roomba_dsl.execute.executor import execute
from roomba_dsl.execute.legs import legs_from_plan
from roomba_dsl.localize.bayes import Localizer
from roomba_dsl.localize.profile import load_profile
from roomba_dsl.mission.load import compile_mission_file
from roomba_dsl.sim.device import default_start
from roomba_dsl.sim.lockstep import lockstep_robot
from roomba_dsl.sim.scenario import Scenario

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = [
    str(ROOT / "examples" / "missions" / f"{name}.mission")
    for name in ("paper-tour", "paper-table3", "patrol")
]


def main() -> int:
    args = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    args.add_argument("missions", nargs="*", metavar="MISSION", default=MISSIONS)
    args.add_argument("--seeds", type=int, default=10)
    opts = args.parse_args()
    profile = load_profile()
    total = succeeded = 0
    for mission in opts.missions:
        compiled = compile_mission_file(mission, None)
        world = compiled.the_map
        localizer = Localizer.build(world, profile)
        p_true: list[float] = []
        costs: list[float] = []
        wins = 0
        for seed in range(opts.seeds):
            start = compiled.plan.start or default_start(world)
            robot, _ = lockstep_robot(
                world, start, profile, Scenario(seed=seed), max_segment_s=120.0
            )
            with robot:
                result = execute(
                    legs_from_plan(compiled.plan, world),
                    world,
                    robot,
                    localizer,
                    make_replanner(world),
                    start=compiled.plan.start,
                    keep_samples=True,
                )
            wins += result.truly_succeeded
            for report, samples in list(zip(result.reports, result.samples, strict=True))[1:]:
                if report.true_path is None:
                    continue
                belief = dict(report.top)  # the top 3; a true path below them counts 0
                p_true.append(belief.get(report.true_path, 0.0))
                measured = localizer.measure(samples).costs_m
                costs.append(float(measured[localizer.index[report.true_path]]))
        total += opts.seeds
        succeeded += wins
        print(
            f"{Path(mission).name}: {wins}/{opts.seeds} succeeded; p(true path) after the first "
            f"segment: min {min(p_true):.3f}, mean {np.mean(p_true):.3f}; J of the true path: "
            f"median {np.median(costs):.2f} m, 90th percentile {np.percentile(costs, 90):.2f} m, "
            f"max {max(costs):.2f} m (gate {profile.localization.gate_m:g} m)"
        )
    print(f"all: {succeeded}/{total} runs succeeded")
    named = "" if opts.missions == MISSIONS else " " + " ".join(opts.missions)
    print(
        f"command: .venv/bin/python benchmarks/bench_robot_localize.py --seeds {opts.seeds}{named}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

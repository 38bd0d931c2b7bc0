"""Figure: the closed loop against the known-position optimum (issue 12).

For each scenario, the mission runs ``--trials`` times on the topological simulator
(``dry-run --trials N``: Table 1 turns, the calibrated odometry noise, the Bayes filter,
the pilot) and the figures are: success (by the truth), ``wrong_place`` (the executor
said "arrived" where the robot was not), and the mean crossroads driven. Beside them,
the **known-position optimum**: each ``go`` compiled to its value-iteration policy
(:mod:`roomba_dsl.mission.policy`) and driven with the robot's true position known at
every crossroad, turns drawn by the simulator's own turn model, same number of trials;
and its exact expectation from the policy's distribution of crossroads. Crossroads are
counted as the executor counts them: every crossroad where it decided, the first (where
the mission starts) included, so a mission of n actions counts n + 1.

Scenarios: generated grids (``roomba-dsl map generate --grid 10x10`` and ``30x30``,
their default seed 0) with a mission ``start on e0_0h2`` and five ``go to`` lines to
random crossroads (seeded); the warehouse delivery (examples/missions/deliver.mission);
the paper map's rounds (examples/missions/paper-rounds.mission).

Targets (issue 12): >= 99.5 % success and 0 wrong_place in 1,000 trials on each; mean
crossroads <= 1.15x the optimum on the grids.

    .venv/bin/python benchmarks/bench_closed_loop.py [--trials 1000] [--scenario all]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roomba_dsl.execute.dryrun import DryRun
from roomba_dsl.execute.pilot import initial_state
from roomba_dsl.localize.profile import load_profile
from roomba_dsl.map.generate import generate_grid
from roomba_dsl.map.load import map_from_document
from roomba_dsl.map.model import Map
from roomba_dsl.mission.compile import compile_mission
from roomba_dsl.mission.load import compile_mission_file
from roomba_dsl.mission.model import GoTask, Plan
from roomba_dsl.mission.policy import (
    GoPolicy,
    crossroads_distribution,
    give_up_budget,
    p_done_within,
    solve_goal,
)
from roomba_dsl.sim.topological import TurnModel

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "examples" / "missions"
GOALS = 5
GOAL_SEED = 12
GRID_START = "e0_0h2"


@dataclass(frozen=True)
class Scenario:
    name: str
    the_map: Map
    plan: Plan
    mission: str
    """The mission's text or file, to say what ran."""


def grid_scenario(rows: int, cols: int) -> Scenario:
    """A generated grid and a mission to five random crossroads from ``GRID_START``."""
    the_map = map_from_document(generate_grid(rows, cols, seed=0))
    rng = np.random.default_rng(GOAL_SEED)
    names = sorted(the_map.crossroads)
    here = the_map.directed_paths[GRID_START].destination
    goals: list[str] = []
    while len(goals) < GOALS:
        pick = names[int(rng.integers(len(names)))]
        if pick != here:
            goals.append(pick)
            here = pick
    text = f"start on {GRID_START}\n" + "".join(f"go to {g}\n" for g in goals)
    return Scenario(
        f"grid {rows}x{cols}", the_map, compile_mission(text, the_map), text.replace("\n", "; ")
    )


def file_scenario(name: str, mission: str) -> Scenario:
    compiled = compile_mission_file(str(MISSIONS / mission), None)
    return Scenario(name, compiled.the_map, compiled.plan, f"examples/missions/{mission}")


SCENARIOS: dict[str, Callable[[], Scenario]] = {
    "grid10": lambda: grid_scenario(10, 10),
    "grid30": lambda: grid_scenario(30, 30),
    "warehouse": lambda: file_scenario("warehouse", "deliver.mission"),
    "paper": lambda: file_scenario("paper", "paper-rounds.mission"),
}


def known_position_trial(
    policies: tuple[GoPolicy, ...], turns: TurnModel, start: str, rng: np.random.Generator
) -> int | None:
    """Actions taken following the policies with the true position known; None when a
    goal cannot be reached from where the robot is."""
    here, actions = start, 0
    for policy in policies:
        stage = policy.stage_after(0, here)
        while not policy.is_done(stage):
            action = policy.action(here, stage)
            if action is None:
                return None
            here = turns.draw(here, action, rng).depart_on.name
            stage = policy.stage_after(stage, here)
            actions += 1
    return actions


@dataclass(frozen=True)
class Optimum:
    """The known-position optimum, in executor crossroads (actions + 1)."""

    simulated: float
    exact: float
    budget: int | None
    """The 99.9th percentile of its crossroads: a give-up budget from the policy."""
    p_within_pilot_budget: float
    """p(done within the pilot's fixed budget, 3x the plan + 6) at the optimum."""
    solve_s: float


def optimum(scenario: Scenario, trials: int, seed: int, pilot_budget: int) -> Optimum:
    """Known-position optimum: simulated and exact means, the policy's budget, and how
    the pilot's fixed budget compares."""
    started = time.perf_counter()
    goals = [t.goal for t in scenario.plan.tasks if isinstance(t, GoTask)]
    policies = tuple(solve_goal(scenario.the_map, goal) for goal in goals)
    solved = time.perf_counter() - started
    start = scenario.plan.start
    assert start is not None  # every scenario starts on a known path
    turns = TurnModel(scenario.the_map)
    counts = [
        known_position_trial(policies, turns, start, np.random.default_rng(seed + i))
        for i in range(trials)
    ]
    if any(c is None for c in counts):
        raise SystemExit(f"{scenario.name}: a goal cannot be reached")
    simulated = 1.0 + float(np.mean([c for c in counts if c is not None]))
    pmf = crossroads_distribution(policies, start, until=1.0 - 1e-12)
    exact = 1.0 + float(np.dot(np.arange(pmf.size), pmf))
    actions = give_up_budget(pmf, 0.999)
    return Optimum(
        simulated,
        exact,
        None if actions is None else actions + 1,
        p_done_within(pmf, pilot_budget - 1),
        solved,
    )


def report(scenario: Scenario, trials: int, seed: int) -> None:
    started = time.perf_counter()
    run = DryRun.prepare(scenario.plan, scenario.the_map, load_profile())
    summary, complete = run.trials(trials, seed)
    closed_s = time.perf_counter() - started
    pilot_budget = initial_state(run.legs, run.config, start=scenario.plan.start).budget
    best = optimum(scenario, trials, seed, pilot_budget)
    wrong = summary.outcomes.get("wrong_place", 0)
    ci = f"{summary.ci95[0]:.1%}..{summary.ci95[1]:.1%}"
    print(f"\n== {scenario.name}: {scenario.mission}")
    print(
        f"  planned (nominal route)     {len(scenario.plan.steps) + 1} crossroads, "
        f"open-loop p {scenario.plan.p_success:.3f}"
    )
    print(
        f"  closed loop ({summary.trials} trials)   success {summary.success_rate:.1%} "
        f"(95% CI {ci}), wrong_place {wrong}, mean crossroads "
        f"{summary.mean_crossroads:.1f}, outcomes {summary.outcomes}"
        + ("" if complete else " (interrupted)")
    )
    print(
        f"  known-position optimum      {best.simulated:.1f} crossroads simulated "
        f"({trials} trials), {best.exact:.2f} exact"
    )
    print(
        f"  ratio closed loop / optimum {summary.mean_crossroads / best.exact:.2f} "
        f"(target on grids <= 1.15); localization accuracy "
        f"{summary.localization_accuracy or 0.0:.1%}"
    )
    print(
        f"  give-up budget              pilot {pilot_budget} crossroads (1 + policy's 99.9th "
        f"percentile + 6: "
        f"p(done within) at the optimum {best.p_within_pilot_budget:.6f}); policy's "
        f"99.9th percentile {best.budget}"
    )
    print(f"  ({closed_s:.1f} s closed loop, {best.solve_s:.2f} s to solve the policies)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scenario", choices=[*SCENARIOS, "all"], default="all")
    args = parser.parse_args(argv)
    print(
        f"command: .venv/bin/python benchmarks/bench_closed_loop.py --trials {args.trials} "
        f"--seed {args.seed} --scenario {args.scenario}"
    )
    names = list(SCENARIOS) if args.scenario == "all" else [args.scenario]
    for name in names:
        report(SCENARIOS[name](), args.trials, args.seed)
    return 0


if __name__ == "__main__":
    sys.exit(main())

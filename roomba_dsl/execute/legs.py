"""The mission's side of the executor: the legs it pursues, from a compiled Plan, and
the replanner the pilot routes with."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roomba_dsl.errors import PlanError, UsageError
from roomba_dsl.execute.acting import LegPolicy, note_distribution
from roomba_dsl.execute.pilot import Leg, LegKind, PilotConfig, Replanner, initial_state
from roomba_dsl.map.model import Map
from roomba_dsl.mission.model import (
    DriveTask,
    FollowTask,
    Goal,
    GoTask,
    LocalizeTask,
    Plan,
    Step,
    StopTask,
    WaitTask,
)
from roomba_dsl.mission.policy import crossroads_distribution, p_done_within, solve_goal
from roomba_dsl.mission.route import plan_route


def check_open_loop(plan: Plan) -> None:
    """An open-loop run drives the compiled steps blind; it needs steps from a known start.

    Raises:
        UsageError: the mission starts unknown (its route exists only after localizing).
    """
    if plan.localize_first:
        raise UsageError(
            "--open-loop needs a known start: with `start unknown` the route is planned "
            "only after the robot has localized",
            hint="use `start on PATH` in the mission, or drop --open-loop",
        )


def legs_from_plan(plan: Plan, the_map: Map) -> tuple[Leg, ...]:
    """One leg per driving or waiting task of ``plan``, in mission order; each `go` leg
    with its goal's policy.

    ``start unknown`` adds no leg: the executor starts from a uniform belief and the
    first ``go`` leg, having no steps it can trust, localizes and then plans.
    """
    by_task: dict[int, list[Step]] = {}
    for step in plan.steps:
        by_task.setdefault(step.task, []).append(step)
    legs: list[Leg] = []
    policies: dict[Goal, LegPolicy] = {}  # a goal met twice is solved once
    for index, task in enumerate(plan.tasks):
        steps = tuple(by_task.get(index, ()))
        if isinstance(task, GoTask):
            policy = policies.get(task.goal)
            if policy is None:
                policy = policies[task.goal] = LegPolicy(solve_goal(the_map, task.goal))
            legs.append(Leg(LegKind.GO, steps=steps, goal=task.goal, policy=policy))
        elif isinstance(task, FollowTask):
            legs.append(Leg(LegKind.FOLLOW, steps=steps, end_path=task.paths[-1]))
        elif isinstance(task, DriveTask):
            end = steps[-1].depart_on if steps else None
            legs.append(Leg(LegKind.DRIVE, actions=task.actions, end_path=end))
        elif isinstance(task, WaitTask):
            legs.append(Leg(LegKind.WAIT, seconds=task.seconds))
        elif isinstance(task, StopTask):
            legs.append(Leg(LegKind.STOP))
        elif isinstance(task, LocalizeTask):
            continue
    return tuple(legs)


def make_replanner(the_map: Map) -> Replanner:
    """``replan(arrive_on, goal)`` on ``the_map``, memoized (trials replan the same way)."""
    memo: dict[tuple[str, Goal], tuple[Step, ...] | None] = {}

    def replan(arrive_on: str, goal: Goal) -> tuple[Step, ...] | None:
        key = (arrive_on, goal)
        if key not in memo:
            try:
                memo[key] = plan_route(the_map, arrive_on, goal)
            except PlanError:
                memo[key] = None
        return memo[key]

    return replan


@dataclass(frozen=True, slots=True)
class Outlook:
    """What the closed loop should take on a mission, by its `go` policies with the
    position known at every crossroad (the optimum the filter approaches)."""

    expected_crossroads: float
    """Expected actions to the end (the crossroads after the start, as steps count)."""
    budget: int
    """Crossroads the pilot allows before it gives up (the first one included)."""
    p_done_within_budget: float


OUTLOOK_MASS = 1.0 - 1e-6
"""How much of the distribution of crossroads the outlook's mean is taken over."""


def closed_loop_outlook(
    plan: Plan, the_map: Map, config: PilotConfig | None = None
) -> Outlook | None:
    """The :class:`Outlook` of ``plan``; None unless it starts known and every driving
    leg is a `go` (a `follow` or `drive` has no policy)."""
    legs = legs_from_plan(plan, the_map)
    policies = [leg.policy.policy for leg in legs if leg.policy is not None]
    drives = sum(1 for leg in legs if leg.kind in (LegKind.GO, LegKind.FOLLOW, LegKind.DRIVE))
    if plan.start is None or not policies or len(policies) != drives:
        return None
    config = config or PilotConfig()
    pmf = crossroads_distribution(policies, plan.start, until=OUTLOOK_MASS)
    # The budget's own distribution (to less mass) only where this one cannot settle it.
    note_distribution(policies, plan.start, pmf, OUTLOOK_MASS, config.budget_quantile)
    budget = initial_state(legs, config, start=plan.start).budget
    mean = float(np.dot(np.arange(pmf.shape[0]), pmf) / max(float(pmf.sum()), 1e-300))
    return Outlook(mean, budget, p_done_within(pmf, budget - 1))

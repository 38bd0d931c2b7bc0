"""The distribution of crossroads over a mission's legs: within its stated truncation
of the exact forward computation, which is run here step by step over every state."""

from __future__ import annotations

import random
from collections import defaultdict
from collections.abc import Sequence

import numpy as np
import pytest

from roomba_dsl.map.generate import generate_grid
from roomba_dsl.map.load import map_from_document
from roomba_dsl.map.model import Map
from roomba_dsl.mission.model import AvoidSet, Goal
from roomba_dsl.mission.policy import (
    TRUNCATION,
    GoPolicy,
    crossroads_distribution,
    give_up_budget,
    solve_goal,
)


def exact_distribution(policies: Sequence[GoPolicy], start: str, until: float) -> list[float]:
    """The reference: every (leg, stage, state) holding mass moved one crossroad at a
    time by the policies' actions, with nothing dropped, until ``until`` is done."""
    table = policies[0].table

    def enter(leg: int, s: int, p: float, into: dict[tuple[int, int, int], float]) -> float:
        while leg < len(policies):
            stage = int(policies[leg].advance[0, s])
            if stage < policies[leg].done_stage:
                into[leg, stage, s] += p
                return 0.0
            leg += 1
        return p

    mass: dict[tuple[int, int, int], float] = defaultdict(float)
    pmf = [enter(0, table.index[start], 1.0, mass)]
    while sum(pmf) < until and len(pmf) < 100_000:
        moved: dict[tuple[int, int, int], float] = defaultdict(float)
        finished = 0.0
        for (leg, stage, s), p in mass.items():
            policy = policies[leg]
            a = int(policy.choice[stage, s])
            if a < 0:
                continue  # the goal cannot be reached from here: the mass is lost
            for k in range(table.succ.shape[0]):
                q = float(table.prob[a, k, s])
                if q == 0.0:
                    continue
                t = int(table.succ[k, s])
                after = int(policy.advance[stage, t])
                if after < policy.done_stage:
                    moved[leg, after, t] += p * q
                else:
                    finished += enter(leg + 1, t, p * q, moved)
        mass = moved
        pmf.append(finished)
    return pmf


def _grid() -> Map:
    return map_from_document(generate_grid(4, 5, seed=3))


def _mission(the_map: Map) -> list[Goal]:
    """Random goals, one of them twice in a row (a leg done on arrival) and one with a
    via and an avoided crossroad."""
    rng = random.Random(7)
    names = sorted(the_map.crossroads)
    goals = [Goal(rng.choice(names)) for _ in range(6)]
    via = Goal(names[-1], via=(names[5],), avoid=AvoidSet(frozenset(), frozenset({names[6]})))
    return [*goals[:3], goals[2], via, *goals[3:]]


@pytest.mark.parametrize("until", [0.999, 1.0 - 1e-6, 1.0 - 1e-12])
def test_distribution_is_within_its_truncation_of_the_exact_one(until: float) -> None:
    the_map = _grid()
    solved: dict[Goal, GoPolicy] = {}
    policies = [solved.setdefault(g, solve_goal(the_map, g)) for g in _mission(the_map)]
    start = sorted(the_map.directed_paths)[0]
    exact = np.array(exact_distribution(policies, start, until))
    fast = crossroads_distribution(policies, start, until=until)
    bound = TRUNCATION * (1.0 - until) + 1e-12  # and float rounding
    n = max(exact.size, fast.size)
    exact_cdf = np.cumsum(np.pad(exact, (0, n - exact.size)))
    fast_cdf = np.cumsum(np.pad(fast, (0, n - fast.size)))
    assert np.all(fast_cdf <= exact_cdf + 1e-12)  # truncation only drops mass
    assert np.max(exact_cdf - fast_cdf) <= bound
    assert abs(fast.size - exact.size) <= 1  # the last step may cross `until` within it
    assert give_up_budget(fast, 0.99) == give_up_budget(exact, 0.99)


def test_max_steps_cuts_the_distribution() -> None:
    the_map = _grid()
    policies = [solve_goal(the_map, g) for g in _mission(the_map)[:3]]
    start = sorted(the_map.directed_paths)[0]
    exact = exact_distribution(policies, start, 1.0 - 1e-12)
    cut = crossroads_distribution(policies, start, until=1.0 - 1e-12, max_steps=12)
    assert cut.size == 13
    assert cut == pytest.approx(exact[:13], abs=1e-12)

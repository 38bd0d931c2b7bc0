"""Policies by value iteration: optimal under the map's turn model, and what they promise."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest

from roomba_dsl.errors import PlanError
from roomba_dsl.map.generate import generate_grid
from roomba_dsl.map.load import map_from_document
from roomba_dsl.map.model import Action, Map
from roomba_dsl.mission.model import AvoidSet, Cost, Goal
from roomba_dsl.mission.policy import (
    Objective,
    Timing,
    blocked_paths,
    crossroads_distribution,
    give_up_budget,
    p_done_within,
    settled_budget,
    solve_goal,
)
from roomba_dsl.mission.route import plan_route
from roomba_dsl.mission.turn_table import ACTIONS, turn_table
from roomba_dsl.sim.topological import TurnModel

IDENTITY = {
    "forward": {"back": 0.0, "left": 0.0, "straight": 1.0, "right": 0.0},
    "back": {"back": 1.0, "left": 0.0, "straight": 0.0, "right": 0.0},
    "left": {"back": 0.0, "left": 1.0, "straight": 0.0, "right": 0.0},
    "right": {"back": 0.0, "left": 0.0, "straight": 0.0, "right": 1.0},
}
TIMING = Timing(follow_speed_m_s=0.2, turn_speed_m_s=0.1, wheel_base_m=0.235)


def grid(rows: int, cols: int, *, reliable: bool = False) -> Map:
    doc = generate_grid(rows, cols, seed=3)
    if reliable:
        doc["reliability"] = IDENTITY
    return map_from_document(doc)


def allowed_actions(the_map: Map, arrive_on: str) -> list[Action]:
    return [a for a in Action if the_map.depart_for(arrive_on, a.intended_turn) is not None]


def naive_values(the_map: Map, goal: str, sweeps: int = 4000) -> dict[str, float]:
    """Plain value iteration over dicts, straight from Map.exits: the reference."""
    value = {name: 0.0 for name in the_map.directed_paths}
    for _ in range(sweeps):
        new = {}
        for name, dp in the_map.directed_paths.items():
            if dp.destination == goal:
                new[name] = 0.0
                continue
            new[name] = min(
                1.0 + sum(ex.p * value[ex.depart_on.name] for ex in the_map.exits(name, a))
                for a in allowed_actions(the_map, name)
            )
        value = new
    return value


def fewest_steps(the_map: Map, goal: str) -> dict[str, int]:
    """Breadth-first search back from the goal over the directed-path graph."""
    steps = {n: 0 for n, dp in the_map.directed_paths.items() if dp.destination == goal}
    queue = deque(steps)
    while queue:
        q = queue.popleft()
        origin = the_map.directed_paths[q].origin
        for p in the_map.arriving(origin):
            if p.name not in steps:
                steps[p.name] = steps[q] + 1
                queue.append(p.name)
    return steps


@pytest.mark.parametrize("goal", ["A", "B", "C"])
def test_paper_map_values_equal_plain_value_iteration(paper_map: Map, goal: str) -> None:
    policy = solve_goal(paper_map, Goal(goal))
    reference = naive_values(paper_map, goal)
    for name, expected in reference.items():
        assert policy.expected_crossroads(name) == pytest.approx(expected, abs=1e-6), name


@pytest.mark.parametrize("goal", ["ST", "W1", "A2", "CH"])
def test_policy_satisfies_bellman_equation_exactly(warehouse_map: Map, goal: str) -> None:
    # Solve the policy's own linear system densely, then check no action does better.
    policy = solve_goal(warehouse_map, Goal(goal))
    names = sorted(warehouse_map.directed_paths)
    index = {n: i for i, n in enumerate(names)}
    at_goal = [warehouse_map.directed_paths[n].destination == goal for n in names]
    matrix, ones = np.eye(len(names)), np.zeros(len(names))
    for i, name in enumerate(names):
        action = policy.action(name)
        assert (action is None) == at_goal[i]
        if action is None:
            continue
        assert action in allowed_actions(warehouse_map, name)
        ones[i] = 1.0
        for ex in warehouse_map.exits(name, action):
            matrix[i, index[ex.depart_on.name]] -= ex.p
    exact = np.linalg.solve(matrix, ones)
    for i, name in enumerate(names):
        assert policy.expected_crossroads(name) == pytest.approx(exact[i], abs=1e-6)
        for other in [] if at_goal[i] else allowed_actions(warehouse_map, name):
            q = 1.0 + sum(
                ex.p * exact[index[ex.depart_on.name]] for ex in warehouse_map.exits(name, other)
            )
            assert q >= exact[i] - 1e-9, (name, other)


def test_turn_table_is_the_maps_transition_model(warehouse_map: Map) -> None:
    # Crossroad A2 overrides the table: the per-shape memo must keep it apart.
    table = turn_table(warehouse_map)
    for name in table.names:
        s = table.index[name]
        for a, action in enumerate(ACTIONS):
            assert table.allowed[a, s] == (action in allowed_actions(warehouse_map, name))
            if not table.allowed[a, s]:
                continue
            for k in range(4):
                succ = int(table.succ[k, s])
                if succ < table.size:
                    p = warehouse_map.p_turn(name, action, table.names[succ])
                    assert table.prob[a, k, s] == pytest.approx(p)
            assert table.prob[a, :, s].sum() == pytest.approx(1.0)


def test_with_perfect_turns_the_policy_drives_a_shortest_route() -> None:
    the_map = grid(4, 5, reliable=True)
    goal = "X3_1"
    fewest = fewest_steps(the_map, goal)
    crossroads = solve_goal(the_map, Goal(goal))
    metres = solve_goal(the_map, Goal(goal, cost=Cost.DISTANCE))
    for name in the_map.directed_paths:
        assert crossroads.expected_crossroads(name) == pytest.approx(fewest[name])
        assert len(crossroads.nominal_route(name)) == fewest[name]
        planned = plan_route(the_map, name, Goal(goal, cost=Cost.DISTANCE))
        length = sum(the_map.directed_paths[s.depart_on].length_m for s in planned)
        assert metres.expected_cost(name) == pytest.approx(length, abs=1e-6)
        driven = metres.nominal_route(name)
        assert sum(the_map.directed_paths[p].length_m for p in driven) == pytest.approx(length)


def test_mis_turns_cost_crossroads_and_never_help() -> None:
    noisy, perfect = grid(4, 5), grid(4, 5, reliable=True)
    goal = "X0_4"
    fewest = fewest_steps(noisy, goal)
    worse, better = solve_goal(noisy, Goal(goal)), solve_goal(perfect, Goal(goal))
    for name in noisy.directed_paths:
        assert worse.expected_crossroads(name) >= better.expected_crossroads(name) - 1e-9
        assert worse.expected_crossroads(name) >= fewest[name] - 1e-9
        if fewest[name] > 0:
            assert worse.expected_crossroads(name) > fewest[name]


def test_via_points_are_passed_in_order(paper_map: Map) -> None:
    plain = solve_goal(paper_map, Goal("B"))
    via = solve_goal(paper_map, Goal("B", via=("C", "A")))
    route = via.nominal_route("a1")  # arriving at B, the goal: but C then A come first
    ends = [paper_map.directed_paths[p].destination for p in route]
    first_c = ends.index("C")
    assert "A" in ends[first_c + 1 :] and ends[-1] == "B"
    assert via.action("a1") is not None and plain.action("a1") is None
    for name in paper_map.directed_paths:
        assert via.expected_crossroads(name) >= plain.expected_crossroads(name) - 1e-9


def test_a_via_counts_where_the_robot_starts(paper_map: Map) -> None:
    via = solve_goal(paper_map, Goal("B", via=("A",)))
    stage = via.stage_after(0, "d2")  # d2 arrives at A
    assert stage == 1
    assert via.expected_crossroads("d2") == pytest.approx(
        solve_goal(paper_map, Goal("B")).expected_crossroads("d2")
    )


def test_avoided_paths_are_not_meant_to_be_driven(paper_map: Map) -> None:
    # From A the best way to C is path c; avoiding it, the robot goes round by B.
    free = solve_goal(paper_map, Goal("C"))
    avoiding = solve_goal(paper_map, Goal("C", avoid=AvoidSet(frozenset({"c1", "c2"}))))
    assert free.nominal_route("d2") == ("c1",)
    assert avoiding.nominal_route("d2") == ("a1", "b2")
    assert avoiding.expected_crossroads("d2") > free.expected_crossroads("d2")
    for name in paper_map.directed_paths:
        assert "c1" not in avoiding.nominal_route(name)


def test_an_avoided_crossroad_is_not_entered(warehouse_map: Map) -> None:
    goal = Goal("W1", avoid=AvoidSet(crossroads=frozenset({"B1"})))
    around = solve_goal(warehouse_map, Goal("CH", avoid=AvoidSet(crossroads=frozenset({"B2"}))))
    assert "B2" not in [
        warehouse_map.directed_paths[p].destination for p in around.nominal_route("s2")
    ]
    # W1 lies only behind B1: the policy must still get there, through B1.
    through = solve_goal(warehouse_map, goal).nominal_route("s2")
    assert warehouse_map.directed_paths[through[-1]].destination == "W1"


def test_where_the_planner_goes_round_an_avoided_crossroad_so_does_the_policy() -> None:
    the_map = grid(6, 6)
    names = sorted(the_map.crossroads)
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(8):
        goal = names[int(rng.integers(len(names)))]
        avoided = frozenset(names[int(i)] for i in rng.integers(len(names), size=3)) - {goal}
        target = Goal(goal, avoid=AvoidSet(crossroads=avoided))
        policy = solve_goal(the_map, target)
        blocked = blocked_paths(the_map, target.avoid)
        for start in sorted(the_map.directed_paths)[::5]:
            if the_map.directed_paths[start].destination in avoided:
                continue
            try:
                plan_route(the_map, start, target)
            except PlanError:
                continue
            assert not blocked & set(policy.nominal_route(start)), (goal, avoided, start)
            checked += 1
    assert checked > 100


@pytest.mark.parametrize(
    "goal",
    [
        Goal("W1"),
        Goal("ST", via=("CH", "W2")),
        Goal("PK", via=("W1",), avoid=AvoidSet(frozenset({"b1", "b2"}), frozenset({"B2"}))),
    ],
    ids=["plain", "via", "via-avoid"],
)
def test_the_action_is_the_least_q_value(warehouse_map: Map, goal: Goal) -> None:
    policy = solve_goal(warehouse_map, goal)
    table = policy.table
    for stage in range(policy.done_stage):
        q = policy.q_values(stage)
        for s, name in enumerate(table.names):
            if policy.stage_after(stage, name) != stage:
                continue  # arriving there counts a via: it is the next stage's state
            action = policy.action(name, stage)
            assert action is not None
            a = ACTIONS.index(action)
            assert q[a, s] == pytest.approx(policy.value[stage, s], rel=1e-7)
            assert q[a, s] <= q[:, s].min() * (1 + 1e-9)


def test_distribution_of_crossroads_has_the_policys_mean(paper_map: Map) -> None:
    policy = solve_goal(paper_map, Goal("C"))
    pmf = crossroads_distribution([policy], "d2", until=1.0 - 1e-13)
    assert pmf.sum() == pytest.approx(1.0, abs=1e-12)
    assert np.dot(np.arange(pmf.size), pmf) == pytest.approx(policy.expected_crossroads("d2"))
    action = policy.action("d2")
    assert action is not None
    assert pmf[0] == 0.0 and pmf[1] == pytest.approx(paper_map.p_turn("d2", action, "c1"))


@pytest.mark.parametrize(
    "goal",
    [Goal("ST", via=("CH", "W2")), Goal("PK", via=("W1",), avoid=AvoidSet(frozenset({"b1"})))],
    ids=["via", "via-avoid"],
)
def test_forward_distribution_agrees_with_the_values(warehouse_map: Map, goal: Goal) -> None:
    policy = solve_goal(warehouse_map, goal)
    for start in ("s2", "e1", "q2"):
        pmf = crossroads_distribution([policy], start, until=1.0 - 1e-12)
        mean = float(np.dot(np.arange(pmf.size), pmf))
        assert mean == pytest.approx(policy.expected_crossroads(start), rel=1e-6)


def test_budget_is_the_quantile_of_the_distribution(paper_map: Map) -> None:
    legs = [solve_goal(paper_map, Goal(g)) for g in ("C", "B", "A", "B")]
    pmf = crossroads_distribution(legs, "d2")
    budget = give_up_budget(pmf, 0.999)
    assert budget is not None
    assert p_done_within(pmf, budget) >= 0.999 > p_done_within(pmf, budget - 1)
    assert give_up_budget(pmf[:3], 0.999) is None


@pytest.mark.parametrize("goals", [("C",), ("C", "B", "A", "B"), ("A", "C")])
def test_a_budget_read_off_a_longer_distribution_is_the_budget(
    paper_map: Map, goals: tuple[str, ...]
) -> None:
    """The outlook's distribution (to 1 - 1e-6) settles the pilot's budget (to 0.999)
    where its truncation cannot move it, and says so where it might."""
    legs = [solve_goal(paper_map, Goal(g)) for g in goals]
    longer_until = 1.0 - 1e-6
    settled = 0
    for start in sorted(paper_map.directed_paths):
        want = give_up_budget(crossroads_distribution(legs, start, until=0.999), 0.999)
        longer = crossroads_distribution(legs, start, until=longer_until)
        got = settled_budget(longer, longer_until, 0.999)
        assert got in (None, want), start
        settled += got is not None
    assert settled >= len(paper_map.directed_paths) // 2


def test_a_budget_on_the_edge_of_a_truncation_is_not_settled() -> None:
    exact = np.array([0.5, 0.499, 0.001])  # reaches 0.999 exactly at 1
    assert settled_budget(exact, 1.0 - 1e-6, 0.999) is None
    assert settled_budget(np.array([0.5, 0.3, 0.2]), 1.0 - 1e-6, 0.999) == 2
    assert settled_budget(np.array([0.5, 0.3, 0.2]), 0.99, 0.999) is None  # to less mass


def test_known_position_runs_on_the_simulator_match_the_distribution(paper_map: Map) -> None:
    legs = [solve_goal(paper_map, Goal(g)) for g in ("C", "B", "A")]
    pmf = crossroads_distribution(legs, "d2", until=1.0 - 1e-12)
    mean = float(np.dot(np.arange(pmf.size), pmf))
    sd = math.sqrt(float(np.dot((np.arange(pmf.size) - mean) ** 2, pmf)))
    turns, rng = TurnModel(paper_map), np.random.default_rng(5)
    counts = []
    for _ in range(3000):
        here, n = "d2", 0
        for leg in legs:
            stage = leg.stage_after(0, here)
            while not leg.is_done(stage):
                action = leg.action(here, stage)
                assert action is not None
                here = turns.draw(here, action, rng).depart_on.name
                stage, n = leg.stage_after(stage, here), n + 1
        counts.append(n)
    assert abs(np.mean(counts) - mean) < 4 * sd / math.sqrt(len(counts))


def test_time_policy_trades_crossroads_for_seconds() -> None:
    the_map = grid(5, 6)
    goal = Goal("X4_5")
    fastest = solve_goal(the_map, goal, Objective.TIME, timing=TIMING)
    fewest = solve_goal(the_map, goal, Objective.CROSSROADS)
    for name in the_map.directed_paths:
        # Each is optimal for its own objective.
        assert fastest.expected_crossroads(name) >= fewest.expected_crossroads(name) - 1e-9
        shortest_s = fastest.expected_crossroads(name) * 1.5 / TIMING.follow_speed_m_s
        assert fastest.expected_cost(name) >= shortest_s - 1e-6
    with pytest.raises(ValueError, match="timing"):
        solve_goal(the_map, goal, Objective.TIME)


def test_unknown_names_are_key_errors(paper_map: Map) -> None:
    with pytest.raises(KeyError, match="no crossroad 'Z'"):
        solve_goal(paper_map, Goal("Z"))
    with pytest.raises(KeyError, match="no directed path 'z1'"):
        solve_goal(paper_map, Goal("A")).action("z1")


def test_a_goal_no_turn_leads_to_has_no_action_and_infinite_value() -> None:
    # A robot that always turns back never leaves the crossroad it is at.
    doc = generate_grid(2, 2, seed=0)
    doc["reliability"] = {
        w: {"back": 1.0, "left": 0.0, "straight": 0.0, "right": 0.0} for w in IDENTITY
    }
    the_map = map_from_document(doc)
    policy = solve_goal(the_map, Goal("X1_1"))
    assert policy.action("e0_0h1") is None  # arriving at X0_1
    assert math.isinf(policy.expected_crossroads("e0_0h1"))
    assert policy.expected_crossroads("e0_1v1") == 0.0  # arriving at X1_1
    with pytest.raises(ValueError, match="cannot be reached"):
        policy.nominal_route("e0_0h1")

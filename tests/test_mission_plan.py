"""The planner: routes are valid, shortest under their cost, deterministic, replannable.

The reference is a brute-force search written here from the Map's own answers
(``Map.turn``, ``Map.p_turn``, lengths): Bellman-Ford relaxation over (arrival path,
via points reached) until nothing improves, with the costs as docs/missions.md
defines them.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from roomba_dsl.errors import PlanError
from roomba_dsl.map.generate import generate_grid
from roomba_dsl.map.load import load_map, map_from_document
from roomba_dsl.map.model import Action, Map
from roomba_dsl.mission.compile import compile_mission, mission_map_path
from roomba_dsl.mission.model import AvoidSet, Cost, EventKind, Goal, Plan, Step
from roomba_dsl.mission.parse import parse_mission
from roomba_dsl.mission.plan import continue_plan
from roomba_dsl.mission.route import plan_route, planning_graph, route_cost

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = sorted((ROOT / "examples" / "missions").glob("*.mission"))


# -- the reference -------------------------------------------------------------------


def reference_weight(m: Map, arrive: str, depart: str, cost: Cost) -> float | None:
    turn = m.turn(arrive, depart)
    assert turn is not None
    action = Action.for_turn(turn)
    p = m.p_turn(arrive, action, depart)
    if p == 0:
        return None
    length = m.directed_path(depart).length_m
    if cost is Cost.RELIABILITY:
        return -math.log(p) + 1e-6 * length
    if cost is Cost.DISTANCE:
        return length + 1e-6 * -math.log(p)
    return (action is not Action.FORWARD) + 1e-6 * length


def brute_force(m: Map, arrive_on: str, goal: Goal) -> float | None:
    """The least cost of any route, by relaxing every transition until nothing changes."""
    blocked = set(goal.avoid.directed_paths) | {
        d.name for c in goal.avoid.crossroads for d in m.arriving(c)
    }

    def advance(crossroad: str, k: int) -> int:
        while k < len(goal.via) and goal.via[k] == crossroad:
            k += 1
        return k

    start = (arrive_on, advance(m.directed_path(arrive_on).destination, 0))
    best = {start: 0.0}
    changed = True
    while changed:
        changed = False
        for (p, k), so_far in list(best.items()):
            for q in m.departing(m.directed_path(p).destination):
                if q.name in blocked:
                    continue
                w = reference_weight(m, p, q.name, goal.cost)
                if w is None:
                    continue
                state = (q.name, advance(q.destination, k))
                if so_far + w < best.get(state, math.inf) - 1e-12:
                    best[state] = so_far + w
                    changed = True
    done = [
        c
        for (p, k), c in best.items()
        if k == len(goal.via) and m.directed_path(p).destination == goal.crossroad
    ]
    return min(done) if done else None


def assert_valid_route(m: Map, arrive_on: str, steps: tuple[Step, ...], goal: Goal) -> None:
    """Steps chain from ``arrive_on``, match the map's turns and reach the goal via the vias."""
    current = arrive_on
    visited = [m.directed_path(arrive_on).destination]
    blocked = set(goal.avoid.directed_paths) | {
        d.name for c in goal.avoid.crossroads for d in m.arriving(c)
    }
    for step in steps:
        assert step.arrive_on == current
        assert_step_matches_map(m, step)
        assert step.depart_on not in blocked
        current = step.depart_on
        visited.append(m.directed_path(current).destination)
    assert visited[-1] == goal.crossroad
    k = 0  # via points reached, in order (one arrival may satisfy repeats of it)
    for crossroad in visited:
        while k < len(goal.via) and goal.via[k] == crossroad:
            k += 1
    assert k == len(goal.via), "via points not passed in order"


def assert_step_matches_map(m: Map, step: Step) -> None:
    assert step.crossroad == m.directed_path(step.arrive_on).destination
    turn = m.turn(step.arrive_on, step.depart_on)
    assert turn is not None
    assert step.action is Action.for_turn(turn)
    assert step.p == pytest.approx(m.p_turn(step.arrive_on, step.action, step.depart_on))


def assert_plan_chains(m: Map, plan: Plan) -> None:
    for a, b in itertools.pairwise(plan.steps):
        assert a.depart_on == b.arrive_on
    for step in plan.steps:
        assert_step_matches_map(m, step)
    if plan.steps:
        assert plan.steps[0].arrive_on == plan.start
    assert plan.p_success == pytest.approx(math.prod(s.p for s in plan.steps))
    length = sum(m.directed_path(s.depart_on).length_m for s in plan.steps)
    assert plan.length_m == pytest.approx(length)


# -- maps for the properties ---------------------------------------------------------


def random_table(draw: Any) -> dict[str, dict[str, float]]:
    table = {}
    for action in ("forward", "back", "left", "right"):
        raw = [draw(st.sampled_from([0.0, 0.05, 0.1, 0.15, 0.3, 0.7, 0.9])) for _ in range(4)]
        if sum(raw) == 0:
            raw[0] = 1.0
        total = sum(raw)
        table[action] = dict(
            zip(("back", "left", "straight", "right"), (r / total for r in raw), strict=True)
        )
    return table


@st.composite
def grid_maps(draw: Any, min_side: int = 1, max_side: int = 3, tables: bool = True) -> Map:
    rows = draw(st.integers(min_side, max_side))
    cols = draw(st.integers(max(2, min_side), max_side + 1))
    doc = generate_grid(rows, cols, seed=draw(st.integers(0, 5)))
    if tables and draw(st.booleans()):
        doc["reliability"] = random_table(draw)  # zeros too: some turns never happen
    return map_from_document(doc)


@st.composite
def queries(draw: Any, maps: Any) -> tuple[Map, str, Goal]:
    m = draw(maps)
    paths = sorted(m.directed_paths)
    crossroads = sorted(m.crossroads)
    arrive_on = draw(st.sampled_from(paths))
    via = tuple(draw(st.lists(st.sampled_from(crossroads), max_size=2)))
    goal = draw(st.sampled_from(crossroads))
    avoid_paths = frozenset(draw(st.lists(st.sampled_from(paths), max_size=3)))
    avoid_cross = frozenset(
        c for c in draw(st.lists(st.sampled_from(crossroads), max_size=1)) if c not in (goal, *via)
    )
    cost = draw(st.sampled_from(list(Cost)))
    return m, arrive_on, Goal(goal, via, AvoidSet(avoid_paths, avoid_cross), cost)


def check_against_brute_force(m: Map, arrive_on: str, goal: Goal) -> None:
    expected = brute_force(m, arrive_on, goal)
    if expected is None:
        with pytest.raises(PlanError):
            plan_route(m, arrive_on, goal)
        return
    steps = plan_route(m, arrive_on, goal)
    assert_valid_route(m, arrive_on, steps, goal)
    assert route_cost(steps, goal.cost, m) == pytest.approx(expected, rel=1e-9, abs=1e-9)


@pytest.mark.slow
@settings(max_examples=300, deadline=None)
@given(queries(grid_maps()))
def test_route_is_shortest_under_its_cost_on_small_grids(q: tuple[Map, str, Goal]) -> None:
    check_against_brute_force(*q)


@pytest.mark.slow
@settings(max_examples=40, deadline=None)
@given(queries(grid_maps(min_side=5, max_side=6)))
def test_route_is_shortest_with_the_landmark_heuristic(q: tuple[Map, str, Goal]) -> None:
    # 30 crossroads and more: A* with ALT bounds instead of plain Dijkstra.
    check_against_brute_force(*q)


@settings(max_examples=100, deadline=None)
@given(
    st.sampled_from(["A", "B", "C"]),
    st.sampled_from(["a1", "a2", "b1", "b2", "c1", "c2", "d1", "d2", "e1", "e2", "f1", "f2"]),
    st.lists(st.sampled_from(["A", "B", "C"]), max_size=3),
    st.sampled_from(list(Cost)),
)
def test_route_is_shortest_on_the_paper_map(
    paper_map: Map, goal: str, arrive_on: str, via: list[str], cost: Cost
) -> None:
    check_against_brute_force(paper_map, arrive_on, Goal(goal, tuple(via), cost=cost))


# -- plans of whole missions ----------------------------------------------------------


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_plans_chain_and_match_the_map(path: Path) -> None:
    text = path.read_text("utf-8")
    map_file = mission_map_path(parse_mission(text, str(path)))
    assert map_file is not None
    m = load_map(map_file)
    assert_plan_chains(m, compile_mission(text, m, file=str(path)))


@settings(max_examples=60, deadline=None)
@given(grid_maps(tables=False), st.data())
def test_random_go_missions_chain(m: Map, data: Any) -> None:
    crossroads = sorted(m.crossroads)
    start = data.draw(st.sampled_from(sorted(m.directed_paths)))
    goals = data.draw(st.lists(st.sampled_from(crossroads), min_size=1, max_size=6))
    text = f"start on {start}\n" + "".join(f"go to {g}\n" for g in goals)
    plan = compile_mission(text, m)
    assert_plan_chains(m, plan)
    assert m.directed_path(plan.end or start).destination == goals[-1]


def test_the_same_input_gives_the_same_plan(paper_map: Map) -> None:
    text = "start on d2\ngo to C\ngo to A via B\ngo to B optimize distance\n"
    first = compile_mission(text, paper_map)
    again = compile_mission(text, paper_map)
    fresh = compile_mission(text, load_map(str(ROOT / "maps" / "paper.yaml")))
    assert first == again
    assert first.steps == fresh.steps


def test_the_planning_graph_is_built_once_per_map(paper_map: Map) -> None:
    assert planning_graph(paper_map) is planning_graph(paper_map)
    other = load_map(str(ROOT / "maps" / "paper.yaml"))
    assert planning_graph(other) is not planning_graph(paper_map)


# A 3-way crossroad X: arriving from the west, straight on is a 7 m curve to Y and a
# right turn is a 3 m line to Y. Table 1: straight on is likelier than a right turn.
DETOUR = {
    "version": 1,
    "name": "detour",
    "crossroads": {
        "W0": {"x": -3.0, "y": 0.0},
        "X": {"x": 0.0, "y": 0.0},
        "Y": {"x": 0.0, "y": -3.0},
    },
    "paths": {
        "w": {"from": "W0.E", "to": "X.W"},
        "r": {"from": "X.S", "to": "Y.N"},
        "s": {
            "from": "X.E",
            "to": "Y.E",
            "geometry": {
                "points": [
                    {"x": 0.0, "y": 0.0},
                    {"x": 2.0, "y": 0.0},
                    {"x": 2.0, "y": -3.0},
                    {"x": 0.0, "y": -3.0},
                ]
            },
        },
    },
}


@pytest.mark.parametrize(
    ("cost", "action", "depart_on"),
    [
        (Cost.RELIABILITY, Action.FORWARD, "s1"),
        (Cost.TURNS, Action.FORWARD, "s1"),
        (Cost.DISTANCE, Action.RIGHT, "r1"),
    ],
)
def test_reliable_straight_beats_a_shorter_turn(cost: Cost, action: Action, depart_on: str) -> None:
    m = map_from_document(DETOUR)
    (step,) = plan_route(m, "w1", "Y", cost=cost)
    assert (step.action, step.depart_on) == (action, depart_on)


def test_default_cost_is_reliability() -> None:
    plan = compile_mission("start on w1\ngo to Y\n", map_from_document(DETOUR))
    assert plan.cost is Cost.RELIABILITY and plan.steps[0].depart_on == "s1"


@pytest.mark.parametrize("cost", list(Cost))
def test_replans_along_a_long_via_list_stay_shortest(paper_map: Map, cost: Cost) -> None:
    # A replan plans a suffix of the via list from wherever the robot is, on the
    # tables planning the whole list filled: each must still be the shortest.
    via = tuple("ABCBA"[i % 5] for i in range(20))
    goal = Goal("C", via, cost=cost)
    plan_route(paper_map, "d2", goal)
    for k in (0, 1, 9, 19, 20):
        ahead = dataclasses.replace(goal, via=via[k:])
        for arrive_on in ("a1", "c2", "f1", "d2"):
            check_against_brute_force(paper_map, arrive_on, ahead)


def test_via_points_are_remembered_by_each_step(paper_map: Map) -> None:
    steps = plan_route(paper_map, "d2", "A", via=("C", "B"))
    assert_valid_route(paper_map, "d2", steps, Goal("A", ("C", "B")))
    vias = [s.goal.via for s in steps if s.goal is not None]
    assert vias[0] == ("C", "B") and vias[-1] == ()
    assert all(len(a) >= len(b) for a, b in itertools.pairwise(vias))


def test_avoid_a_crossroad_allows_leaving_it(paper_map: Map) -> None:
    steps = plan_route(paper_map, "d2", "B", avoid=AvoidSet(crossroads=frozenset({"A"})))
    assert steps and all(paper_map.directed_path(s.depart_on).destination != "A" for s in steps)


def test_already_at_the_goal_needs_no_steps(paper_map: Map) -> None:
    assert plan_route(paper_map, "d2", "A") == ()


@pytest.mark.parametrize(
    ("arrive_on", "goal", "message"),
    [("zz", "A", "no directed path 'zz'"), ("d2", "Q", "no crossroad 'Q'")],
)
def test_plan_route_refuses_unknown_names(
    paper_map: Map, arrive_on: str, goal: str, message: str
) -> None:
    with pytest.raises(PlanError, match=message):
        plan_route(paper_map, arrive_on, goal)


def test_events_sit_between_the_steps(paper_map: Map) -> None:
    plan = compile_mission("start on d2\nwait 1 s\ndrive forward\nwait 2 s\nstop\n", paper_map)
    kinds = [
        (type(x).__name__, getattr(x, "kind", None), getattr(x, "seconds", None))
        for x in plan.timeline()
    ]
    assert kinds == [
        ("PlanEvent", EventKind.WAIT, 1.0),
        ("Step", None, None),
        ("PlanEvent", EventKind.WAIT, 2.0),
        ("PlanEvent", EventKind.STOP, None),
    ]


# -- replanning, for the executor -----------------------------------------------------


def test_localize_first_plan_is_completed_from_wherever_the_robot_is(paper_map: Map) -> None:
    text = (ROOT / "examples" / "missions" / "localize-then-go.mission").read_text("utf-8")
    plan = compile_mission(text, paper_map)
    assert plan.localize_first and plan.start is None and plan.steps == ()
    assert plan.events[0].kind is EventKind.LOCALIZE
    for arrive_on in sorted(paper_map.directed_paths):
        rest = continue_plan(paper_map, plan, arrive_on, task=1)
        assert rest.start == arrive_on
        assert_plan_chains(paper_map, rest)
        assert paper_map.directed_path(rest.end or arrive_on).destination == "A"
        assert [e.kind for e in rest.events] == [EventKind.WAIT]


def test_a_mis_turn_is_replanned_with_the_remaining_goal(paper_map: Map) -> None:
    plan = compile_mission("start on d2\ngo to A via C, B\ngo to C\n", paper_map)
    first = plan.steps[0]
    wrong = next(
        e.depart_on.name
        for e in paper_map.exits(first.arrive_on, first.action)
        if e.depart_on.name != first.depart_on
    )
    assert first.goal is not None
    rest = continue_plan(paper_map, plan, wrong, task=first.task, goal=first.goal)
    assert_plan_chains(paper_map, rest)
    assert {s.task for s in rest.steps} <= {0, 1}
    go_to_a = [s for s in rest.steps if s.task == 0]
    assert_valid_route(paper_map, wrong, tuple(go_to_a), first.goal)
    assert paper_map.directed_path(rest.end or wrong).destination == "C"


def test_continue_plan_reports_an_impossible_rest(paper_map: Map) -> None:
    plan = compile_mission("start on d2\ngo to C\nfollow b1\n", paper_map)
    with pytest.raises(PlanError, match="b1 starts at C"):
        continue_plan(paper_map, plan, "a1", task=1)

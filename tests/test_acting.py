"""A `go` leg's policy as the pilot reads it: each move is the policy's and the map's."""

from __future__ import annotations

import math

import pytest

from roomba_dsl.execute.acting import LegPolicy
from roomba_dsl.map.generate import generate_grid
from roomba_dsl.map.load import load_map, map_from_document
from roomba_dsl.map.model import Map
from roomba_dsl.mission.model import AvoidSet, Goal
from roomba_dsl.mission.policy import solve_goal
from tests.conftest import MAPS


def _cases() -> list[tuple[Map, Goal]]:
    """Every shipped map toward its last crossroad through its first; a small grid
    with an avoided crossroad; one whose robot always turns back (the goal cannot be
    reached from most paths)."""
    cases = []
    for path in sorted(MAPS.glob("*.yaml")):
        the_map = load_map(str(path))
        names = sorted(the_map.crossroads)
        cases.append((the_map, Goal(names[-1], via=(names[0],))))
    grid = map_from_document(generate_grid(4, 4, seed=0))
    names = sorted(grid.crossroads)
    cases.append((grid, Goal(names[0], avoid=AvoidSet(crossroads=frozenset({names[5]})))))
    back = generate_grid(2, 2, seed=0)
    back["reliability"] = {
        word: {"back": 1.0, "left": 0.0, "straight": 0.0, "right": 0.0}
        for word in ("forward", "back", "left", "right")
    }
    cases.append((map_from_document(back), Goal("X1_1")))
    return cases


@pytest.mark.parametrize(("the_map", "goal"), _cases(), ids=lambda c: getattr(c, "name", ""))
def test_a_move_is_the_policys_action_and_the_path_it_means_to_take(
    the_map: Map, goal: Goal
) -> None:
    policy = solve_goal(the_map, goal)
    leg = LegPolicy(policy)
    reachable = set()
    for stage in range(policy.done_stage + 2):  # past the done stage: read as done
        read = min(stage, policy.done_stage)
        for path in sorted(the_map.directed_paths):
            move = leg.move(path, stage)
            assert move.reachable == math.isfinite(policy.expected_cost(path, read))
            assert move.action is policy.action(path, read)
            if move.action is None:
                assert move.departs_on is None
            else:
                departs = the_map.depart_for(path, move.action.intended_turn)
                assert departs is not None and move.departs_on == departs.name
            assert leg.move(path, stage) is move  # read once, then remembered
            reachable.add(move.reachable)
    assert True in reachable

"""Compiling the shipped example missions, and what each of them must do."""

from __future__ import annotations

from pathlib import Path

import pytest

from roomba_dsl.map.load import load_map
from roomba_dsl.map.model import Action, Map
from roomba_dsl.mission.compile import compile_mission, mission_map_path
from roomba_dsl.mission.model import EventKind, Plan
from roomba_dsl.mission.parse import parse_mission

EXAMPLES_DIR = Path(__file__).resolve().parent.parent / "examples" / "missions"
EXAMPLES = sorted(EXAMPLES_DIR.glob("*.mission"))


def compile_example(name: str) -> tuple[Plan, Map]:
    path = EXAMPLES_DIR / name
    text = path.read_text("utf-8")
    map_file = mission_map_path(parse_mission(text, str(path)))
    assert map_file is not None, f"{name} names no map"
    the_map = load_map(map_file)
    return compile_mission(text, the_map, file=str(path)), the_map


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_every_example_compiles_without_warnings(path: Path) -> None:
    plan, _ = compile_example(path.name)
    assert plan.warnings == ()
    assert plan.steps or plan.localize_first


def test_there_is_an_example_per_statement() -> None:
    names = {p.stem for p in EXAMPLES}
    for statement in (
        "map",
        "start",
        "optimize",
        "go",
        "follow",
        "drive",
        "wait",
        "repeat",
        "stop",
    ):
        assert f"statement-{statement}" in names


def test_paper_tour_drives_every_path_once_with_six_forwards() -> None:
    plan, the_map = compile_example("paper-tour.mission")
    assert [a.code for a in plan.actions] == [1, 1, 1, 1, 1, 1]
    driven = [the_map.directed_path(s.depart_on).path for s in plan.steps]
    assert sorted(driven) == sorted(the_map.paths)
    assert plan.end == plan.start == "d2"
    assert [s.depart_on for s in plan.steps] == ["a1", "e2", "b2", "f2", "c2", "d2"]


def test_deliver_goes_store_workstation_store() -> None:
    plan, the_map = compile_example("deliver.mission")
    store, workstation = the_map.stations["store"], the_map.stations["workstation1"]
    arrivals = [the_map.directed_path(s.depart_on).destination for s in plan.steps]
    first_leg = [s for s in plan.steps if s.task == 0]
    assert the_map.directed_path(first_leg[-1].depart_on).destination == workstation
    assert arrivals[-1] == store
    assert [e.kind for e in plan.events] == [EventKind.WAIT, EventKind.STOP]
    assert plan.events[0].before_step == len(first_leg)


def test_patrol_repeats_its_round() -> None:
    plan, the_map = compile_example("patrol.mission")
    ends = [the_map.directed_path(s.depart_on).destination for s in plan.steps]
    assert ends == ["C", "A"] * 3
    assert sum(e.kind is EventKind.WAIT for e in plan.events) == 6


def test_localize_then_go_plans_after_localizing() -> None:
    plan, _ = compile_example("localize-then-go.mission")
    assert plan.localize_first and plan.start is None and plan.steps == ()
    assert plan.to_json()["length_m"] is None and plan.to_json()["p_success"] is None


def test_drive_example_uses_each_action() -> None:
    plan, _ = compile_example("statement-drive.mission")
    assert set(plan.actions) == set(Action)


def test_plan_json_has_the_fixed_keys() -> None:
    plan, _ = compile_example("statement-go.mission")
    doc = plan.to_json()
    assert {"steps", "length_m", "p_success"} <= doc.keys()
    for step in doc["steps"]:  # type: ignore[attr-defined]
        assert {"crossroad", "arrive_on", "action", "depart_on", "p"} <= step.keys()

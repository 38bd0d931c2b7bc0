"""`compile --json` writes its plan with cli.json_text: the same text json.dumps gives."""

from __future__ import annotations

import json

import pytest

from roomba_dsl.cli.json_text import dumps_indented
from roomba_dsl.mission.load import compile_mission_file
from tests.conftest import ROOT

MISSIONS = sorted((ROOT / "examples" / "missions").glob("*.mission"))

AWKWARD: list[object] = [
    {},
    [],
    (),
    "plain",
    'ünïcødé \u2603 \n\t"quoted" \\ \x00',
    [float("nan"), float("inf"), -float("inf"), -0.0, 1e-320, 1e300, 0.1 + 0.2],
    [True, False, None, 0, -7, 10**40],
    {"nested": {"empty": {}, "list": [[], [{}], ({"t": (1, 2)},)]}},
    {7: "int", 2.5: "float", True: "true", False: "false", None: "none", "s": "str"},
    {"nan": float("nan"), "inf": float("inf"), "-inf": -float("inf"), "p": 0.25, "n": 3},
]


@pytest.mark.parametrize("mission", MISSIONS, ids=[m.name for m in MISSIONS])
def test_every_example_plan_is_written_as_json_dumps_writes_it(mission: object) -> None:
    plan = compile_mission_file(str(mission), None).plan
    doc = plan.to_json()
    assert dumps_indented(doc) == json.dumps(doc, indent=2)


@pytest.mark.parametrize("value", AWKWARD, ids=range(len(AWKWARD)))
@pytest.mark.parametrize("indent", [2, 4, 0])
def test_awkward_values_are_written_as_json_dumps_writes_them(value: object, indent: int) -> None:
    assert dumps_indented(value, indent) == json.dumps(value, indent=indent)


@pytest.mark.parametrize("value", [{"x": object()}, [{1, 2}], {(1, 2): "tuple key"}])
def test_what_json_cannot_write_is_a_type_error(value: object) -> None:
    with pytest.raises(TypeError):
        json.dumps(value, indent=2)
    with pytest.raises(TypeError):
        dumps_indented(value)

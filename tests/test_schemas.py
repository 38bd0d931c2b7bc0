"""The JSON Schemas of maps, scenarios and profiles: printed by `roomba-dsl schema`, true
to the code that reads the files, and bounding every number."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator
from typing import Any

import jsonschema
import pytest

from roomba_dsl.cli import main
from roomba_dsl.localize.profile import PROFILE_SCHEMA
from roomba_dsl.map.schema import MAP_SCHEMA, Schema, check_schema
from roomba_dsl.map.yamlio import load_yaml
from roomba_dsl.robot.oi import is_packet_id
from roomba_dsl.sim import scenario as scenario_module
from roomba_dsl.sim.floor import FloorParams
from roomba_dsl.sim.scenario import SCENARIO_SCHEMA
from tests.conftest import ROOT

SCHEMAS = [MAP_SCHEMA, SCENARIO_SCHEMA, PROFILE_SCHEMA]


def _document(schema: Schema) -> dict[str, Any]:
    document: dict[str, Any] = json.loads(schema.text())
    return document


@pytest.mark.parametrize("schema", SCHEMAS, ids=lambda s: s.name)
def test_schema_command_prints_the_shipped_2020_12_schema(
    schema: Schema, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["schema", schema.name]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == _document(schema)
    jsonschema.Draft202012Validator.check_schema(printed)


def _numbers(node: Any, where: str = "") -> Iterator[tuple[str, dict[str, Any]]]:
    if isinstance(node, dict):
        types = node.get("type")
        types = types if isinstance(types, list) else [types]
        if {"number", "integer"} & set(types):
            yield where, node
        for key, child in node.items():
            yield from _numbers(child, f"{where}/{key}")
    elif isinstance(node, list):
        for i, child in enumerate(node):
            yield from _numbers(child, f"{where}/{i}")


@pytest.mark.parametrize("schema", SCHEMAS, ids=lambda s: s.name)
def test_every_number_has_both_bounds(schema: Schema) -> None:
    # A bound is what refuses a 400-digit whole number before float() would overflow.
    found = list(_numbers(_document(schema)))
    assert found
    for where, node in found:
        assert {"minimum", "exclusiveMinimum"} & set(node), where
        assert {"maximum", "exclusiveMaximum"} & set(node), where


def test_scenario_floor_keys_are_the_floor_parameters() -> None:
    floor = _document(SCENARIO_SCHEMA)["$defs"]["floor"]["properties"]
    kinds = {f.name: f.type for f in dataclasses.fields(FloorParams)}
    assert set(floor) == set(kinds)
    for key, annotation in kinds.items():
        want = {"int": "integer", "float": "number"}.get(annotation, "array")
        assert floor[key]["type"] == want, key


def test_scenario_packet_range_holds_only_sensor_packets() -> None:
    items = _document(SCENARIO_SCHEMA)["$defs"]["fault"]["properties"]["packets"]["items"]
    assert all(is_packet_id(i) for i in range(items["minimum"], items["maximum"] + 1))


def test_scenario_fault_kinds_are_the_enum() -> None:
    kinds = _document(SCENARIO_SCHEMA)["$defs"]["fault"]["properties"]["kind"]["enum"]
    assert kinds == [kind.value for kind in scenario_module.FaultKind]


def _values(text: str) -> Any:
    # Our reader: PyYAML's own would read the key `on` as true (YAML 1.1).
    located, diagnostics = load_yaml("example.yaml", text.encode())
    assert located is not None, diagnostics
    return located.value


@pytest.mark.parametrize(
    ("schema", "text"),
    [
        (PROFILE_SCHEMA, (ROOT / "roomba_dsl" / "data" / "roomba521.yaml").read_text()),
        (SCENARIO_SCHEMA, (scenario_module.__doc__ or "").split("::", 1)[1]),
    ],
    ids=["packaged-profile", "scenario-example"],
)
def test_editors_accept_what_the_tool_accepts(schema: Schema, text: str) -> None:
    # An editor validates with the plain schema; our own keywords are annotations to it.
    jsonschema.Draft202012Validator(_document(schema)).validate(_values(text))


def test_the_scenario_seed_range_is_the_one_the_device_serves() -> None:
    seed = _document(SCENARIO_SCHEMA)["properties"]["seed"]
    assert (seed["minimum"], seed["maximum"]) == (0, scenario_module.MAX_SEED)


_KIND_FILES = {
    "map": [*ROOT.glob("maps/*.yaml"), *ROOT.glob("tests/data/maps/**/*.yaml")],
    "scenario": sorted(ROOT.glob("tests/data/scenarios/**/*.yaml")),
    "profile": [
        ROOT / "roomba_dsl" / "data" / "roomba521.yaml",
        *ROOT.glob("tests/data/profiles/**/*.yaml"),
    ],
}
_CASES = [(schema, path) for schema in SCHEMAS for path in sorted(_KIND_FILES[schema.name])]


@pytest.mark.parametrize(("schema", "path"), _CASES, ids=[f"{s.name}-{p.name}" for s, p in _CASES])
def test_jsonschema_rs_shortcut_gives_jsonschemas_diagnostics(schema: Schema, path: Any) -> None:
    # check_schema skips jsonschema (and its import) where jsonschema-rs accepts the
    # document: it must never accept one that jsonschema finds a problem in.
    located, _ = load_yaml(str(path), path.read_bytes())
    if located is None:
        pytest.skip("not YAML: no schema check")
    assert check_schema(located, schema, accelerated=True) == check_schema(
        located, schema, accelerated=False
    )

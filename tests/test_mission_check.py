"""Semantic checks, driven by data: each mission in tests/data/missions/{valid,invalid}/
marks the lines that must get a diagnostic with a trailing `# expect: CODE ...`.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from roomba_dsl.errors import MissionError, Severity
from roomba_dsl.map.load import load_map
from roomba_dsl.map.model import Map
from roomba_dsl.mission.compile import compile_mission, mission_map_path
from roomba_dsl.mission.parse import parse_mission

DATA = Path(__file__).resolve().parent / "data" / "missions"
INVALID = sorted((DATA / "invalid").glob("*.mission"))
VALID = sorted((DATA / "valid").glob("*.mission"))
EXPECT = re.compile(r"#\s*expect:\s*([A-Z0-9 ]+)$")


def expected(path: Path) -> list[tuple[int, str]]:
    out = []
    for number, line in enumerate(path.read_text("utf-8").splitlines(), start=1):
        match = EXPECT.search(line.rstrip())
        if match:
            out.extend((number, code) for code in match[1].split())
    return sorted(out)


def map_of(path: Path) -> Map:
    file = mission_map_path(parse_mission(path.read_text("utf-8"), str(path)))
    assert file is not None
    return load_map(file)


@pytest.mark.parametrize("path", INVALID, ids=lambda p: p.name)
def test_invalid_mission_gives_exactly_the_expected_errors(path: Path) -> None:
    want = expected(path)
    assert want, f"{path.name} marks no expected diagnostic"
    with pytest.raises(MissionError) as info:
        compile_mission(path.read_text("utf-8"), map_of(path), file=str(path))
    diags = info.value.diagnostics
    got = sorted((d.span.line, d.code) for d in diags if d.span is not None)
    assert got == [w for w in want if not w[1].startswith("W")]
    assert all(d.span is not None and d.span.file == str(path) for d in diags)
    assert all(d.severity is Severity.ERROR for d in diags)


@pytest.mark.parametrize("path", VALID, ids=lambda p: p.name)
def test_valid_mission_compiles_with_exactly_the_expected_warnings(path: Path) -> None:
    plan = compile_mission(path.read_text("utf-8"), map_of(path), file=str(path))
    got = sorted((w.span.line, w.code) for w in plan.warnings if w.span is not None)
    assert got == expected(path)
    assert all(w.severity is Severity.WARNING for w in plan.warnings)


def errors(text: str, the_map: Map) -> list[tuple[str, str, str | None]]:
    with pytest.raises(MissionError) as info:
        compile_mission(text, the_map, file="m.mission")
    return [(d.code, d.message, d.hint) for d in info.value.diagnostics]


def test_unknown_names_suggest_the_close_one(paper_map: Map) -> None:
    (e1, e2, e3, e4) = errors(
        "start on d2\ngo to storee\ngo to A avoid bb\nfollow d\nstart on A\n", paper_map
    )
    assert e1[0] == "E201" and e1[2] == "did you mean 'store'?"
    assert e2[0] == "E203" and e2[2] == "did you mean 'b'?"
    assert e3[0] == "E202" and e3[2] == "say which way: d1 or d2"
    assert e4[0] == "E208"


def test_a_crossroad_where_a_directed_path_is_wanted_lists_the_arrivals(paper_map: Map) -> None:
    ((code, message, hint),) = errors("start on A\n", paper_map)
    assert code == "E202" and "'A'" in message
    assert hint == "'A' is a crossroad; name a directed path (into it: a2, c2, d1, d2)"


def test_follow_chain_error_names_both_ends(paper_map: Map) -> None:
    ((code, message, hint),) = errors("start on d2\nfollow a1 c1\n", paper_map)
    assert code == "E204"
    assert message == "a1 ends at B, but c1 starts at A: the chain does not connect"
    assert hint is not None and "a2" in hint


def test_all_semantic_errors_in_one_pass_in_order(paper_map: Map) -> None:
    text = "start on d2\ngo to Q\ndrive sideways\nwait 1 h\ngo A -> B\ngo to C avoid b, c\n"
    codes = [c for c, _, _ in errors(text, paper_map)]
    # The unknown goal leaves the state unknown: the later `go A -> B` is not blamed.
    assert codes == ["E201", "E205", "E207", "E302"] or codes == ["E201", "E205", "E207"]


def test_an_error_in_a_repeat_is_reported_once(paper_map: Map) -> None:
    text = "start on d2\nrepeat 5 {\n  go to C\n  go A -> B\n}\n"
    assert [c for c, _, _ in errors(text, paper_map)] == ["E301"]


def test_a_wrong_start_is_told_in_the_missions_own_station_names(warehouse_map: Map) -> None:
    text = "start on s2\ngo to packing\ngo store -> workstation1\n"
    ((code, message, _hint),) = errors(text, warehouse_map)
    assert code == "E301"
    assert message == "here the robot is at PK (packing), arriving on r1, not at ST (store)"


def test_avoid_that_cuts_off_the_goal_says_so(paper_map: Map) -> None:
    ((code, message, hint),) = errors("start on d2\ngo to C avoid b, c\n", paper_map)
    assert code == "E302"
    assert message.startswith("no route from A (arriving on d2) to C avoiding")
    assert hint is not None and "cuts it off" in hint


def test_station_names_resolve_to_their_crossroads(paper_map: Map) -> None:
    plan = compile_mission("start on d2\ngo store -> workstation\n", paper_map)
    assert plan.steps[-1].depart_on in {d.name for d in paper_map.arriving("C")}

"""The editor layer without a protocol: tokens, diagnostics (the same as compile's),
the map cache, completion, hover, definition, symbols and map files."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from roomba_dsl.errors import DiagnosticsError
from roomba_dsl.lsp.analysis import analyze, carried_over, check_text
from roomba_dsl.lsp.complete import ItemKind, complete
from roomba_dsl.lsp.lookup import definition, hover
from roomba_dsl.lsp.mapfile import crossroad_definition, is_map_text, map_diagnostics
from roomba_dsl.lsp.maps import MapCache
from roomba_dsl.lsp.symbols import symbols
from roomba_dsl.lsp.tokens import Kind, tokenize
from roomba_dsl.map.load import load_map_bytes, validate_map
from roomba_dsl.map.model import Map
from roomba_dsl.mission import ast
from roomba_dsl.mission.load import compile_mission_file
from roomba_dsl.mission.parse import parse_mission

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = sorted((ROOT / "examples" / "missions").glob("*.mission"))
DATA = ROOT / "tests" / "data"
TEST_MISSIONS = sorted((DATA / "missions").glob("*/*.mission"))
MAPS = sorted((ROOT / "maps").glob("*.yaml"))
# An editor holds text: the map that is not UTF-8 cannot be open in one.
INVALID_MAPS = [
    p for p in sorted((DATA / "maps" / "invalid").glob("*.yaml")) if "utf8" not in p.name
]
PAPER = ROOT / "maps" / "paper.yaml"
EXPECT = re.compile(r"#\s*expect:\s*([A-Z0-9 ]+)$")


@pytest.fixture
def maps() -> MapCache:
    return MapCache()


def mission_at(tmp_path: Path, text: str, name: str = "m.mission") -> tuple[str, str]:
    """A mission file next to a copy of the paper map; (path, text)."""
    (tmp_path / "paper.yaml").write_bytes(PAPER.read_bytes())
    path = tmp_path / name
    path.write_text(text, "utf-8")
    return str(path), text


# -- tokens --------------------------------------------------------------------------------


@pytest.mark.parametrize("path", EXAMPLES + TEST_MISSIONS, ids=lambda p: p.name)
def test_tokens_give_the_text_back_and_every_parsed_word_is_a_name_token(path: Path) -> None:
    text = path.read_text("utf-8")
    tokens = tokenize(text)
    assert "".join(t.text for t in tokens) == text
    names = {(t.line, t.column) for t in tokens if t.kind is Kind.NAME}
    words = [w for s in parse_mission(text).statements for w in _words(s)]
    assert words and all((w.span.line, w.span.column) in names for w in words)


def _words(stmt: ast.Statement) -> list[ast.Word]:
    match stmt:
        case ast.Go():
            out = [stmt.goal] + ([stmt.origin] if stmt.origin else [])
            for clause in stmt.clauses:
                if isinstance(clause, (ast.Via, ast.Avoid)):
                    out += clause.names
            return out
        case ast.Follow(paths=words) | ast.Drive(actions=words):
            return list(words)
        case ast.StartOn(path=word) | ast.Optimize(cost=word) | ast.Wait(unit=word):
            return [word]
        case ast.Repeat(body=body):
            return [w for s in body for w in _words(s)]
    return []


def test_broken_text_still_tokenizes() -> None:
    kinds = [
        (t.kind, t.text) for t in tokenize("go to 'sto\nwait @") if t.is_code or t.text.strip()
    ]
    assert kinds == [
        (Kind.KEYWORD, "go"),
        (Kind.KEYWORD, "to"),
        (Kind.ERROR, "'"),
        (Kind.NAME, "sto"),
        (Kind.KEYWORD, "wait"),
        (Kind.ERROR, "@"),
    ]


# -- diagnostics: the same as compile's ------------------------------------------------------


def expected(path: Path) -> list[tuple[int, str]]:
    out = []
    for number, line in enumerate(path.read_text("utf-8").splitlines(), start=1):
        match = EXPECT.search(line.rstrip())
        if match:
            out += [(number, code) for code in match[1].split()]
    return sorted(out)


@pytest.mark.parametrize("path", TEST_MISSIONS, ids=lambda p: p.name)
def test_diagnostics_are_the_compilers_with_warnings_kept(path: Path, maps: MapCache) -> None:
    found = analyze(path.read_text("utf-8"), str(path), maps)
    assert sorted((d.span.line, d.code) for d in found.diagnostics if d.span) == expected(path)
    try:
        compile_mission_file(str(path), None)
    except DiagnosticsError as exc:
        assert set(exc.diagnostics) <= set(found.diagnostics)  # same codes, spans, hints


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_missions_have_the_compilers_warnings(path: Path, maps: MapCache) -> None:
    found = analyze(path.read_text("utf-8"), str(path), maps)
    assert found.plan is not None
    assert found.diagnostics == compile_mission_file(str(path), None).warnings


def test_syntax_error_still_finds_the_map(tmp_path: Path, maps: MapCache) -> None:
    file, text = mission_at(tmp_path, 'map "paper.yaml"\nstart on d2\ngo to\n')
    found = analyze(text, file, maps)
    assert [(d.code, d.span.line if d.span else 0) for d in found.diagnostics] == [("S101", 3)]
    assert found.mission is None and found.the_map is not None


@pytest.mark.parametrize(
    ("text", "code", "words"),
    [
        ("start on d2\n", "L101", "no map"),
        ('map "nowhere.yaml"\nstart on d2\n', "L102", "no such map file"),
        ('map "bad.yaml"\nstart on d2\n', "L103", "YAML syntax"),
        ('map "broken.yaml"\nstart on d2\n', "L103", "unknown crossroad"),
    ],
)
def test_a_mission_whose_map_cannot_be_used_says_why_on_its_map_line(
    tmp_path: Path, maps: MapCache, text: str, code: str, words: str
) -> None:
    (tmp_path / "bad.yaml").write_text("version: 1\ncrossroads: {A: [\n", "utf-8")
    broken = PAPER.read_text("utf-8").replace("to: B.W", "to: Q.W")
    (tmp_path / "broken.yaml").write_text(broken, "utf-8")
    file, text = mission_at(tmp_path, text)
    (diag,) = analyze(text, file, maps).diagnostics
    assert diag.code == code and words in diag.message
    assert diag.span is not None and diag.span.line == 1


def test_planner_diagnostics_carry_over_only_on_untouched_lines(
    tmp_path: Path, maps: MapCache
) -> None:
    file, text = mission_at(tmp_path, 'map "paper.yaml"\nstart on d2\ngo A -> C avoid b, c\n')
    before = analyze(text, file, maps)
    assert [d.code for d in before.plan_diagnostics] == ["E302"]
    same_line = check_text(text + "wait 1 s\n", file, maps)
    assert carried_over(before, same_line) == before.plan_diagnostics
    edited = check_text(text.replace("avoid b, c", "avoid b"), file, maps)
    assert carried_over(before, edited) == ()


# -- the map cache -----------------------------------------------------------------------------


def test_a_map_is_loaded_once_per_change_on_disk(tmp_path: Path) -> None:
    loads: list[str] = []

    def loader(file: str, data: bytes) -> Map:
        loads.append(file)
        return load_map_bytes(file, data)

    maps = MapCache(loader)
    path = tmp_path / "paper.yaml"
    path.write_bytes(PAPER.read_bytes())
    first = maps.get(str(path))
    assert maps.get(str(path)) is first and len(loads) == 1
    os.utime(path, ns=(1, 1))  # touched, same bytes: read and hashed, not loaded
    assert maps.get(str(path)) is first and len(loads) == 1
    path.write_text(PAPER.read_text("utf-8").replace("store: A", "store: B"), "utf-8")
    second = maps.get(str(path))
    assert len(loads) == 2 and second.version == 2
    assert second.map is not None and second.map.stations["store"] == "B"
    path.unlink()
    assert maps.get(str(path)).unreadable == "no such map file"


# -- completion --------------------------------------------------------------------------------


def labels(text: str, the_map: Map | None, column: int | None = None) -> list[str]:
    line = text.count("\n") + 1
    column = column or len(text.rsplit("\n", 1)[-1]) + 1
    return [i.label for i in complete(tokenize(text), the_map, line, column).items]


def test_completion_at_the_start_of_a_line_offers_the_statements(paper_map: Map) -> None:
    found = complete(tokenize("start on d2\n"), paper_map, 2, 1)
    assert {i.kind for i in found.items} == {ItemKind.STATEMENT}
    first_words = {i.label.split()[0] for i in found.items}
    assert first_words == set(ast.KEYWORDS) - {"on", "to", "unknown", "via", "avoid"}


@pytest.mark.parametrize(
    ("text", "want"),
    [
        ("go to ", ["A", "B", "C", "store", "workstation"]),
        ("go ", ["to", "A", "B", "C", "store", "workstation"]),
        ("go A ", ["->"]),
        ("go A -> C via B, ", ["A", "B", "C", "store", "workstation"]),
        ("go to C ", ["via", "avoid", "optimize"]),
        ("go to C via B ", ["avoid", "optimize"]),
        ("go to C optimize ", ["reliability", "distance", "turns"]),
        ("start ", ["on", "unknown"]),
        ("follow a1 ", ["e2", "e1", "a2", "b2"]),  # those leaving B, where a1 ends
        ("drive forward ", ["forward", "back", "left", "right"]),
        ("wait 5 ", ["s", "ms", "min"]),
        ("wait ", []),
        ("repeat 2 { go to ", ["A", "B", "C", "store", "workstation"]),
        ("go to w", ["workstation"]),
        ("go to 'w", ["workstation"]),
        ("stop  # go to ", []),
    ],
)
def test_completion_offers_what_fits_there(paper_map: Map, text: str, want: list[str]) -> None:
    assert labels(text, paper_map) == want


def test_completion_replaces_the_word_being_typed_and_quotes_keywords() -> None:
    the_map = load_map_bytes(
        "m.yaml",
        b"version: 1\ncrossroads: {start: {x: 0, y: 0}, B: {x: 1, y: 0}}\n"
        b"paths: {a: {from: start.E, to: B.W}}\n",
    )
    found = complete(tokenize("go to 'st"), the_map, 1, 10)
    assert found.start_column == 7
    assert [(i.label, i.insert) for i in found.items] == [("start", "'start'")]  # B: no match


def test_completion_lists_directed_paths_with_their_ends(paper_map: Map) -> None:
    found = complete(tokenize("start on "), paper_map, 1, 10)
    a1 = next(i for i in found.items if i.label == "a1")
    assert a1.detail == "directed path: A.E -> B.W, 2.50 m"


# -- hover and definition -------------------------------------------------------------------


def test_hover_on_names_says_what_they_are_on_the_map(tmp_path: Path, maps: MapCache) -> None:
    file, text = mission_at(
        tmp_path, 'map "paper.yaml"\nstart on d2\ngo A -> workstation avoid b\ndrive left\n'
    )
    found = analyze(text, file, maps)
    station = hover(found, 3, 10)
    assert station is not None and station.startswith("**station `workstation`** at crossroad `C`")
    assert "| N | `b1` | B | `b2` |" in station  # C's branches and the paths there
    directed = hover(found, 2, 10)
    assert directed is not None and "from `A.N` to `A.W`" in directed
    path = hover(found, 3, 27)
    assert path is not None and path.startswith("**path `b`** between `C.N` and `B.S`")
    action = hover(found, 4, 8)
    assert action is not None and "code 3" in action and "left 0.70" in action


def test_hover_on_a_go_line_shows_its_steps(tmp_path: Path, maps: MapCache) -> None:
    file, text = mission_at(tmp_path, 'map "paper.yaml"\nstart on d2\ngo A -> C\n')
    found = analyze(text, file, maps)
    shown = hover(found, 3, 1)
    assert found.plan is not None and shown is not None
    steps = found.plan.steps
    assert shown.startswith(f"**{len(steps)} steps**: A -> ")
    for step in steps:
        row = f"| {step.crossroad} | {step.arrive_on} | {step.action.word} ({step.action.code}) "
        assert row in shown and f"| {step.p:.2f} |" in shown


def test_definition_jumps_to_the_names_line_in_the_map(tmp_path: Path, maps: MapCache) -> None:
    file, text = mission_at(tmp_path, 'map "paper.yaml"\nstart on d2\ngo to workstation\n')
    found = analyze(text, file, maps)
    lines = (tmp_path / "paper.yaml").read_text("utf-8").splitlines()
    station = definition(found, maps, 3, 8)
    assert station is not None and lines[station.line - 1].strip().startswith("workstation:")
    path = definition(found, maps, 2, 10)  # d2 ▶ path d
    assert path is not None and lines[path.line - 1].strip() == "d:"
    the_map = definition(found, maps, 1, 6)
    assert the_map is not None and (the_map.file, the_map.line) == (str(tmp_path / "paper.yaml"), 1)


def test_symbols_outline_the_statements(maps: MapCache) -> None:
    path = ROOT / "examples" / "missions" / "statement-repeat.mission"
    found = analyze(path.read_text("utf-8"), str(path), maps)
    assert found.mission is not None
    outline = [(s.name, [c.name for c in s.children]) for s in symbols(found.mission, found.tokens)]
    assert outline == [
        ('map "../../maps/paper.yaml"', []),
        ("start on d2", []),
        ("repeat 2", ["drive forward forward", "repeat 2"]),
    ]


# -- map files -------------------------------------------------------------------------------


@pytest.mark.parametrize("path", INVALID_MAPS, ids=lambda p: p.name)
def test_map_files_get_the_validators_diagnostics(path: Path) -> None:
    text = path.read_text("utf-8")
    assert list(map_diagnostics(text, str(path))) == validate_map(str(path))
    semantic = map_diagnostics(text, str(path), schema=False)
    assert all(d.code.startswith("M2") for d in semantic)


@pytest.mark.parametrize("path", MAPS, ids=lambda p: p.name)
def test_a_path_end_goes_to_its_crossroad(path: Path) -> None:
    text = path.read_text("utf-8")
    # A shipped map has no errors; its warnings are validate's (W201: marks at dead ends).
    assert is_map_text(text) and list(map_diagnostics(text, str(path))) == validate_map(str(path))
    lines = text.splitlines()
    ends = [
        (n, m)
        for n, line in enumerate(lines, 1)
        for m in re.finditer(r"(?:from|to): (\w+)\.", line)
    ]
    assert ends
    for number, match in ends:
        span = crossroad_definition(text, str(path), number, match.start(1) + 1)
        assert span is not None, lines[number - 1]
        assert lines[span.line - 1].strip().startswith(f"{match[1]}:")


def test_other_yaml_is_not_a_map() -> None:
    assert not is_map_text("name: ci\njobs: {}\n")


def test_the_editor_checks_the_stations_of_maps_up_to_a_size(
    capsys: pytest.CaptureFixture[str],
) -> None:
    import json

    from roomba_dsl.cli import main
    from roomba_dsl.lsp.lookalikes import MAX_PATHS, checks_stations, station_warnings
    from roomba_dsl.map.generate import generate_grid
    from roomba_dsl.map.load import map_from_document

    small = map_from_document(generate_grid(30, 30))
    big = map_from_document(generate_grid(60, 60))
    assert len(small.directed_paths) <= MAX_PATHS < len(big.directed_paths)
    assert checks_stations(small) and not checks_stations(big)
    lookalike = ROOT / "maps" / "lookalike.yaml"
    text = lookalike.read_text("utf-8")
    found = station_warnings(load_map_bytes(str(lookalike), text.encode()), text, str(lookalike))
    assert main(["validate", "--json", str(lookalike)]) == 0
    validated = json.loads(capsys.readouterr().out)
    assert [(d.code, d.span.line if d.span else 0, d.message) for d in found] == [
        (d["code"], d["line"], d["message"]) for d in validated
    ]

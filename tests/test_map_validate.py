"""`roomba-dsl validate`: every shipped map is valid; every broken one says exactly why."""

from __future__ import annotations

import gc
import json
import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from roomba_dsl.cli import main
from roomba_dsl.errors import MapError, Severity
from roomba_dsl.map import load as load_module
from roomba_dsl.map.load import load_map, load_map_bytes, validate_map
from tests.conftest import DATA, MAPS, assert_expected_diagnostics

INVALID = sorted((DATA / "maps" / "invalid").glob("*.yaml"))
SHIPPED = sorted(MAPS.glob("*.yaml"))
WARNINGS = sorted((DATA / "maps" / "warnings").glob("*.yaml"))


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_every_shipped_map_is_valid(path: Path) -> None:
    # The marked lookalike map lays marks at a bend and a dead end: W201 says they are
    # read only on a floor taped with crossroad stubs (as docs/robot.md asks for).
    found = [d.code for d in validate_map(str(path))]
    assert found == (["W201"] * 3 if path.stem == "lookalike-marked" else [])


@pytest.mark.parametrize("path", INVALID, ids=lambda p: p.name)
def test_invalid_map_gives_its_diagnostics(path: Path) -> None:
    assert_expected_diagnostics(validate_map(str(path)), path.with_suffix(".expected"))


@pytest.mark.parametrize("path", WARNINGS, ids=lambda p: p.name)
def test_a_map_with_warnings_loads_and_validate_shows_them(
    path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    diagnostics = validate_map(str(path))
    assert_expected_diagnostics(diagnostics, path.with_suffix(".expected"))
    assert {d.severity for d in diagnostics} == {Severity.WARNING}
    load_map(str(path))  # a warning does not stop the map
    assert main(["validate", str(path)]) == 0
    err = capsys.readouterr().err
    assert "warning[W" in err and "hint: " in err


def test_warnings_folder_covers_every_warning_code() -> None:
    documented = set(re.findall(r"W\d{3}", load_module.__doc__ or ""))
    covered = {
        line.split()[0]
        for path in WARNINGS
        for line in path.with_suffix(".expected").read_text().splitlines()
        if line
    }
    assert documented and documented <= covered, sorted(documented - covered)


def test_invalid_folder_covers_every_diagnostic_code() -> None:
    documented = set(re.findall(r"M\d{3}", load_module.__doc__ or ""))
    documented |= {"M001", "M002", "M003", "M004", "M101", "M102", "M103", "M104", "M105", "M106"}
    covered = {
        line.split()[0]
        for path in INVALID
        for line in path.with_suffix(".expected").read_text().splitlines()
        if line
    }
    assert documented <= covered, sorted(documented - covered)


def test_cli_exit_codes_and_rendering(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", str(MAPS / "paper.yaml")]) == 0
    bad = DATA / "maps" / "invalid" / "M201-unknown-crossroad.yaml"
    assert main(["validate", str(bad)]) == 1
    err = capsys.readouterr().err
    assert f"{bad}:6:22: error[M201]: path 'a': unknown crossroad 'BB'" in err
    assert "hint: did you mean 'B'?" in err
    assert "^~~~" in err  # the caret under the source line
    assert main(["validate", "no/such/map.yaml"]) == 2


def test_cli_json_lists_every_problem(capsys: pytest.CaptureFixture[str]) -> None:
    bad = DATA / "maps" / "invalid" / "M209-M210-names.yaml"
    assert main(["validate", "--json", str(bad)]) == 1
    diags = json.loads(capsys.readouterr().out)
    assert [d["code"] for d in diags] == ["M209", "M209", "M210"]
    assert {"severity", "code", "message", "file", "line", "column", "hint"} <= set(diags[0])


def test_huge_file_is_refused_quickly(tmp_path: Path) -> None:
    big = tmp_path / "big.yaml"
    big.write_bytes(b"version: 1\n" + b"# padding\n" * 5_300_000)  # ~50 MB
    with pytest.raises(MapError) as info:
        load_map(str(big))
    assert info.value.diagnostics[0].code == "M004"


@pytest.mark.parametrize(
    "data",
    [b"", b"\x00\x01\x02binary", b"\xff\xfe\x00", b"[1, 2", b"- a\n- b\n", b"42", b"---\n---\n"],
)
def test_broken_input_is_a_map_error(data: bytes) -> None:
    with pytest.raises(MapError):
        load_map_bytes("broken.yaml", data)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=300))
def test_random_bytes_only_raise_our_errors(data: bytes) -> None:
    _assert_valid_or_located("random.yaml", data)


yaml_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-5, 5),
    st.floats(-10, 10),
    st.sampled_from(["A", "B", "A.E", "B.W", "forward", "left", "x", "y", "E", "1", "points"]),
)
yaml_values = st.recursive(
    yaml_scalars,
    lambda inner: (
        st.lists(inner, max_size=4)
        | st.dictionaries(
            st.sampled_from(
                [
                    "version",
                    "crossroads",
                    "paths",
                    "from",
                    "to",
                    "x",
                    "y",
                    "A",
                    "B",
                    "a",
                    "geometry",
                    "points",
                    "reliability",
                    "forward",
                    "back",
                    "stations",
                    "store",
                    "reverse_transitions",
                    "left",
                    "directed",
                    "a1",
                    "recordings",
                ]
            ),
            inner,
            max_size=5,
        )
    ),
    max_leaves=25,
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.dictionaries(
        st.sampled_from(
            ["version", "crossroads", "paths", "reliability", "stations", "reverse_transitions"]
        ),
        yaml_values,
    )
)
def test_random_yaml_documents_only_raise_our_errors(document: dict[str, object]) -> None:
    document.setdefault("version", 1)
    text = json.dumps(document)  # JSON is YAML
    _assert_valid_or_located("random.yaml", text.encode())


def _assert_valid_or_located(file: str, data: bytes) -> None:
    """Either a map, or a MapError whose every diagnostic points into the file; any
    other exception (a KeyError, a TypeError from deep inside) propagates and fails."""
    try:
        load_map_bytes(file, data)
    except MapError as exc:
        assert exc.diagnostics
        assert all(d.span is not None and d.span.file == file for d in exc.diagnostics)


def test_recordings_are_placed_on_their_crossroads(tmp_path: Path) -> None:
    import math

    # A 3 m straight drive recorded in the odometry frame of the drive (rotated, moved),
    # with the wobble of the line follower re-acquiring the tape at the start.
    rows = ["t,x,y,phi"]
    theta = 0.7
    for i in range(61):
        s = 0.05 * i
        wobble = 0.02 * math.sin(s * 30) * math.exp(-s / 0.15)
        x, y = s, wobble
        rows.append(
            f"{0.1 * i},{5 + x * math.cos(theta) - y * math.sin(theta)},"
            f"{-2 + x * math.sin(theta) + y * math.cos(theta)},{theta}"
        )
    (tmp_path / "a1.csv").write_text("\n".join(rows) + "\n")
    (tmp_path / "map.yaml").write_text(
        "version: 1\ncrossroads:\n  A: {x: 0, y: 0}\n  B: {x: 3, y: 0}\n"
        "paths:\n  a: {from: A.E, to: B.W, geometry: {recordings: {a1: a1.csv}}}\n"
    )
    the_map = load_map(str(tmp_path / "map.yaml"))
    a1, a2 = the_map.directed_path("a1"), the_map.directed_path("a2")
    assert a1.geometry[0] == pytest.approx((0.0, 0.0))
    assert a1.geometry[-1] == pytest.approx((3.0, 0.0), abs=0.01)
    assert a2.geometry == a1.geometry[::-1]  # one recording gives both directions


@pytest.mark.parametrize(
    ("text", "hint"),
    [
        ("version: 1\ncrossroads:\n\tA: {x: 0, y: 0}\n", "YAML indents with spaces, never tabs"),
        ("version: 1\nname: @home\n", "a plain value cannot start with '@': put the value in"),
    ],
    ids=["tab", "at-sign"],
)
def test_a_character_that_cannot_start_a_token_says_why(text: str, hint: str) -> None:
    with pytest.raises(MapError) as info:
        load_map_bytes("m.yaml", text.encode())
    (diagnostic,) = info.value.diagnostics
    assert diagnostic.code == "M001" and diagnostic.hint is not None
    assert diagnostic.hint.startswith(hint)


def test_reading_keeps_nothing_and_leaves_the_collector_alone(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # A language server reads a map at every keystroke: each read must be freed, and
    # the process's garbage collector is not the library's to switch off.
    def refuse() -> None:
        raise AssertionError("the map loader must not change the garbage collector")

    monkeypatch.setattr(gc, "disable", refuse)
    monkeypatch.setattr(gc, "freeze", refuse)
    data = (MAPS / "warehouse.yaml").read_bytes()
    load_map_bytes("w.yaml", data)
    gc.collect()
    before = len(gc.get_objects())
    for _ in range(3):
        load_map_bytes("w.yaml", data)
    gc.collect()
    assert len(gc.get_objects()) - before < 100

"""`validate --lookalikes`: the classes printed at their places in the map, W503, --json."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from roomba_dsl.cli import main
from roomba_dsl.map.generate import even_grid
from roomba_dsl.map.yamlio import dump_yaml
from tests.conftest import MAPS

LOOKALIKE = str(MAPS / "lookalike.yaml")


def test_each_class_is_printed_with_its_paths_where_the_map_says_them(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["validate", "--lookalikes", LOOKALIKE]) == 0
    captured = capsys.readouterr()
    lines = (MAPS / "lookalike.yaml").read_text().splitlines()
    out = captured.out.splitlines()
    assert "6 class(es) of paths no history of 5 segments tells apart" in out[1]
    spur = next(line for line in out if line.endswith(": d1 (to D)"))
    _, number, column = spur.strip().split(":")[:3]
    assert lines[int(number) - 1][int(column) - 1 :].startswith("d:")
    # The map turned half round is the same map: W503 at the places, with the fix.
    assert captured.err.count("warning[W503]") == 3
    assert "tells D, F apart (arriving on d1 / f1)" in captured.err
    assert "lay a tape mark at one of D, F" in captured.err


def test_json_carries_the_proposed_marks_it_prints_as_text(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # --propose-marks with --json must not drop the marks the user asked for.
    assert main(["validate", "--propose-marks", LOOKALIKE]) == 0
    text = capsys.readouterr().out
    assert main(["validate", "--json", "--propose-marks", LOOKALIKE]) == 0
    found = json.loads(capsys.readouterr().out)
    assert [d["code"] for d in found["diagnostics"]] == ["W501"]
    (proposal,) = found["proposed_marks"]
    assert proposal["file"] == LOOKALIKE
    assert "crossroads:\n" in proposal["yaml"] and proposal["yaml"] in text


def test_json_carries_the_classes_and_the_warnings(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", "--json", "--lookalikes", LOOKALIKE]) == 0
    found = json.loads(capsys.readouterr().out)
    assert sorted({d["code"] for d in found["diagnostics"]}) == ["W501", "W503"]
    (listing,) = found["lookalikes"]
    assert listing["file"] == LOOKALIKE and listing["segments"] == 5
    assert listing["alike_pairs_by_segments"] == {"2": 6, "3": 6, "4": 6, "5": 6}
    spur = next(c for c in listing["classes"] if c["crossroads"] == ["D", "F"])
    assert spur["size"] == 2 and spur["pairs"] == 1 and spur["permanent"] is True
    assert [p["name"] for p in spur["paths"]] == ["d1", "f1"]
    assert all(p["file"] == LOOKALIKE and p["line"] > 0 for p in spur["paths"])


def test_without_the_flag_json_stays_the_list_of_diagnostics(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["validate", "--json", LOOKALIKE]) == 0
    assert [d["code"] for d in json.loads(capsys.readouterr().out)] == ["W501"]


def test_strict_makes_the_symmetry_an_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", "--strict", "--json", "--lookalikes", LOOKALIKE]) == 1
    found = json.loads(capsys.readouterr().out)["diagnostics"]
    assert {d["severity"] for d in found if d["code"] == "W503"} == {"error"}
    marked = str(MAPS / "lookalike-marked.yaml")
    assert main(["validate", "--strict", "--lookalikes", marked]) == 0
    assert "no two paths arriving at different crossroads look alike" in capsys.readouterr().out


def test_a_map_with_no_lookalikes_says_how_fast_its_history_parts_them(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["validate", "--lookalikes", str(MAPS / "paper.yaml")]) == 0
    out = capsys.readouterr().out
    assert "no two paths arriving at different crossroads look alike over 5 segments" in out
    assert "alike pairs over 2, 3, 4, 5 segments: 0, 0, 0, 0" in out


def test_a_big_class_is_cut_short_in_print_and_whole_in_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    grid = tmp_path / "even.yaml"
    grid.write_text(dump_yaml(even_grid(12, 12)))
    assert main(["validate", "--lookalikes", str(grid)]) == 0
    out = capsys.readouterr().out
    assert "more paths" in out and "more (--json lists all)" in out
    assert main(["validate", "--json", "--lookalikes", str(grid)]) == 0
    classes = json.loads(capsys.readouterr().out)["lookalikes"][0]["classes"]
    assert len(classes) > 20 and len(classes[0]["paths"]) == classes[0]["size"] > 8

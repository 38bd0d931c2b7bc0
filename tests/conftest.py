"""Shared fixtures: the shipped maps and small helpers."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from roomba_dsl.errors import Diagnostic
from roomba_dsl.map.load import load_map
from roomba_dsl.map.model import Map

if TYPE_CHECKING:
    from tests.robot_e2e import Tour

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).resolve().parent / "data"
MAPS = ROOT / "maps"


@pytest.fixture(scope="session")
def paper_map() -> Map:
    return load_map(str(MAPS / "paper.yaml"))


@pytest.fixture(scope="session")
def warehouse_map() -> Map:
    return load_map(str(MAPS / "warehouse.yaml"))


@pytest.fixture(scope="session")
def paper_tour(tmp_path_factory: pytest.TempPathFactory) -> Tour:
    """The paper's tour run once a session on the virtual Roomba (`run --sim --json`),
    with its trip log: test_run.py and test_record.py both read it."""
    # Imported here: robot_e2e imports this module's paths.
    from tests.robot_e2e import BOUND, TOUR, Tour, cli

    log = tmp_path_factory.mktemp("tour") / "tour.jsonl"
    return Tour(cli(["run", TOUR, "--sim", "--log", str(log), "--json", *BOUND]), log)


def assert_expected_diagnostics(diagnostics: Sequence[Diagnostic], expected_file: Path) -> None:
    """``diagnostics`` are those ``expected_file`` lists, in order.

    Each line of the file: ``CODE LINE:COLUMN``, optionally followed by the start of the
    message.
    """
    lines = expected_file.read_text("utf-8").splitlines()
    expected = [line.split(" ", 2) for line in lines if line]
    got = [[d.code, f"{d.span.line}:{d.span.column}" if d.span else "-"] for d in diagnostics]
    assert got == [parts[:2] for parts in expected]
    for parts, diagnostic in zip(expected, diagnostics, strict=True):
        if len(parts) == 3:
            assert diagnostic.message.startswith(parts[2])

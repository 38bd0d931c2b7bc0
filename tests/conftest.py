"""Shared fixtures: the shipped maps and small helpers."""

from __future__ import annotations

from pathlib import Path

import pytest

from roomba_dsl.map.load import load_map
from roomba_dsl.map.model import Map

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).resolve().parent / "data"
MAPS = ROOT / "maps"


@pytest.fixture(scope="session")
def paper_map() -> Map:
    return load_map(str(MAPS / "paper.yaml"))


@pytest.fixture(scope="session")
def warehouse_map() -> Map:
    return load_map(str(MAPS / "warehouse.yaml"))

"""Each third-party library has one owner in the package, so nobody else sees its types."""

from __future__ import annotations

import ast

import pytest

from tests.conftest import ROOT

PACKAGE = ROOT / "roomba_dsl"
OWNERS = {
    "jsonschema_rs": "map/schema_rs.py",
    "lark": "mission/parse.py",
    "serial": "robot/link.py",
    "yaml": "map/yamlio.py",
    "jsonschema": "map/schema.py",
    "matplotlib": "viz/",
    "distributed": "execute/cluster.py",
}


def _importers(library: str) -> set[str]:
    found = set()
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text("utf-8"))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            if any(name.split(".")[0] == library for name in names):
                found.add(path.relative_to(PACKAGE).as_posix())
    return found


@pytest.mark.parametrize(("library", "owner"), OWNERS.items())
def test_only_the_owner_imports_the_library(library: str, owner: str) -> None:
    importers = _importers(library)
    assert importers, f"nothing imports {library}: the table is out of date"
    assert all(path.startswith(owner) for path in importers), sorted(importers)

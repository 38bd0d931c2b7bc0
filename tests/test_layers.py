"""The package's layers: arrows point down, and no modules import each other in a circle.

Read from the source (every ``import``, including those under ``TYPE_CHECKING`` and
inside functions: a lazy import is still a dependency). The rooms, top to bottom:

    cli > viz, lsp > execute > sim, robot > localize > mission > map, contract > errors, fileio

(``contract``, the Robot protocol that ``execute`` drives and ``sim`` and ``robot``
implement, reads only the Map's ``Action`` and ``Turn``.)

A room may import a lower one, and rooms of one rank may import each other one way
(the virtual Roomba in ``sim`` speaks ``robot``'s Open Interface), never both ways.
The known exceptions below are today's violations, each to be removed when it is
fixed; a listed exception that no longer occurs fails the test, so the lists only
shrink.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from functools import cache
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "roomba_dsl"

RANKS = {
    "__main__": 8,
    "cli": 7,
    "viz": 6,
    "lsp": 6,
    "execute": 5,
    "sim": 4,
    "robot": 4,
    "localize": 3,
    "mission": 2,
    "map": 1,
    "contract": 1,
    "errors": 0,
    "fileio": 0,
    "": 0,  # the package itself: its version
}
"""Each room's rank: a module may import rooms of its rank or below."""

KNOWN_UPWARD: set[tuple[str, str]] = set()
"""Imports of a higher room, as (importer, imported): to be emptied."""

KNOWN_CYCLES: set[frozenset[str]] = set()
"""Modules that import each other (each set one circle): to be emptied."""


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


@cache
def _modules() -> dict[str, Path]:
    return {_module_name(path): path for path in sorted(PACKAGE.rglob("*.py"))}


def _imported(node: ast.AST, importer: str) -> Iterator[str]:
    """The package's modules an import statement names."""
    modules = _modules()
    if isinstance(node, ast.Import):
        names = [alias.name for alias in node.names]
    elif isinstance(node, ast.ImportFrom):
        # The package imports absolutely; a relative import would be read wrongly here.
        assert node.level == 0, f"{importer}: relative import of {node.module}"
        base = node.module or ""
        # `from package import submodule` names the submodule, not the package.
        names = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
    else:
        return
    for name in names:
        if name.split(".")[0] == "roomba_dsl":
            while name not in modules:  # `import roomba_dsl.x.y` of a name in a module
                name = name.rpartition(".")[0]
            yield name


@cache
def _graph() -> dict[str, frozenset[str]]:
    """Every module of the package and the modules of the package it imports."""
    graph = {}
    for name, path in _modules().items():
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        graph[name] = frozenset(
            target for node in ast.walk(tree) for target in _imported(node, name) if target != name
        )
    return graph


def _room(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _cycles(graph: dict[str, frozenset[str]]) -> list[frozenset[str]]:
    """The strongly connected components with more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[frozenset[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in sorted(graph.get(node, ())):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = set()
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.add(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(frozenset(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def _upward() -> set[tuple[str, str]]:
    return {
        (importer, target)
        for importer, targets in _graph().items()
        for target in targets
        if RANKS[_room(target)] > RANKS[_room(importer)]
    }


def test_the_reader_sees_the_imports_it_should() -> None:
    # Guards the checks below against reading nothing: known imports of each form.
    graph = _graph()
    assert "roomba_dsl.execute.step" in graph["roomba_dsl.execute.executor"]  # from-import
    assert "roomba_dsl.cli" in graph["roomba_dsl.__main__"]  # from a package's __init__
    assert "roomba_dsl.execute.dryrun" in graph["roomba_dsl.cli.execute_cmd"]  # lazy, in a def
    assert "roomba_dsl.execute.pilot" in graph["roomba_dsl.cli.render"]  # under TYPE_CHECKING
    assert _cycles({"a": frozenset({"b"}), "b": frozenset({"c"}), "c": frozenset({"a"})}) == [
        frozenset({"a", "b", "c"})
    ]


def test_every_room_has_a_rank() -> None:
    unranked = sorted({_room(module) for module in _graph()} - set(RANKS))
    assert not unranked, f"give {unranked} a rank in RANKS (tests/test_layers.py)"


def test_arrows_point_down() -> None:
    upward = _upward()
    new = sorted(upward - KNOWN_UPWARD)
    assert not new, "imports of a higher room: " + ", ".join(f"{a} -> {b}" for a, b in new)
    fixed = sorted(KNOWN_UPWARD - upward)
    assert not fixed, f"fixed, remove from KNOWN_UPWARD: {fixed}"


def test_rooms_of_one_rank_import_each_other_one_way_only() -> None:
    rooms: dict[str, frozenset[str]] = {}
    for importer, targets in _graph().items():
        known = {t for t in targets if (importer, t) not in KNOWN_UPWARD}
        rooms[_room(importer)] = rooms.get(_room(importer), frozenset()) | {
            _room(t) for t in known if _room(t) != _room(importer)
        }
    assert _cycles(rooms) == []


def test_no_modules_import_each_other_in_a_circle() -> None:
    cycles = set(_cycles(dict(_graph())))
    new = [sorted(cycle) for cycle in cycles - KNOWN_CYCLES]
    assert not new, f"modules that import each other: {new}"
    fixed = [sorted(cycle) for cycle in KNOWN_CYCLES - cycles]
    assert not fixed, f"fixed, remove from KNOWN_CYCLES: {fixed}"


def test_execute_has_no_cycles_and_no_exceptions() -> None:
    # The closed loop's own room is clean; keep it so.
    execute = {m for m in _graph() if _room(m) == "execute"}
    assert not [c for c in _cycles(dict(_graph())) if c & execute]
    assert not [edge for edge in _upward() if edge[0] in execute]

"""Map files in the editor: their diagnostics, and go to definition of a crossroad.

A ``.yaml`` file is taken for a map when it has a top-level ``version`` key (other YAML
files get nothing from this server). Its diagnostics are the loader's, exactly as
``roomba-dsl validate`` gives them (its errors, or for a map that loads its warnings),
read from the editor's text, not the disk. The schema's (M0xx YAML, M1xx schema) can be
left to yaml-language-server, which reads the same JSON Schema: then only the semantic
ones (M2xx) are given here. The stations' W501 come after (:mod:`roomba_dsl.lsp.lookalikes`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from roomba_dsl.errors import Diagnostic, MapError, RoombaDslError, Span
from roomba_dsl.lsp.toolchain import (
    DEFAULT_STRIPES,
    Located,
    Map,
    load_map_with_warnings,
    load_yaml,
)

_VERSION_KEY = re.compile(r"^version\s*:", re.MULTILINE)
_SCHEMA_CODES = ("M0", "M1")


def is_map_text(text: str) -> bool:
    """Whether ``text`` looks like a map file (a top-level ``version:`` key)."""
    return _VERSION_KEY.search(text) is not None


@dataclass(frozen=True, slots=True)
class MapCheck:
    """A map text's diagnostics, and the map when it loaded (for the stations' check)."""

    diagnostics: tuple[Diagnostic, ...]
    loaded: Map | None = None


def map_check(text: str, file: str, *, schema: bool = True) -> MapCheck:
    """Every problem of the map ``text`` (named ``file``): its errors, or its warnings
    and the map; ``schema=False`` keeps only the errors the JSON Schema cannot find."""
    try:
        the_map, warnings = load_map_with_warnings(file, text.encode("utf-8"), DEFAULT_STRIPES)
    except MapError as exc:
        found = exc.diagnostics
    except RoombaDslError as exc:
        found = (Diagnostic("M000", str(exc), Span(file, 1, 1)),)
    else:
        return MapCheck(warnings, the_map)
    if schema:
        return MapCheck(found)
    return MapCheck(tuple(d for d in found if not d.code.startswith(_SCHEMA_CODES)))


def map_diagnostics(text: str, file: str, *, schema: bool = True) -> tuple[Diagnostic, ...]:
    """:func:`map_check`'s diagnostics."""
    return map_check(text, file, schema=schema).diagnostics


def crossroad_definition(text: str, file: str, line: int, column: int) -> Span | None:
    """From a crossroad named in ``from: A.E``, ``to: B.W`` or a station's value, under
    the cursor at ``line``, ``column`` (from 1), to the crossroad's key."""
    located, _ = load_yaml(file, text.encode("utf-8"))
    if located is None or not isinstance(located.value, dict):
        return None
    crossroads = located.value.get("crossroads")
    if not isinstance(crossroads, dict):
        return None
    for key, value in _references(located):
        span = located.span(key)
        if span.line == line and span.column <= column <= (span.end_column or span.column):
            name = value.rpartition(".")[0] if key[0] == "paths" else value
            if name in crossroads:
                return located.span(("crossroads", name), key=True)
    return None


def _references(located: Located) -> list[tuple[tuple[str, str] | tuple[str, str, str], str]]:
    """(key path, text) of every value that names a crossroad."""
    out: list[tuple[tuple[str, str] | tuple[str, str, str], str]] = []
    paths = located.value.get("paths")
    if isinstance(paths, dict):
        for name, path in paths.items():
            if isinstance(path, dict):
                for side in ("from", "to"):
                    if isinstance(path.get(side), str):
                        out.append((("paths", name, side), path[side]))
    stations = located.value.get("stations")
    if isinstance(stations, dict):
        out += [(("stations", s), c) for s, c in stations.items() if isinstance(c, str)]
    return out

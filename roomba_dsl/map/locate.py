"""Where a crossroad or path is written in a map file: spans for diagnostics about a valid map.

Stage: beside the loader, for checks that run on a loaded :class:`Map` (the
localisability check). Input: the file's name and bytes, the crossroads asked about;
output: the span of each one's key. The fast path's reader keeps no places, and the
exact located pass costs seconds on a large map, so the plain layout
(:mod:`roomba_dsl.map.plainyaml`: ``crossroads:`` at the left margin, one key per line
below it) is scanned line by line, and only a file laid out otherwise is read again
with PyYAML for its places.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping

from roomba_dsl.errors import Span
from roomba_dsl.map.yamlio import load_yaml

_CROSSROADS = "crossroads"
_PATHS = "paths"
_TOP_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_.-]*:")
_KEY = re.compile(r"( +)([A-Za-z_][A-Za-z0-9_.-]*):")


def crossroad_spans(file: str, data: bytes, names: Iterable[str]) -> Mapping[str, Span]:
    """The span of each of ``names``'s key under ``crossroads:`` in the map ``data``
    (the file's first line for a name not found: the loader would have refused it)."""
    return _spans(file, data, _CROSSROADS, names)


def path_spans(file: str, data: bytes, names: Iterable[str]) -> Mapping[str, Span]:
    """The span of each of ``names``'s key under ``paths:`` (paths, not directed paths)."""
    return _spans(file, data, _PATHS, names)


def _spans(file: str, data: bytes, section: str, names: Iterable[str]) -> Mapping[str, Span]:
    wanted = set(names)
    found = _scan(file, data.decode("utf-8", errors="replace"), section, wanted)
    if len(found) < len(wanted):
        located, _ = load_yaml(file, data)
        for name in wanted - found.keys():
            found[name] = located.span((section, name), key=True) if located else Span(file, 1, 1)
    return found


def _scan(file: str, text: str, section: str, wanted: set[str]) -> dict[str, Span]:
    found: dict[str, Span] = {}
    inside = False
    indent: str | None = None
    for number, line in enumerate(text.split("\n"), start=1):
        if line.startswith(f"{section}:"):
            inside = line.rstrip() == f"{section}:"  # a flow mapping: not the plain layout
            continue
        if not inside or not line.strip() or line.lstrip().startswith("#"):
            continue
        if _TOP_KEY.match(line):  # the next section
            inside = False
            continue
        match = _KEY.match(line)
        if match is None:
            continue
        if indent is None:
            indent = match.group(1)
        if match.group(1) == indent and match.group(2) in wanted:
            found[match.group(2)] = Span(file, number, len(indent) + 1)
    return found

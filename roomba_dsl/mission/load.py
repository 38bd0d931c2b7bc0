"""Reading a mission file and its map, and compiling one against the other.

The file edge of the mission compiler (:mod:`roomba_dsl.mission.compile` takes text
and a Map and reads nothing): ``compile``, ``dry-run``, ``run``, the tests and the
benchmarks read a mission the same way here.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from roomba_dsl.errors import Diagnostic, DiagnosticsError, Severity, UsageError
from roomba_dsl.fileio import read_input_bytes, same_file
from roomba_dsl.map.load import load_map
from roomba_dsl.map.model import Map
from roomba_dsl.mission.ast import MapStmt, Mission
from roomba_dsl.mission.compile import compile_parsed, mission_map_path
from roomba_dsl.mission.model import Plan
from roomba_dsl.mission.parse import MAX_MISSION_BYTES, decode_mission, parse_mission


@dataclass(frozen=True, slots=True)
class CompiledMission:
    """A mission compiled against its map, with where both came from."""

    plan: Plan
    the_map: Map
    map_file: str
    warnings: tuple[Diagnostic, ...]


def read_mission_text(file: str) -> str:
    """The mission file's text. Raises UsageError (unreadable) or MissionSyntaxError
    (too long, not UTF-8)."""
    # One byte over the limit is enough to refuse it, and no more is read.
    data = read_input_bytes(file, "mission file", limit=MAX_MISSION_BYTES + 1)
    return decode_mission(data, file)


def compile_mission_file(file: str, map_override: str | None) -> CompiledMission:
    """Parse ``file``, find its map (``--map`` wins; a clash is warning W401), compile.

    Raises:
        UsageError: a file cannot be read, or there is no map.
        MissionSyntaxError, MissionError, MapError: what is wrong, with spans.
    """
    mission = parse_mission(read_mission_text(file), file)
    from_mission = mission_map_path(mission)
    map_file = map_override or from_mission
    if map_file is None:
        raise UsageError(
            f"{file}: no map", hint='add `map "path/to/map.yaml"` to the mission or pass --map'
        )
    warnings: list[Diagnostic] = []
    stmt = mission.map_statement
    if map_override and from_mission and stmt and not same_file(map_override, from_mission):
        warnings.append(
            Diagnostic(
                "W401",
                f"--map {map_override} wins over the mission's map {stmt.path!r}",
                stmt.span,
                severity=Severity.WARNING,
            )
        )
    try:
        return _compile(mission, map_file, stmt if not map_override else None, warnings)
    except DiagnosticsError as exc:
        if not warnings:
            raise
        # The overridden map is most often why it fails: say so beside the errors.
        raise type(exc)([*warnings, *exc.diagnostics]) from exc


def _compile(
    mission: Mission, map_file: str, stmt: MapStmt | None, warnings: list[Diagnostic]
) -> CompiledMission:
    """Load the map (``stmt``: the mission's map statement, if it named the map) and
    compile against it."""
    try:
        the_map = load_map(map_file)
    except UsageError as exc:
        if stmt is None:
            raise
        # The map came from the mission: point at the statement that named it (still
        # an unreadable file, so still exit 2).
        raise UsageError(
            f"{stmt.span}: cannot read the mission's map {stmt.path!r}: {exc}",
            hint="a relative map path is read from the mission file's folder"
            if not os.path.isabs(stmt.path)
            else exc.hint,
        ) from None
    plan = compile_parsed(mission, the_map)
    return CompiledMission(plan, the_map, map_file, (*warnings, *plan.warnings))

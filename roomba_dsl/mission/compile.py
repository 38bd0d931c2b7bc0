"""The mission compiler: text ▶ parse ▶ check ▶ plan ▶ :class:`~roomba_dsl.mission.model.Plan`.

Each stage takes values and returns new ones; nothing here reads files
(:mod:`~roomba_dsl.mission.load` reads the mission and the map and passes them in).
Syntax errors stop at the first (:class:`~roomba_dsl.errors.MissionSyntaxError`);
every semantic problem, the checker's and the planner's, is raised together in one
:class:`~roomba_dsl.errors.MissionError`, sorted by place.

A mission without ``start`` starts where its first ``go A -> ...`` or ``follow``
does, arriving on the best approach (warning W402); a first ``go to`` or ``drive``
without ``start`` is an error (E306), since nobody knows where the robot is.
"""

from __future__ import annotations

import os
from collections.abc import Iterable

from roomba_dsl.errors import Diagnostic, MissionError
from roomba_dsl.map.model import Map
from roomba_dsl.mission import ast
from roomba_dsl.mission.check import check_mission
from roomba_dsl.mission.model import Plan
from roomba_dsl.mission.parse import parse_mission
from roomba_dsl.mission.plan import build_plan_checked


def compile_mission(text: str, the_map: Map, *, file: str = "<mission>") -> Plan:
    """Compile mission ``text`` (named ``file`` in diagnostics) against ``the_map``.

    Raises:
        MissionSyntaxError: the text does not parse.
        MissionError: the mission does not fit the map; every problem, with spans.
    """
    return compile_parsed(parse_mission(text, file), the_map)


def compile_parsed(mission: ast.Mission, the_map: Map) -> Plan:
    """Like :func:`compile_mission` for a mission already parsed."""
    checked = check_mission(mission, the_map)
    try:
        plan = build_plan_checked(the_map, checked)
    except MissionError as exc:
        raise MissionError(_in_order([*checked.errors, *exc.diagnostics])) from None
    if checked.errors:
        raise MissionError(_in_order(checked.errors))
    return plan


def mission_map_path(mission: ast.Mission) -> str | None:
    """The file of the mission's ``map`` statement, relative to the mission file's folder."""
    stmt = mission.map_statement
    if stmt is None:
        return None
    if os.path.isabs(stmt.path) or mission.file.startswith("<"):
        return stmt.path
    return os.path.normpath(os.path.join(os.path.dirname(mission.file), stmt.path))


def _in_order(diagnostics: Iterable[Diagnostic]) -> list[Diagnostic]:
    return sorted(
        diagnostics,
        key=lambda d: (d.span.line, d.span.column) if d.span is not None else (0, 0),
    )

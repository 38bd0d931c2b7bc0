"""The localisability check for `validate` and `compile`: W501 warnings and mark proposals.

Shell code: it reads the profile, asks the library (:mod:`roomba_dsl.localize.lint`)
and hands back diagnostics or text; the commands print them. numpy is imported here,
only once a map has loaded.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import replace

from roomba_dsl.errors import Diagnostic, Severity
from roomba_dsl.execute.pilot import PilotConfig
from roomba_dsl.localize.lint import lookalike_warnings, proposal_yaml, propose_marks
from roomba_dsl.localize.localisability import LookalikeModel, check
from roomba_dsl.localize.profile import RobotProfile
from roomba_dsl.map.locate import crossroad_spans
from roomba_dsl.map.model import Map
from roomba_dsl.mission.model import GoTask, Plan


def arrival_threshold() -> float:
    """What the pilot needs to confirm an arrival (:class:`PilotConfig`)."""
    return PilotConfig().arrive_confidence


def station_targets(the_map: Map) -> tuple[str, ...]:
    """The crossroads of the map's stations, in the map's order."""
    return tuple(dict.fromkeys(the_map.stations.values()))


def mission_targets(plan: Plan) -> tuple[str, ...]:
    """The crossroads a mission must confirm: each `go`'s via points and goal."""
    out: dict[str, None] = {}
    for task in plan.tasks:
        if isinstance(task, GoTask):
            out.update(dict.fromkeys((*task.goal.via, task.goal.crossroad)))
    return tuple(out)


def lookalike_diagnostics(
    file: str,
    data: bytes,
    the_map: Map,
    profile: RobotProfile,
    targets: Sequence[str],
    *,
    strict: bool = False,
) -> list[Diagnostic]:
    """W501 for each of ``targets`` the robot may not confirm on arrival, at its line
    in the map file ``file`` (whose bytes are ``data``); errors when ``strict``."""
    if not targets:
        return []
    model = LookalikeModel.build(the_map, profile)
    results = check(model, targets)
    spans = crossroad_spans(file, data, [r.crossroad for r in results])
    stations = {crossroad: name for name, crossroad in the_map.stations.items()}
    found = lookalike_warnings(
        results, arrival_threshold(), spans, the_map.arrival_mark, stations=stations
    )
    return strictly(found) if strict else found


def strictly(diagnostics: Iterable[Diagnostic]) -> list[Diagnostic]:
    """The diagnostics as errors (`--strict`)."""
    return [replace(d, severity=Severity.ERROR) for d in diagnostics]


def proposed_marks_text(the_map: Map, profile: RobotProfile, targets: Sequence[str]) -> str:
    """`--propose-marks`: the marks as YAML to paste into the map, with a summary."""
    model = LookalikeModel.build(the_map, profile)
    threshold = arrival_threshold()
    proposal = propose_marks(model, targets, threshold, profile.marks)
    positions = {name: c.position for name, c in the_map.crossroads.items()}
    text = proposal_yaml(proposal, positions)
    short = [r for r in proposal.results if r.mean < threshold]
    if short:
        names = ", ".join(f"{r.crossroad} ({r.mean:.2f})" for r in short)
        text += f"# still below {threshold:g} on arrival: {names}\n"
    return text

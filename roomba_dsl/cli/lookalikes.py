"""The localisability check for `validate` and `compile`: W501 warnings and mark proposals.

Shell code: it reads the profile, asks the library (:mod:`roomba_dsl.localize.lint`)
and hands back diagnostics or text; the commands print them. numpy is imported here,
only once a map has loaded.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import replace

from roomba_dsl.errors import Diagnostic, Severity, Span
from roomba_dsl.execute.pilot import PilotConfig
from roomba_dsl.localize.lint import Need, Proposal, proposal_yaml, warn
from roomba_dsl.localize.localisability import LookalikeModel
from roomba_dsl.localize.profile import RobotProfile
from roomba_dsl.map.locate import crossroad_spans
from roomba_dsl.map.model import Map
from roomba_dsl.mission.model import GoTask, Plan


def station_needs(the_map: Map) -> tuple[Need, ...]:
    """Every station's crossroad, confirmed at the pilot's arrival threshold."""
    arrive = PilotConfig().arrive_confidence
    return tuple(Need(c, arrive) for c in dict.fromkeys(the_map.stations.values()))


def mission_needs(plan: Plan) -> tuple[Need, ...]:
    """What a mission needs: each `go`'s via points and goal confirmed on arrival, and,
    with `start unknown`, a robot put down anywhere sure enough to act."""
    config = PilotConfig()
    out: dict[str, None] = {}
    for task in plan.tasks:
        if isinstance(task, GoTask):
            out.update(dict.fromkeys((*task.goal.via, task.goal.crossroad)))
    needs = [Need(c, config.arrive_confidence) for c in out]
    if plan.localize_first:
        needs.append(Need(None, config.confidence))
    return tuple(needs)


def mission_span(plan: Plan) -> Span | None:
    """Where a W502 points: the mission's first task."""
    for task in plan.tasks:
        span = getattr(task, "span", None)
        if isinstance(span, Span):
            return span
    return None


def check_lookalikes(
    file: str,
    data: bytes,
    the_map: Map,
    profile: RobotProfile,
    needs: Sequence[Need],
    *,
    strict: bool = False,
    anywhere_span: Span | None = None,
    propose: bool = False,
    mission: bool = False,
) -> tuple[list[Diagnostic], str | None]:
    """The warnings for ``needs`` (a mission's, with ``mission``; else the stations'),
    and with ``propose`` the marks as YAML to paste (``--propose-marks``): one
    proposal, which the warnings' hints quote too."""
    if not needs:
        return [], (proposal_yaml(Proposal((), (), (), True), {}) if propose else None)
    model = LookalikeModel.build(the_map, profile)
    named = [n.crossroad for n in needs if n.crossroad is not None]
    found, proposal = warn(
        model,
        needs,
        profile.marks,
        crossroad_spans(file, data, named),
        propose=propose,
        stations={crossroad: name for name, crossroad in the_map.stations.items()},
        anywhere_span=anywhere_span,
        command=f"validate {'--mission MISSION ' if mission else ''}--propose-marks",
    )
    text = None if not propose or proposal is None else _proposal_text(the_map, needs, proposal)
    return (strictly(found) if strict else found), text


def strictly(diagnostics: Iterable[Diagnostic]) -> list[Diagnostic]:
    """The diagnostics as errors (`--strict`)."""
    return [replace(d, severity=Severity.ERROR) for d in diagnostics]


def _proposal_text(the_map: Map, needs: Sequence[Need], proposal: Proposal) -> str:
    """`--propose-marks`: the marks as YAML to paste into the map, with what they give."""
    positions = {name: c.position for name, c in the_map.crossroads.items()}
    text = proposal_yaml(proposal, positions)
    for need, before, after in zip(needs, proposal.before, proposal.after, strict=True):
        where = need.crossroad or "the crossroad reached, put down anywhere"
        short = "" if need.met(after) else f"; still below {need.threshold:g}"
        text += (
            f"# p(at {where}) on arrival: {before.mean:.2f} -> {after.mean:.2f}, one in ten "
            f"{before.low:.2f} -> {after.low:.2f}{short}\n"
        )
    share = proposal.anywhere
    if share is not None:
        text += (
            f"# put down anywhere, it would take marks at about {share.marked} of the "
            f"{share.crossroads} crossroads: marked at random, p {share.confidence.mean:.2f}, "
            f"one in ten {share.confidence.low:.2f}"
            + ("" if share.met else ", still short")
            + "; or start the mission with `start on`\n"
        )
    return text

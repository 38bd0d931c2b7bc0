"""Lookalike places as diagnostics, and the tape marks that would tell them apart.

Stage: after the localisability check (:mod:`roomba_dsl.localize.localisability`).
Input: what the map must give (:class:`Need`: a crossroad's arrivals, or anywhere, at
the pilot's threshold), the check's confidences, the spans of the crossroads in the map
file; output: warnings, and the fewest marks (greedy) that meet every need. Pure.

    W501 a crossroad the robot may not be able to confirm on arrival
    W502 a robot put down anywhere (``start unknown``) may not find where it is
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from roomba_dsl.errors import Diagnostic, Severity, Span
from roomba_dsl.localize.localisability import (
    DEPTH,
    SAMPLES,
    Confidence,
    LookalikeModel,
    anywhere_confidence,
    arrival_confidence,
)
from roomba_dsl.localize.profile import MarkParams

LOOKALIKE = "W501"
ANYWHERE = "W502"


def lookalike_warnings(
    results: Iterable[tuple[Need, Confidence]],
    spans: Mapping[str, Span],
    marks: Callable[[str], int],
    *,
    stations: Mapping[str, str] | None = None,
    anywhere_span: Span | None = None,
    depth: int = DEPTH,
) -> list[Diagnostic]:
    """A warning for each need whose expected confidence is below its threshold: W501
    at the crossroad's span, W502 (anywhere) at ``anywhere_span``; each names the place
    it looks like and what would help.

    Args:
        marks: the stripes seen arriving on a directed path (``Map.arrival_mark``).
        stations: station names by crossroad, to name the crossroad as the user does.
    """
    names = stations or {}
    out = []
    for need, result in results:
        if need.met(result):
            continue
        like = ""
        if result.lookalike is not None:
            other = result.lookalike
            like = (
                f"; arriving at {other.crossroad} on {other.path} looks like arriving at "
                f"{other.other_crossroad} on {other.other}"
            )
        sure = f"{result.mean:.2f}, one arrival in ten {result.low:.2f}"
        if result.crossroad is None:
            message = (
                f"put down with its position unknown, the robot may not find where it is: "
                f"expected p(at the crossroad reached) after {depth + 1} segments {sure}, "
                f"below the {need.threshold:g} it acts on{like}"
            )
            hint = (
                "lay tape marks where places look alike (`validate --mission MISSION "
                "--propose-marks` says where), or start the mission with `start on`"
            )
            out.append(Diagnostic(ANYWHERE, message, anywhere_span, hint, Severity.WARNING))
            continue
        place = result.crossroad
        if place in names:
            place = f"{place} (station {names[place]})"
        message = (
            f"the robot may not confirm it is at {place}: arriving with the {depth + 1} "
            f"segments before as all it knows, expected p(at {result.crossroad}) {sure}, "
            f"below the {need.threshold:g} it needs{like}"
        )
        span = spans.get(result.crossroad)
        out.append(Diagnostic(LOOKALIKE, message, span, _hint(result, marks), Severity.WARNING))
    return out


def _hint(result: Confidence, marks: Callable[[str], int]) -> str:
    """A mark whose count differs from the lookalike's, or another shape or place."""
    other = result.lookalike
    if other is None:
        return "add a tape mark (`validate --propose-marks`), or move the station"
    # Two stripes or more: a scuff or a seam of the tape reads as one where there is none.
    taken = {marks(other.other), marks(other.path)}
    count = next(k for k in range(2, len(taken) + 3) if k not in taken)
    return (
        f"add a tape mark of {count} stripe{'s' if count > 1 else ''} at {result.crossroad} "
        f"(`mark: {count}`; `validate --propose-marks` checks it), make path "
        f"{other.path[:-1]} longer or bent, or move the station"
    )


@dataclass(frozen=True, slots=True)
class Need:
    """What a map must give: arrivals at ``crossroad`` (None: anywhere, a robot put
    down with its position unknown) sure to at least ``threshold``."""

    crossroad: str | None
    threshold: float

    def met(self, result: Confidence) -> bool:
        """The arrivals are ``threshold`` sure on average, and nine in ten at least that
        sure (the pilot confirms or acts at once; the tenth drives on and looks again)."""
        return min(result.mean, result.low) >= self.threshold

    def evaluate(self, model: LookalikeModel, depth: int, samples: int) -> Confidence:
        if self.crossroad is None:
            return anywhere_confidence(model, depth=depth)
        return arrival_confidence(model, self.crossroad, depth=depth, samples=samples)


@dataclass(frozen=True, slots=True)
class ProposedMark:
    """A crossroad mark to lay: ``stripes`` before ``crossroad`` on every line into it."""

    crossroad: str
    stripes: int


@dataclass(frozen=True, slots=True)
class Proposal:
    """The marks to lay, in the order chosen, and the confidences before and after."""

    marks: tuple[ProposedMark, ...]
    before: tuple[Confidence, ...]
    """Each need, without the marks."""
    after: tuple[Confidence, ...]
    """... and with them."""
    complete: bool
    """Every need is met."""


def propose_marks(
    model: LookalikeModel,
    needs: Sequence[Need],
    params: MarkParams,
    *,
    depth: int = DEPTH,
    samples: int = SAMPLES,
) -> Proposal:
    """The fewest crossroad marks (greedy) that meet every need.

    Each round takes the least sure need still short of its threshold and marks its
    crossroad or, once that is tried, the places its lookalike names; of the counts the
    lines into that crossroad have room for (the profile's mark layout), the one that
    raises the sum of the confidences (mean and tenth percentile, each counted up to its
    need's threshold) the most; of counts that tie, those least like the marks already
    there (a miscount or a scuff turns none into another), and of those the fewest
    stripes. A place that raises nothing is left unmarked.
    """

    def evaluate(trial: LookalikeModel) -> tuple[Confidence, ...]:
        return tuple(need.evaluate(trial, depth, samples) for need in needs)

    def score(found: Sequence[Confidence]) -> float:
        pairs = zip(found, needs, strict=True)
        return sum(min(r.low, n.threshold) + min(r.mean, n.threshold) for r, n in pairs)

    first = current = evaluate(model)
    chosen: list[ProposedMark] = []
    tried: set[str] = set()
    while (place := _next_place(current, needs, tried)) is not None:
        tried.add(place)
        best: tuple[tuple[float, float, int], int, LookalikeModel, tuple[Confidence, ...]] | None
        best = None
        for stripes in _counts_with_room(model, place, params):
            trial = model.with_marks(_marked(model, place, stripes))
            found = evaluate(trial)
            rank = (round(score(found), 2), round(_distinctness(model, stripes)), -stripes)
            if best is None or rank > best[0]:
                best = (rank, stripes, trial, found)
        if best is None or best[0][0] <= round(score(current), 2):
            continue
        _, stripes, model, current = best
        chosen.append(ProposedMark(place, stripes))
    complete = all(n.met(r) for r, n in zip(current, needs, strict=True))
    return Proposal(tuple(chosen), first, current, complete)


def _next_place(
    results: Sequence[Confidence], needs: Sequence[Need], tried: set[str]
) -> str | None:
    """The crossroad to try marking next: the least sure need's own, else a place its
    lookalike names; None when every need is met or nothing is left to try."""
    pairs = zip(results, needs, strict=True)
    short = sorted((r for r, n in pairs if not n.met(r)), key=lambda r: (r.low, r.mean))
    for result in short:
        places = [result.crossroad]
        if result.lookalike is not None:
            places += [result.lookalike.crossroad, result.lookalike.other_crossroad]
        for place in places:
            if place is not None and place not in tried:
                return place
    return None


def _distinctness(model: LookalikeModel, stripes: int) -> float:
    """How unlike a reading of ``stripes`` is to the readings of the marks on the map
    (no mark included): the least log-likelihood ratio a true reading has over them."""
    table = model.sensing.log_table  # [read, true]
    present = np.unique(np.append(model.marks, 0))
    reads = np.exp(table[:, stripes])
    return min(float(reads @ (table[:, stripes] - table[:, m])) for m in present.tolist())


def _counts_with_room(model: LookalikeModel, crossroad: str, params: MarkParams) -> list[int]:
    """The stripe counts a crossroad mark at ``crossroad`` can have: every line into it
    is unmarked, and long enough for the mark beside the one at its other end."""
    layout = params.layout
    the_map = model.the_map
    counts: list[int] = []
    arriving = the_map.arriving(crossroad)
    if any(the_map.arrival_mark(dp.name) for dp in arriving):
        return counts
    for stripes in range(1, params.max_stripes + 1):
        fits = True
        for dp in arriving:
            back = the_map.arrival_mark(the_map.reverse_of(dp.name))
            room = layout.zone_m(stripes) + (layout.zone_m(back) if back else 0.0)
            fits = fits and room < dp.length_m
        if fits:
            counts.append(stripes)
    return counts


def _marked(model: LookalikeModel, crossroad: str, stripes: int) -> np.ndarray:
    marks = model.marks.copy()
    target = model.crossroads.index(crossroad)
    marks[model.destination == target] = stripes
    return marks


def proposal_yaml(proposal: Proposal, positions: Mapping[str, tuple[float, float]]) -> str:
    """The proposed marks as the map's ``crossroads:`` lines, to paste over the old ones."""
    if not proposal.marks:
        return "# no marks to propose\n"
    lines = ["# keep the other keys a crossroad has (description, reliability)", "crossroads:"]
    for mark in proposal.marks:
        x, y = positions[mark.crossroad]
        lines.append(f"  {mark.crossroad}: {{x: {x:g}, y: {y:g}, mark: {mark.stripes}}}")
    return "\n".join(lines) + "\n"

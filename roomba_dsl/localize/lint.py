"""Lookalike places as diagnostics, and the tape marks that would tell them apart.

Stage: after the localisability check (:mod:`roomba_dsl.localize.localisability`).
Input: the check's confidences, the pilot's arrival threshold, the spans of the
crossroads in the map file; output: warnings W501, and the fewest marks (greedy) that
lift every crossroad asked about over the threshold. Pure.

    W501 a crossroad the robot may not be able to confirm on arrival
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
    arrival_confidence,
)
from roomba_dsl.localize.profile import MarkParams

LOOKALIKE = "W501"


def lookalike_warnings(
    results: Iterable[Confidence],
    threshold: float,
    spans: Mapping[str, Span],
    marks: Callable[[str], int],
    *,
    stations: Mapping[str, str] | None = None,
) -> list[Diagnostic]:
    """A W501 for each crossroad whose expected confidence on arrival is below
    ``threshold``, at its span, naming the place it looks like and what would help.

    Args:
        marks: the stripes seen arriving on a directed path (``Map.arrival_mark``).
        stations: station names by crossroad, to name the crossroad as the user does.
    """
    names = stations or {}
    out = []
    for result in results:
        if result.mean >= threshold:
            continue
        place = result.crossroad
        if place in names:
            place = f"{place} (station {names[place]})"
        like = ""
        if result.lookalike is not None:
            other = result.lookalike
            like = (
                f"; arriving on {other.path} it looks like arriving at "
                f"{other.other_crossroad} on {other.other}"
            )
        message = (
            f"the robot may not confirm it is at {place}: expected p(at {result.crossroad}) "
            f"on arrival {result.mean:.2f}, one arrival in ten {result.low:.2f}, below the "
            f"{threshold:g} it needs{like}"
        )
        hint = _hint(result, marks)
        span = spans.get(result.crossroad)
        out.append(Diagnostic(LOOKALIKE, message, span, hint, Severity.WARNING))
    return out


def _hint(result: Confidence, marks: Callable[[str], int]) -> str:
    """A mark whose count differs from the lookalike's, or another shape or place."""
    other = result.lookalike
    if other is None:
        return "add a tape mark (`validate --propose-marks`), or move the station"
    taken = {marks(other.other), marks(other.path)}
    count = next(k for k in range(1, len(taken) + 2) if k not in taken)
    return (
        f"add a tape mark of {count} stripe{'s' if count > 1 else ''} at {result.crossroad} "
        f"(`mark: {count}`; `validate --propose-marks` checks it), make path "
        f"{other.path[:-1]} longer or bent, or move the station"
    )


@dataclass(frozen=True, slots=True)
class ProposedMark:
    """A crossroad mark to lay: ``stripes`` before ``crossroad`` on every line into it."""

    crossroad: str
    stripes: int
    before: float
    """The expected confidence on arriving there before the marks proposed so far."""
    after: float
    """... and once they are all laid."""


@dataclass(frozen=True, slots=True)
class Proposal:
    """The marks to lay, in the order chosen, and the confidences they give."""

    marks: tuple[ProposedMark, ...]
    results: tuple[Confidence, ...]
    """Every crossroad asked about, with the marks laid."""
    complete: bool
    """Every crossroad asked about reaches the threshold."""


def propose_marks(
    model: LookalikeModel,
    crossroads: Sequence[str],
    threshold: float,
    params: MarkParams,
    *,
    depth: int = DEPTH,
    samples: int = SAMPLES,
) -> Proposal:
    """The fewest crossroad marks (greedy) that make each of ``crossroads`` confirmable.

    Each round marks the least sure crossroad below ``threshold`` (or, once it is
    marked, the place it is taken for) with the count that raises the sum of the
    confidences, each counted up to the threshold, the most; counts the map's lines
    into it have no room for (the profile's mark layout) are not tried.
    """
    targets = tuple(dict.fromkeys(crossroads))

    def confidences(trial: LookalikeModel) -> dict[str, Confidence]:
        return {c: arrival_confidence(trial, c, depth=depth, samples=samples) for c in targets}

    def score(found: Mapping[str, Confidence]) -> float:
        return sum(min(r.mean, threshold) for r in found.values())

    first = current = confidences(model)
    chosen: list[tuple[str, int]] = []
    tried: set[str] = set()
    while True:
        failing = sorted((r for r in current.values() if r.mean < threshold), key=lambda r: r.mean)
        place = _next_place(model, failing, tried)
        if place is None:
            break
        tried.add(place)
        best: tuple[float, int, LookalikeModel, dict[str, Confidence]] | None = None
        for stripes in _counts_with_room(model, place, params):
            trial = model.with_marks(_marked(model, place, stripes))
            found = confidences(trial)
            if best is None or score(found) > best[0]:
                best = (score(found), stripes, trial, found)
        if best is None or best[0] <= score(current):
            continue
        _, stripes, model, current = best
        chosen.append((place, stripes))
    marks = tuple(
        ProposedMark(
            place,
            stripes,
            first[place].mean if place in first else float("nan"),
            current[place].mean if place in current else float("nan"),
        )
        for place, stripes in chosen
    )
    complete = all(r.mean >= threshold for r in current.values())
    return Proposal(marks, tuple(current.values()), complete)


def _next_place(
    model: LookalikeModel, failing: Sequence[Confidence], tried: set[str]
) -> str | None:
    """The least sure crossroad not yet tried, else the lookalike of one."""
    for result in failing:
        if result.crossroad not in tried:
            return result.crossroad
    for result in failing:
        other = result.lookalike.other_crossroad if result.lookalike else None
        if other is not None and other not in tried:
            return other
    return None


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
        lines.append(
            f"  {mark.crossroad}: {{x: {x:g}, y: {y:g}, mark: {mark.stripes}}}"
            f"  # p(at {mark.crossroad}) on arrival {mark.before:.2f} -> {mark.after:.2f}"
        )
    return "\n".join(lines) + "\n"

"""Lookalike places as diagnostics, and the tape marks that would tell them apart.

Stage: after the localisability check (:mod:`roomba_dsl.localize.localisability`).
Input: what the map must give (:class:`Need`: a crossroad's arrivals, or anywhere, at
the pilot's threshold), the check's confidences, the spans of the crossroads in the map
file; output: warnings, and the fewest marks (greedy) that meet every need. Pure.

    W501 a crossroad the robot may not be able to confirm on arrival
    W502 a robot put down anywhere (``start unknown``) may not find where it is
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from roomba_dsl.errors import Diagnostic, Severity, Span
from roomba_dsl.localize.localisability import (
    ANYWHERE_SAMPLES,
    DEPTH,
    SAMPLES,
    Arrivals,
    Confidence,
    IntArray,
    LookalikeModel,
    anywhere_confidence,
    arrival_confidence,
    simulate,
)
from roomba_dsl.localize.profile import MarkParams

LOOKALIKE = "W501"
ANYWHERE = "W502"


def lookalike_warnings(
    results: Iterable[tuple[Need, Confidence]],
    spans: Mapping[str, Span],
    proposal: Proposal | None,
    *,
    stations: Mapping[str, str] | None = None,
    anywhere_span: Span | None = None,
    depth: int = DEPTH,
    command: str = "validate --propose-marks",
) -> list[Diagnostic]:
    """A warning for each need whose expected confidence is below its threshold: W501
    at the crossroad's span, W502 (anywhere) at ``anywhere_span``; each names the place
    it looks like and what would help.

    Args:
        proposal: :func:`propose_marks` for these needs, which the hints quote (None:
            not worked out; the hints point to ``--propose-marks``).
        stations: station names by crossroad, to name the crossroad as the user does.
        command: the command that prints ``proposal``, as the hints name it.
    """
    names = stations or {}
    out = []
    for k, (need, result) in enumerate(results):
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
        if result.stopped_early:
            sure = (
                f"{result.mean:.2f} over the first {len(result.p_at)} of {result.planned} "
                f"simulated arrivals (the rest cannot lift it)"
            )
        lifted = proposal is not None and need.met(proposal.after[k])
        if result.crossroad is None:
            message = (
                f"put down with its position unknown, the robot may not find where it is: "
                f"expected p(at the crossroad reached) after {depth + 1} segments {sure}, "
                f"below the {need.threshold:g} it acts on{like}"
            )
            hint = _anywhere_hint(proposal, command, lifted=lifted)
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
        hint = _hint(result, proposal, command, lifted=lifted)
        out.append(Diagnostic(LOOKALIKE, message, span, hint, Severity.WARNING))
    return out


def _hint(result: Confidence, proposal: Proposal | None, command: str, *, lifted: bool) -> str:
    """The marks the proposal lays (this crossroad's first), or another shape or place."""
    crossroad = result.crossroad
    other = result.lookalike
    change = "move the station"
    if other is not None:
        change = f"make path {other.path[:-1]} longer or bent, or {change}"
    if proposal is None:
        return (
            f"add a tape mark at {crossroad} (`{command}` says how many stripes, and "
            f"where else), {change}"
        )
    if not proposal.marks:
        return f"no tape mark `{command}` tries lifts it: {change}"
    own = [m for m in proposal.marks if m.crossroad == crossroad]
    marks = f"add the tape marks `{command}` proposes: {_listed(proposal.marks, crossroad)}"
    if not own:
        marks += f" (none at {crossroad}: they tell its lookalikes apart)"
    if lifted:
        return f"{marks}; or {change}"
    return f"{marks}, though with them too {crossroad} is short: {change}"


def _anywhere_hint(proposal: Proposal | None, command: str, *, lifted: bool) -> str:
    start = "start the mission with `start on`"
    if proposal is None or not proposal.marks:
        return f"lay tape marks where places look alike (`{command}` says where), or {start}"
    if lifted:
        return f"lay the tape marks `{command}` proposes: {_listed(proposal.marks)}; or {start}"
    share = proposal.anywhere
    if share is None:
        return start
    return (
        f"marks at a few places do not lift it: with marks at {share.marked} of the "
        f"{share.crossroads} crossroads it gets {share.confidence.mean:.2f}, one arrival in "
        f"ten {share.confidence.low:.2f}; {start}"
    )


def _listed(marks: Sequence[ProposedMark], first: str | None = None) -> str:
    """``2 stripes at D (`mark: 2`), 4 at E``: ``first``'s mark leads, with its key."""
    ordered = sorted(marks, key=lambda m: m.crossroad != first)
    parts = [f"{m.stripes} at {m.crossroad}" for m in ordered]
    head = ordered[0]
    unit = "stripe" if head.stripes == 1 else "stripes"
    parts[0] = f"{head.stripes} {unit} at {head.crossroad}"
    if head.crossroad == first:
        parts[0] += f" (`mark: {head.stripes}`)"
    return ", ".join(parts)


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

    def planned(self, samples: int) -> int:
        """The arrivals simulated for this need (a place: ``samples``)."""
        return ANYWHERE_SAMPLES if self.crossroad is None else samples

    def short_for_sure(self, found: Arrivals, planned: int) -> bool:
        """Whatever the arrivals not yet simulated give, :meth:`met` of all ``planned``
        is False: the mean cannot reach the threshold (the shortfall so far is more
        than all of them may have), or the tenth percentile cannot (enough arrivals
        so far are below it for ``np.quantile``'s interpolation to stay below)."""
        shortfall = float(np.add.reduce(1.0 - found.p_at))
        if shortfall > planned * (1.0 - self.threshold) + 1e-9:
            return True
        below = int(np.count_nonzero(found.p_at < self.threshold))
        return below >= math.ceil(0.1 * (planned - 1)) + 1


ROUNDS = (0.0625, 0.125, 0.375, 1.0)
"""The share of a need's arrivals simulated by each round of :func:`settle`."""


def settle(
    model: LookalikeModel,
    needs: Sequence[Need],
    *,
    depth: int = DEPTH,
    samples: int = SAMPLES,
) -> tuple[Confidence, ...]:
    """Each need's confidence, as :meth:`Need.evaluate` gives it where the need is met;
    a need short of its threshold whatever its other arrivals give stops there (its
    figures are over the arrivals simulated, ``Confidence.stopped_early``). The
    arrivals of all needs are simulated together, a round at a time; :meth:`met` of
    each is the same as with all its arrivals (an arrival is the same in any batch)."""
    planned = [need.planned(samples) for need in needs]
    found: list[Arrivals | None] = [None] * len(needs)
    for share in ROUNDS:
        asked = []
        for i, need in enumerate(needs):
            done = found[i]
            count = 0 if done is None else done.count
            upto = max(1, math.ceil(share * planned[i]))
            if upto > count and not (done and need.short_for_sure(done, planned[i])):
                asked.append((i, need.crossroad, range(count, upto)))
        more = simulate(model, [(c, r) for _, c, r in asked], depth=depth)
        for (i, _, _), got in zip(asked, more, strict=True):
            done = found[i]
            found[i] = got if done is None else done.joined(got)
    return tuple(f.confidence(model, n) for f, n in zip(_all(found), planned, strict=True))


def _all(found: Sequence[Arrivals | None]) -> list[Arrivals]:
    out = [f for f in found if f is not None]
    assert len(out) == len(found)  # the first round asks every need
    return out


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
    anywhere: MarkedShare | None = None
    """Where a robot put down anywhere is still short: what marking many crossroads
    would give it."""


def evaluate_all(
    model: LookalikeModel, needs: Sequence[Need], *, depth: int = DEPTH, samples: int = SAMPLES
) -> tuple[Confidence, ...]:
    """:meth:`Need.evaluate` of each need, their arrivals simulated in one batch."""
    planned = [need.planned(samples) for need in needs]
    requests = [(need.crossroad, range(n)) for need, n in zip(needs, planned, strict=True)]
    found = simulate(model, requests, depth=depth)
    return tuple(f.confidence(model, n) for f, n in zip(found, planned, strict=True))


class OverBudget(Exception):
    """A proposal would simulate more than the budget it was given."""


def propose_marks(
    model: LookalikeModel,
    needs: Sequence[Need],
    params: MarkParams,
    *,
    depth: int = DEPTH,
    samples: int = SAMPLES,
    budget: int | None = None,
) -> Proposal:
    """The fewest crossroad marks (greedy) that meet every need.

    Each round takes the least sure need still short of its threshold and marks its
    crossroad or, once that is tried, the places its lookalike names; of the counts the
    lines into that crossroad have room for (the profile's mark layout), the one that
    raises the sum of the confidences (mean and tenth percentile, each counted up to its
    need's threshold) the most; of counts that tie, those least like the marks already
    there (a miscount or a scuff turns none into another), and of those the fewest
    stripes. A place that raises nothing is left unmarked. Where a robot put down
    anywhere is still short at the end, :func:`marked_share` says what it would take.

    Args:
        budget: the most work to do, in states filtered times arrivals simulated (a
            trial of the marks costs the map's directed paths times the needs'
            arrivals).

    Raises:
        OverBudget: the proposal would need more than ``budget`` (at once where the
            trials of one round would).
    """
    cost = model.size * sum(need.planned(samples) for need in needs)
    if budget is not None and cost * (1 + params.max_stripes) > budget:
        raise OverBudget(f"a round's trials cost more than {budget} states x arrivals")
    spent = 0

    def evaluate(trial: LookalikeModel) -> tuple[Confidence, ...]:
        nonlocal spent
        spent += cost
        if budget is not None and spent > budget:
            raise OverBudget(f"more than {budget} states x arrivals")
        return evaluate_all(trial, needs, depth=depth, samples=samples)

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
    pairs = list(zip(needs, current, strict=True))
    complete = all(n.met(r) for n, r in pairs)
    anywhere = next((n for n, r in pairs if n.crossroad is None and not n.met(r)), None)
    share = None if anywhere is None else marked_share(model, anywhere, params, depth=depth)
    return Proposal(tuple(chosen), first, current, complete, share)


@dataclass(frozen=True, slots=True)
class MarkedShare:
    """What a robot put down anywhere gets with ``marked`` of the map's crossroads
    carrying marks of random counts (the least share of those tried that meets its
    need, or the most tried)."""

    marked: int
    crossroads: int
    confidence: Confidence
    met: bool
    laid: tuple[ProposedMark, ...]
    """The marks, by crossroad name."""


SHARES = (0.0625, 0.125, 0.25, 0.375, 0.5, 0.75, 1.0)
"""The shares of the crossroads :func:`marked_share` marks, in turn."""


def marked_share(
    model: LookalikeModel,
    need: Need,
    params: MarkParams,
    *,
    depth: int = DEPTH,
    seed: int = 0,
    shares: Sequence[float] = SHARES,
) -> MarkedShare:
    """How many crossroads a robot put down anywhere needs marked: marks of random
    counts (ones their lines have room for) on a random share of the crossroads, each
    of ``shares`` in turn (each share's crossroads include the last's), until ``need``
    is met. A crossroad's mark tells apart only the arrivals at it, and a robot put
    down anywhere may arrive anywhere: on a large grid this is hundreds of marks, where
    a greedy that adds one at a time stops short."""
    rng = np.random.default_rng([seed, len(model.crossroads)])
    order = rng.permutation(len(model.crossroads))
    pick = rng.random(len(model.crossroads))
    marks = model.marks.copy()
    into = np.argsort(model.destination, kind="stable")  # the states into each crossroad
    counts_in = np.bincount(model.destination, minlength=len(order))
    ends = np.cumsum(counts_in)
    starts = ends - counts_in
    laid: list[ProposedMark] = []
    done = 0
    result = None
    for share in shares:
        upto = math.ceil(share * len(order))
        for c in order[done:upto].tolist():
            crossroad = model.crossroads[c]
            counts = _counts_with_room(model, crossroad, params, marks)
            if counts:
                stripes = counts[int(pick[c] * len(counts))]
                marks[into[starts[c] : ends[c]]] = stripes
                laid.append(ProposedMark(crossroad, stripes))
        done = upto
        found = need.evaluate(model.with_marks(marks), depth, SAMPLES)
        result = MarkedShare(upto, len(order), found, need.met(found), tuple(laid))
        if result.met:
            break
    assert result is not None, "no shares"
    return result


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


def _counts_with_room(
    model: LookalikeModel, crossroad: str, params: MarkParams, marks: IntArray | None = None
) -> list[int]:
    """The stripe counts a crossroad mark at ``crossroad`` can have beside ``marks``
    (the model's): every line into it is unmarked, and has the room the map's loader
    asks of a mark (M218) and of it beside the one at the line's other end (M217)."""
    layout = params.layout
    the_map = model.the_map
    marks = model.marks if marks is None else marks
    arriving = the_map.arriving(crossroad)
    if any(marks[model.index[dp.name]] for dp in arriving):
        return []
    counts: list[int] = []
    for stripes in range(1, params.max_stripes + 1):
        fits = True
        for dp in arriving:
            back = int(marks[model.index[the_map.reverse_of(dp.name)]])
            fits = fits and layout.room_m(stripes) <= dp.length_m
            if back:
                both = layout.zone_m(stripes) + layout.zone_m(back) + layout.offset_m
                fits = fits and both <= dp.length_m
        if fits:
            counts.append(stripes)
    return counts


def _marked(model: LookalikeModel, crossroad: str, stripes: int) -> np.ndarray:
    marks = model.marks.copy()
    target = model.crossroads.index(crossroad)
    marks[model.destination == target] = stripes
    return marks


HINT_BUDGET = 1_000_000
"""The most work (states filtered times arrivals simulated) the warnings' hints spend
on working out the marks they quote: a map of hundreds of paths is cheap; above it
the hints point to ``--propose-marks``, which always works them out."""


def warn(
    model: LookalikeModel,
    needs: Sequence[Need],
    params: MarkParams,
    spans: Mapping[str, Span],
    *,
    propose: bool = False,
    stations: Mapping[str, str] | None = None,
    anywhere_span: Span | None = None,
    command: str = "validate --propose-marks",
) -> tuple[list[Diagnostic], Proposal | None]:
    """The warnings for ``needs`` (:func:`lookalike_warnings`) and the one proposal
    their hints quote: always worked out with ``propose``, else only where a need is
    short and it costs at most :data:`HINT_BUDGET` (None otherwise)."""
    results = settle(model, needs)
    proposal = None
    if propose:
        proposal = propose_marks(model, needs, params)
    elif not all(need.met(r) for need, r in zip(needs, results, strict=True)):
        try:
            proposal = propose_marks(model, needs, params, budget=HINT_BUDGET)
        except OverBudget:
            proposal = None
    found = lookalike_warnings(
        zip(needs, results, strict=True),
        spans,
        proposal,
        stations=stations,
        anywhere_span=anywhere_span,
        command=command,
    )
    return found, proposal


def proposal_yaml(proposal: Proposal, positions: Mapping[str, tuple[float, float]]) -> str:
    """The proposed marks as the map's ``crossroads:`` lines, to paste over the old ones."""
    if not proposal.marks:
        return "# no marks to propose\n"
    lines = ["# keep the other keys a crossroad has (description, reliability)", "crossroads:"]
    for mark in proposal.marks:
        x, y = positions[mark.crossroad]
        lines.append(f"  {mark.crossroad}: {{x: {x:g}, y: {y:g}, mark: {mark.stripes}}}")
    return "\n".join(lines) + "\n"

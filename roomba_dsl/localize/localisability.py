"""The localisability check: how sure the filter can be on arriving at a crossroad.

Stage: ahead of any run (``validate``, ``compile``). Input: a :class:`Map`, a robot
profile and the crossroads to confirm; output: per crossroad, the distribution of the
filter's p(at that crossroad) on arrival, the place it is most taken for, and for
``--propose-marks`` the fewest tape marks that lift every crossroad over a threshold.
Pure: no files, no printing.

**What it simulates.** An arrival at crossroad ``c`` on directed path ``s`` is the end
of a history of ``depth + 1`` segments (``s`` and the ``depth`` before it, drawn
backwards at random over the map's ways in), filtered from a uniform belief with the
filter's own model (:mod:`roomba_dsl.localize.bayes`):

- predict through the map's exits for the action that meant the turn made, with the
  kidnap mixture, weighted by the turn evidence of a rotation drawn from the
  profile's rotation model (:class:`~roomba_dsl.localize.turns.RotationLikelihood`)
  and renormalised per source, as :func:`~roomba_dsl.localize.bayes.with_turn_evidence`;
- correct with the shape likelihood of a drive of ``s`` against every path (below),
  and with the stripe count, drawn from the profile's mark sensing
  (:mod:`roomba_dsl.localize.marks`), against every path's arrival mark.

A uniform start ``depth`` segments back is the question "does the map itself tell this
place apart within a few crossroads": what a robot put down anywhere, recovering after
a kidnap, or re-confirming after a doubtful turn has to go on. A longer true history
only helps, so the figure is the cautious one.

**Shapes and their noise.** Reference shapes are compared with the filter's alignment
(best proper rotation, scale clipped to the profile's band). A drive of ``u`` measured
against ``v`` costs about ``sum_i sqrt(d_i^2 + e^2) - e`` more than against ``u`` itself,
where ``d_i`` are the aligned reference points' distances and ``e`` the per-point
spread of a true match (for a normal spread, ``E|d + n| - E|n|``): the profile's gate
(the fitted 99th percentile of a true match's J, about three spreads) over three per
point. So two shapes closer than the noise are called alike, not told apart by a
difference of millimetres. The log-likelihood ratio is floored as the filter floors it.
"""

from __future__ import annotations

import itertools
import math
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from types import MappingProxyType

import numpy as np
import numpy.typing as npt

from roomba_dsl.localize.bayes import ACTIONS, exit_rows
from roomba_dsl.localize.marks import stripe_log_likelihood
from roomba_dsl.localize.profile import MarkParams, RobotProfile
from roomba_dsl.localize.shape import ReferenceBank, canonical_shapes, resample_batch
from roomba_dsl.localize.sparse import SparseTables
from roomba_dsl.localize.turns import ARRIVE_WINDOW_M, DEPART_WINDOW_M, RotationLikelihood
from roomba_dsl.map.headings import window_heading_rad
from roomba_dsl.map.model import Action, DirectedPath, Map

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
BoolArray = npt.NDArray[np.bool_]

DEPTH = 4
"""Segments of history before the arrival ("within a few crossroads")."""
SAMPLES = 16
"""Simulated arrivals per crossroad (spread over its arriving paths)."""
SPREADS_IN_GATE = 3.0
"""The gate is the 99th percentile of a true match: about this many spreads."""
CARRY_FRACTION = 0.1
"""States holding less than this fraction of the uniform share have their mass spread
uniformly by a prediction rather than carried along their exits (the kidnap mixture
already puts more than that everywhere; as the sparse filter does with its floor)."""
_ACTION_CODE = {action: a for a, action in enumerate(ACTIONS)}


@dataclass(frozen=True, eq=False)
class MarkSensing:
    """How the filter reads tape marks, as a table over the readable counts."""

    log_table: FloatArray
    """``(M + 1, M + 1)``: ``log p(read k | true m)`` at ``[k, m]``."""

    @classmethod
    def of(cls, params: MarkParams) -> MarkSensing:
        counts = np.arange(params.max_stripes + 1, dtype=np.intp)
        rows = [stripe_log_likelihood(k, counts, params) for k in range(params.max_stripes + 1)]
        return cls(np.stack(rows))

    @property
    def max_stripes(self) -> int:
        return int(self.log_table.shape[0]) - 1


@dataclass(frozen=True, eq=False)
class LookalikeModel:
    """The filter's model of one map, reduced to what the check simulates; build it
    with :meth:`build`, change the marks with :meth:`with_marks`."""

    the_map: Map
    names: tuple[str, ...]
    index: Mapping[str, int]
    """State of each directed path."""
    crossroads: tuple[str, ...]
    destination: IntArray
    """(N,) each state's arrival crossroad (index into ``crossroads``)."""
    shape_of: IntArray
    """(N,) each state's shape (index into ``shape_llr``)."""
    shape_llr: FloatArray
    """(U, U) expected ``log L(drive of u | v) - log L(drive of u | u)``."""
    tables: SparseTables
    """Forward exits per action (:class:`~roomba_dsl.localize.sparse.SparseTables`)."""
    depart_rad: FloatArray
    arrive_rad: FloatArray
    nominal_rad: FloatArray
    """(V,) the distinct nominal rotations of the map's turns (a grid has a few)."""
    nominal_of: IntArray
    """(A + 1, N, W) the nominal rotation of each exit in ``tables`` (index into
    ``nominal_rad``)."""
    rotation: RotationLikelihood
    kidnap_p: float
    marks: IntArray
    """(N,) the stripe count each state arrives with (0: none)."""
    sensing: MarkSensing

    @classmethod
    def build(cls, the_map: Map, profile: RobotProfile) -> LookalikeModel:
        """The model of ``the_map`` (its marks included) under ``profile``."""
        params = profile.localization
        names = tuple(the_map.directed_paths)
        marks = np.array([the_map.arrival_mark(n) for n in names], dtype=np.intp)
        where = {name: i for i, name in enumerate(the_map.crossroads)}
        paths = [the_map.directed_paths[n] for n in names]
        ends = np.array([(*p.geometry[0], *p.geometry[-1]) for p in paths], dtype=float)
        straight = np.array([len(p.geometry) == 2 for p in paths])
        shape_of, shapes = _distinct_shapes(paths, ends, straight, params.resample_points)
        spread_m = params.gate_m / params.resample_points / SPREADS_IN_GATE
        llr = -_noisy_costs(shapes, params.scale_min, params.scale_max, spread_m) / params.tau_m
        # The forward tables only: the check predicts from where the belief is.
        tables = SparseTables.from_exits(exit_rows(the_map, names), len(names))
        depart = _headings(paths, ends, straight, from_end=False)
        arrive = _headings(paths, ends, straight, from_end=True)
        values, nominal_of = _nominal_rotations(tables.dst, depart, arrive)
        return cls(
            the_map=the_map,
            names=names,
            index=MappingProxyType({name: i for i, name in enumerate(names)}),
            crossroads=tuple(the_map.crossroads),
            destination=np.array([where[p.destination] for p in paths], dtype=np.intp),
            shape_of=shape_of,
            shape_llr=np.maximum(llr, -params.gate_m / params.tau_m),
            tables=tables,
            depart_rad=depart,
            arrive_rad=arrive,
            nominal_rad=values,
            nominal_of=nominal_of,
            rotation=RotationLikelihood.from_params(params),
            kidnap_p=params.kidnap_p,
            marks=marks,
            sensing=MarkSensing.of(profile.marks),
        )

    @property
    def size(self) -> int:
        return len(self.names)

    def with_marks(self, marks: IntArray) -> LookalikeModel:
        """The same model with other arrival marks (what a proposal tries)."""
        return replace(self, marks=marks)


def _headings(
    paths: Sequence[DirectedPath], ends: FloatArray, straight: BoolArray, *, from_end: bool
) -> FloatArray:
    """The filter's nominal headings (:class:`~roomba_dsl.localize.turns.TurnGeometry`):
    a straight line's own, other lines' over the measuring windows."""
    window = ARRIVE_WINDOW_M if from_end else DEPART_WINDOW_M
    out: FloatArray = np.arctan2(ends[:, 3] - ends[:, 1], ends[:, 2] - ends[:, 0])
    for i in np.flatnonzero(~straight).tolist():
        out[i] = window_heading_rad(paths[i], window, from_end=from_end)
    return out


def _nominal_rotations(
    dst: IntArray, depart: FloatArray, arrive: FloatArray
) -> tuple[FloatArray, IntArray]:
    """The distinct nominal rotations of the exits in ``dst`` (``(A + 1, N, W)``) and
    each exit's index into them. The actions' tables list the same exits where every
    turn can happen (the usual reliability tables): then one is worked out for all."""
    actions = dst.shape[0] - 1
    same = all(np.array_equal(dst[a], dst[0]) for a in range(1, actions))
    tables = dst[:1] if same else dst
    nominal = depart[tables] - arrive[None, :, None]
    nominal = np.round((nominal + math.pi) % (2 * math.pi) - math.pi, 9)
    values, where = np.unique(nominal, return_inverse=True)
    ids = where.reshape(nominal.shape).astype(np.intp)
    if same:  # laid out in full: a prediction gathers rows of it by (action, state)
        ids = np.ascontiguousarray(np.broadcast_to(ids, dst.shape))
    return values, ids


def _distinct_shapes(
    paths: Sequence[DirectedPath], ends: FloatArray, straight: BoolArray, points: int
) -> tuple[IntArray, FloatArray]:
    """Each directed path's shape index and the ``(U, points, 2)`` canonical shapes.

    Straight lines are one shape per length (to 0.1 µm, as the filter's bank dedupes),
    found without resampling each: a grid's 40,000 paths have a few hundred shapes.
    """
    length = np.round(np.hypot(ends[:, 2] - ends[:, 0], ends[:, 3] - ends[:, 1]), 7)
    # A key per path: its length for a straight line, its own index (< 0) otherwise.
    key = np.where(straight, length, -1.0 - np.arange(len(paths)))
    _, first, shape_of = np.unique(key, return_index=True, return_inverse=True)
    canon = np.empty((first.shape[0], points, 2))
    for i, at in enumerate(first.tolist()):
        line = np.array(paths[at].geometry, dtype=float)
        canon[i] = canonical_shapes(resample_batch(line[None], points))[0]
    names = tuple(paths[i].name for i in first.tolist())
    bank = ReferenceBank.from_shapes(names, canon, np.zeros(len(first)))
    # The bank merges loops and bends that are one shape up to a rigid motion.
    return bank.shape_of[shape_of.reshape(-1)], bank.shapes


def _noisy_costs(
    shapes: FloatArray, scale_min: float, scale_max: float, spread_m: float
) -> FloatArray:
    """``(U, U)``: the extra cost of measuring a drive of shape ``u`` against ``v``
    (the module docstring), at the filter's alignment of ``u``'s reference onto ``v``."""
    x, y = shapes[:, :, 0], shapes[:, :, 1]
    energy = np.add.reduce(x * x + y * y, axis=1)
    out = np.empty((shapes.shape[0], shapes.shape[0]))
    for u in range(shapes.shape[0]):
        zx, zy = x[u], y[u]
        dot = x @ zx + y @ zy
        cross = y @ zx - x @ zy
        norm = np.hypot(dot, cross)
        scale = np.clip(norm / max(energy[u], 1e-18), scale_min, scale_max)
        factor = scale / np.maximum(norm, 1e-18)
        c0, c1 = (dot * factor)[:, None], (cross * factor)[:, None]
        dx = x - (c0 * zx - c1 * zy)
        dy = y - (c0 * zy + c1 * zx)
        distance = np.sqrt(dx * dx + dy * dy + spread_m * spread_m) - spread_m
        out[u] = np.add.reduce(distance, axis=1)
    return out


# -- simulated arrivals ----------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Lookalike:
    """A place the filter takes an arrival for: arriving on ``other`` instead of ``path``."""

    path: str
    crossroad: str
    other: str
    other_crossroad: str


@dataclass(frozen=True, slots=True)
class Confidence:
    """p(at the true crossroad) over simulated arrivals at ``crossroad`` (None: at
    crossroads drawn over the whole map, a robot put down anywhere)."""

    crossroad: str | None
    p_at: tuple[float, ...]
    """One per simulated arrival."""
    lookalike: Lookalike | None
    """The place most often holding the most belief elsewhere (None: nowhere does)."""
    planned: int = 0
    """The arrivals the check set out to simulate: more than ``p_at`` holds where it
    stopped once the rest could not lift the figures to the threshold asked."""

    @property
    def stopped_early(self) -> bool:
        return self.planned > len(self.p_at)

    @property
    def mean(self) -> float:
        return float(np.mean(self.p_at))

    @property
    def low(self) -> float:
        """The 10th percentile: one arrival in ten is at most this sure."""
        return float(np.quantile(self.p_at, 0.1))

    def share_below(self, threshold: float) -> float:
        """The share of arrivals below ``threshold`` (the pilot then does not confirm)."""
        return float(np.mean(np.array(self.p_at) < threshold))


def arrival_confidence(
    model: LookalikeModel,
    crossroad: str,
    *,
    depth: int = DEPTH,
    samples: int = SAMPLES,
    seed: int = 0,
) -> Confidence:
    """Simulate ``samples`` arrivals at ``crossroad``, spread over the paths into it
    (module docstring).

    Raises:
        KeyError: ``crossroad`` is no crossroad of the map.
    """
    (found,) = simulate(model, [(crossroad, range(samples))], depth=depth, seed=seed)
    return found.confidence(model)


ANYWHERE_SAMPLES = 64
"""Arrivals drawn over the whole map for :func:`anywhere_confidence`."""


def anywhere_confidence(
    model: LookalikeModel,
    *,
    depth: int = DEPTH,
    samples: int = ANYWHERE_SAMPLES,
    seed: int = 0,
) -> Confidence:
    """Simulate ``samples`` arrivals on directed paths drawn uniformly over the map: how
    sure a robot put down anywhere is of where it is after ``depth + 1`` segments (what
    a ``start unknown`` mission must be before it can head for its goal)."""
    (found,) = simulate(model, [(None, range(samples))], depth=depth, seed=seed)
    return found.confidence(model)


@dataclass(frozen=True, eq=False)
class Arrivals:
    """Simulated arrivals at ``crossroad`` (None: on paths drawn over the whole map), in
    the order of their sample numbers."""

    crossroad: str | None
    last: IntArray
    """(K,) the state each arrival came in on."""
    p_at: FloatArray
    """(K,) p(at the crossroad it reached)."""
    other: IntArray
    """(K,) the state holding the most belief elsewhere where the arrival is not sure,
    else -1."""

    @property
    def count(self) -> int:
        return int(self.p_at.shape[0])

    def joined(self, more: Arrivals) -> Arrivals:
        """These arrivals and ``more`` (the next sample numbers)."""
        return Arrivals(
            self.crossroad,
            np.concatenate([self.last, more.last]),
            np.concatenate([self.p_at, more.p_at]),
            np.concatenate([self.other, more.other]),
        )

    def confidence(self, model: LookalikeModel, planned: int = 0) -> Confidence:
        """The distribution of p(at the crossroad) over these arrivals, and the
        lookalike most often the likeliest elsewhere when an arrival is not sure
        (``planned``: the arrivals the check set out to simulate)."""
        unsure = np.flatnonzero(self.other >= 0).tolist()
        counted = Counter((int(self.last[k]), int(self.other[k])) for k in unsure)
        lookalike = None
        if counted:
            (path, other), _ = counted.most_common(1)[0]
            lookalike = Lookalike(
                model.names[path],
                model.crossroads[int(model.destination[path])],
                model.names[other],
                model.crossroads[int(model.destination[other])],
            )
        return Confidence(
            self.crossroad, tuple(self.p_at.tolist()), lookalike, max(planned, self.count)
        )


CHUNK_CELLS = 1 << 20
"""Beliefs filtered at once: rows times states (8 MB a row block of float64)."""


def simulate(
    model: LookalikeModel,
    requests: Sequence[tuple[str | None, range]],
    *,
    depth: int = DEPTH,
    seed: int = 0,
) -> list[Arrivals]:
    """The arrivals numbered ``range`` at each requested crossroad (None: anywhere),
    filtered in one batch.

    Each arrival draws from its own generator, seeded by ``seed``, its place and its
    number, so that an arrival comes out the same whichever batch it is filtered in:
    the first samples of a place, then more of them, are the samples of one call.

    Raises:
        KeyError: a requested crossroad is no crossroad of the map.
    """
    drawn = [_draw(model, target, k, depth, seed) for target, ks in requests for k in ks]
    if not drawn:
        return [_no_arrivals(target) for target, _ in requests]
    states = np.array([d[0] for d in drawn], dtype=np.intp)
    codes = np.array([d[1] for d in drawn], dtype=np.intp).reshape(len(drawn), depth)
    noise = np.array([d[2] for d in drawn], dtype=float).reshape(len(drawn), depth)
    reads = np.array([d[3] for d in drawn], dtype=float)
    rows = max(1, CHUNK_CELLS // model.size)
    p_at = np.empty(len(drawn))
    other = np.empty(len(drawn), dtype=np.intp)
    for at in range(0, len(drawn), rows):
        block = slice(at, at + rows)
        p_at[block], other[block] = _outcome(
            model,
            states[block],
            _filter(model, states[block], codes[block], noise[block], reads[block]),
        )
    out, at = [], 0
    for target, ks in requests:
        part = slice(at, at + len(ks))
        out.append(Arrivals(target, states[part, -1], p_at[part], other[part]))
        at += len(ks)
    return out


def _no_arrivals(target: str | None) -> Arrivals:
    empty = np.empty(0, dtype=np.intp)
    return Arrivals(target, empty, np.empty(0), empty)


def _draw(
    model: LookalikeModel, target: str | None, k: int, depth: int, seed: int
) -> tuple[list[int], list[int], FloatArray, FloatArray]:
    """Arrival ``k`` at ``target``: its history's states, the action code of each turn,
    the rotation noise at each turn and the uniform draw of each stripe reading."""
    the_map = model.the_map
    place = len(model.crossroads) if target is None else model.crossroads.index(target)
    rng = np.random.default_rng([seed, place, k])
    if target is None:
        last = model.names[int(rng.integers(model.size))]
    else:
        arriving = the_map.arriving(target)
        last = arriving[k % len(arriving)].name
    history = _history(the_map, last, depth, rng)
    codes = []
    for came, went in itertools.pairwise(history):
        turn = the_map.turn(came, went)
        assert turn is not None  # a history follows the map's ways
        codes.append(_ACTION_CODE[Action.for_turn(turn)])
    noise = _rotation_noise(model, rng, depth)
    return [model.index[name] for name in history], codes, noise, rng.random(depth + 1)


def _outcome(model: LookalikeModel, states: IntArray, p: FloatArray) -> tuple[FloatArray, IntArray]:
    """Each row's p(at the crossroad its truth reached) and the state holding the most
    belief elsewhere where that is not sure (-1 where it is)."""
    at = model.destination[None, :] == model.destination[states[:, -1]][:, None]
    p_at = np.add.reduce(np.where(at, p, 0.0), axis=1)
    elsewhere = np.where(at, -1.0, p)
    best = np.argmax(elsewhere, axis=1)
    rows = np.arange(states.shape[0])
    unsure = (elsewhere[rows, best] > 0.01 * (1.0 - p_at)) & (p_at < 0.999)
    return p_at, np.where(unsure, best, -1)


def _history(the_map: Map, last: str, depth: int, rng: np.random.Generator) -> list[str]:
    """``depth + 1`` directed paths ending with ``last``, drawn backwards uniformly over
    the paths arriving where each one departs; a U-turn only where it is the one way in
    (a robot turns back at dead ends, not on its way somewhere)."""
    out = [last]
    for _ in range(depth):
        after = out[-1]
        ways_in = the_map.arriving(the_map.directed_paths[after].origin)
        onward = [dp for dp in ways_in if dp.name != the_map.reverse_of(after)] or ways_in
        out.append(onward[int(rng.integers(len(onward)))].name)
    out.reverse()
    return out


def _filter(
    model: LookalikeModel,
    states: IntArray,
    codes: IntArray,
    noise: FloatArray,
    reads: FloatArray,
) -> FloatArray:
    """``(B, N)`` beliefs after each row's history of true states, from uniform; the
    actions meant, the rotation noise and the stripe draws are the rows' own."""
    count, steps = states.shape
    n = model.size
    belief = _correct(model, np.full((count, n), 1.0 / n), states[:, 0], reads[:, 0])
    for step in range(1, steps):
        measured = model.depart_rad[states[:, step]] - model.arrive_rad[states[:, step - 1]]
        measured = measured + noise[:, step - 1]
        belief = _predict(model, belief, codes[:, step - 1], measured)
        belief = _correct(model, belief, states[:, step], reads[:, step])
    return belief


def _predict(
    model: LookalikeModel, belief: FloatArray, codes: IntArray, measured: FloatArray
) -> FloatArray:
    """Eq. 7 with the kidnap mixture and turn evidence, carried from where the belief
    holds mass: each row's action (``codes``) is the one meant for the turn its truth
    made, and ``measured`` the rotation its robot measured there.

    Row by row: a row's exits (a few thousand by four on a 100x100 grid) stay in the
    cache between the gathers, and each bin sums its terms in the order a batch of
    all rows would."""
    count, n = belief.shape
    keep = 1.0 - model.kidnap_p
    # p(measured | nominal) per row and distinct nominal rotation, then gathered.
    fit = np.exp(model.rotation.log_likelihood(measured[:, None], model.nominal_rad[None, :]))
    width = model.tables.dst.shape[2]
    dst_table = model.tables.dst.reshape(-1, width)  # (A + 1) * N rows
    prob_table = model.tables.prob.reshape(-1, width)
    nominal_table = model.nominal_of.reshape(-1, width)
    carried: FloatArray = np.empty((count, n))
    moved = np.empty(count)
    for row in range(count):
        sources = np.flatnonzero(belief[row] > CARRY_FRACTION / n)
        share = belief[row].take(sources) * keep
        entry = sources + int(codes[row]) * n
        weight = prob_table.take(entry, axis=0)  # (E, W)
        weight *= fit[row].take(nominal_table.take(entry, axis=0))
        total = np.add.reduce(weight, axis=1)
        np.maximum(total, 1e-300, out=total)  # a source with no exit keeps no mass to share
        weight *= (share / total)[:, None]
        carried[row] = np.bincount(
            dst_table.take(entry, axis=0).reshape(-1), weights=weight.reshape(-1), minlength=n
        )
        # Summed one by one (bincount), not pairwise: the figures of a batch of rows.
        moved[row] = np.bincount(np.zeros_like(sources), weights=share, minlength=1)[0]
    rest = np.add.reduce(belief, axis=1) * keep - moved
    carried += ((model.kidnap_p * np.add.reduce(belief, axis=1) + rest) / n)[:, None]
    return carried


def _rotation_noise(model: LookalikeModel, rng: np.random.Generator, count: int) -> FloatArray:
    """Measured minus nominal rotation: the profile's normal core, or its uniform floor."""
    core = rng.normal(0.0, model.rotation.spread_rad, count)
    floor = rng.uniform(-math.pi, math.pi, count)
    noise: FloatArray = np.where(rng.random(count) < model.rotation.floor, floor, core)
    return noise


def _correct(
    model: LookalikeModel, belief: FloatArray, true: IntArray, draws: FloatArray
) -> FloatArray:
    """Eq. 8-9: each row times the likelihood of a drive of its true state."""
    # Per shape first (a grid has a few hundred), then gathered to the states.
    posterior = np.exp(model.shape_llr[model.shape_of[true]]).take(model.shape_of, axis=1)
    sensing = model.sensing
    if model.marks.any():  # else every state reads alike: no evidence
        read = np.exp(sensing.log_table[:, model.marks[true]])  # (M + 1, B)
        cumulative = np.cumsum(read / np.add.reduce(read, axis=0), axis=0)
        drawn = np.add.reduce(cumulative < draws, axis=0)
        observed = np.minimum(drawn, sensing.max_stripes)
        posterior *= np.exp(sensing.log_table[observed]).take(model.marks, axis=1)
    posterior *= belief
    posterior /= np.add.reduce(posterior, axis=1, keepdims=True)
    return posterior


# -- the check ------------------------------------------------------------------------


def check(
    model: LookalikeModel,
    crossroads: Iterable[str],
    *,
    depth: int = DEPTH,
    samples: int = SAMPLES,
) -> tuple[Confidence, ...]:
    """The arrival confidence of each of ``crossroads`` (each once, in the given order)."""
    return tuple(
        arrival_confidence(model, c, depth=depth, samples=samples)
        for c in dict.fromkeys(crossroads)
    )

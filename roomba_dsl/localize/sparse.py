"""The Bayes filter stepped over the belief's support: sparse beliefs and their steps.

A dense step (:mod:`roomba_dsl.localize.bayes`) touches every directed path: on a
100x100 grid, 39,608 of them, although after a few crossroads the belief sits on a
handful. Here a belief is a **support** (states with their own log probability) and a
uniform **floor** (one log probability shared by every other state). The kidnap
mixture is what makes the floor: every prediction puts ``eps / N`` everywhere.

A sparse step, from a support ``S`` with floor ``f`` (``m_F = (N - |S|) f``)::

    predict   p(q) = (1 - eps) sum_{j in S} T(q | j) b(j) + f',   q in S' (S's successors)
              f'   = ((1 - eps) m_F + eps) / N                     every other state
    measure   L(q) for q in S' only (the reference bank's shape of q)
    correct   b(q) = p(q) L(q) / Z,   Z = sum_{S'} p L + f' * sum_{x not in S'} L(x)

What is **exact** (the dense step's numbers, given this input): the transported mass
of the support, through the same transition table (with an optional per-edge
log-likelihood factor, for turn evidence); the kidnap mass ``eps``, uniform; and the
likelihood of every path in ``S'`` (with an optional per-state factor, for a tape mark's
stripe count: :class:`StateEvidence`; off the support it is taken at its most, so the
floor errs heavier and criterion (c) stays a bound). What is **approximate**:

1. *The floor's own transport.* ``T`` applied to a uniform floor is not uniform (a
   state with more ways in gets more); it is spread uniformly, mass kept. Any single
   state's exact prior is at most ``(1 - eps) f c_max + eps / N`` (``c_max``: the most
   probability any state receives from a uniform belief), which the criterion uses.
2. *The likelihood of the paths off the support* ("the kidnap floor times each path's
   own likelihood" is their exact posterior). They are not compared with the segment.
   Length is the main clue, and the alignment's scale reaches only the paths whose
   resampled length lies in ``[scale_min, scale_max]`` times the segment's: those
   ``n_band`` paths are counted (two binary searches over the bank's paths sorted by
   length) and given the band's mean likelihood, estimated from ``PROBES`` paths spread
   through the band by length rank; the rest the likelihood floor ``e^(-J_gate/tau)``.
   So ``sum_{x not in S'} L(x) ~ n_band L_band + n_rest L_gate``. (Crediting the band
   with the support's best likelihood instead fails after a kidnap: the paths
   elsewhere then fit better than the support.)
3. *The posterior floor is uniform* (mass right, distribution not: the exact one
   follows each path's own likelihood), and a kidnapped-to path's belief is not
   carried from step to step while the step stays sparse.
4. *Pruning.* A support state whose history mass ``(1 - eps) T b(q) L(q) / Z`` (its
   posterior less its floor share) is at most ``prune_mass / |S'|``, and whose
   posterior is at most ``prune_mass``, goes into the floor: at most ``prune_mass`` of
   history moves per step, and no state holding more than ``prune_mass`` moves.

**When the step is dense instead** (the criterion, per trial, after the sparse
prediction and the support's likelihoods):

a. the predicted support is empty (a flat belief: start unknown, or after a dense
   step that left it wide) or larger than ``max_support_fraction`` of the states;
b. the floor's estimated posterior mass exceeds ``floor_mass``: its approximation
   (2, 3) could move the support's probabilities by about that much;
c. a path off the support could reach ``kidnap_ratio`` of the best support path's
   posterior: ``f'_max L_else >= kidnap_ratio max_{S'} p L``. First with a perfect
   match (``L_else = 1 + L_gate``, ``J = 0``); where that fires (a segment the support
   fits only roughly: about one step in nine on a grid), again with the best
   likelihood a path off the support can have: the best of the distinct shapes whose
   length lies in the band widened to twice its width (measured), and for every other
   shape ``J >= J_far - J_top``, where ``J_far`` (:attr:`FilterModel.far_m`) is the
   least cost between two of the map's shapes outside each other's widened band and
   ``J_top`` the support's best fit (the triangle inequality of the cost, through the
   support's shape). When it does not fire, no path off the support can have more than
   ``kidnap_ratio`` of the top one's posterior, so the argmax is in the support (and is
   the dense step's). It is also what notices a kidnap: the support then fits badly,
   and the paths where the robot now is fit well;
d. no support path has ``J <= J_gate`` (the dense step decides ``unmatched``), or a
   value is not finite (the dense step decides ``reset``).

A dense step gives the dense filter's numbers bit for bit (:class:`Localizer.update`'s
functions on the densified belief). It hands back a support (:func:`settle`): the
states above ``prune_mass`` and the fewest others that hold all but ``settle_mass`` of
the history mass (the posterior less this step's kidnap share), when they fit in the
room a prediction can fan out (``max_support_fraction`` of the states over the most
successors a state has); otherwise the belief stays dense (all N states), so a run that
never localizes is the dense filter's, step for step. Maps with fewer than
``min_states`` directed paths always step dense.

Beliefs are batched as compressed rows (:class:`SparseBeliefs`, one trial per row);
every operation works within a row (sorts keyed by row, sums by ``reduceat`` over a
row's slice, real arithmetic only), so a trial's row is bit for bit the same alone or in
a batch. The per-state error this leaves, against the dense step from the same belief,
is measured by benchmarks/bench_localize_sparse.py and held by tests/test_sparse.py.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
import numpy.typing as npt

from roomba_dsl.localize.shape import (
    ReferenceBank,
    Resampled,
    pair_costs,
    polyline_lengths,
    resampled_costs,
    segment_energies,
)

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
BoolArray = npt.NDArray[np.bool_]

EdgeLogFactor = Callable[[IntArray, IntArray, IntArray], FloatArray]
"""``log_factor(trial, src, dst)``: a log-likelihood per transition, multiplied into the
prediction (arrays of one shape: the trial's row in the batch, the directed path
arrived on, the one departed on). For turn evidence, ``log p(measured rotation | the
turn from src to dst)`` as a ratio to the rotation's marginal: the floor's and the
kidnap's mass, whose edges are not enumerated, take factor 1."""


@dataclass(frozen=True, eq=False)
class StateEvidence:
    """A log-likelihood per state beside the shape's (a tape mark's stripe count), for
    a batch of K trials: ``log_factor(trial, state)`` on the support's entries, and
    ``else_log[k]``, the most it can be for any state off row k's support (what the
    floor's estimate and the kidnap bound (c) are multiplied by: the safe side)."""

    log_factor: Callable[[IntArray, IntArray], FloatArray]
    else_log: FloatArray
    class_log: FloatArray | None = None
    """``(K, C)``: the factor is one of C values, by the state's class (a mark's count);
    with :attr:`class_lengths_m` the floor is estimated class by class, not at
    ``else_log`` (a bound that would weigh every path off the support as a match)."""
    class_lengths_m: tuple[FloatArray, ...] = ()
    """Each class's states' resampled lengths, ascending (its share of a length band)."""


@dataclass(frozen=True, slots=True)
class SparseParams:
    """When a step may be sparse, and how much it may approximate (module docstring)."""

    min_states: int = 1000
    """Maps with fewer directed paths always step dense (a dense step is cheap there)."""
    max_support_fraction: float = 1.0 / 16.0
    """A predicted support above this fraction of the states steps dense."""
    prune_mass: float = 1e-3
    """Probability a sparse step may fold from support states into the floor."""
    settle_mass: float = 0.02
    """History mass a dense step may fold into the floor when it hands back a support."""
    floor_mass: float = 0.05
    """A step whose floor would hold more posterior mass than this steps dense."""
    kidnap_ratio: float = 0.01
    """A step where a perfect match off the support could reach this fraction of the
    best support path's posterior steps dense."""

    def max_support(self, states: int) -> int:
        """The largest support a sparse step takes on a map of ``states`` paths."""
        if states < self.min_states:
            return 0
        return int(states * self.max_support_fraction)


@dataclass(frozen=True, eq=False)
class SparseTables:
    """What a sparse step reads, built once per map from the reverse transitions.

    Actions are indexed as in the reverse tables; one more table, at index ``stay``,
    maps every state to itself (a step without a prediction: the first segment).
    """

    dst: IntArray
    """(A + 1, N, W) where each state's action can lead, in state order (padding: 0)."""
    prob: FloatArray
    """(A + 1, N, W) with what probability (padding: 0)."""
    inflow_max: FloatArray
    """(A + 1,) the most probability one state receives from a uniform belief."""

    @property
    def stay(self) -> int:
        return int(self.dst.shape[0]) - 1

    @property
    def size(self) -> int:
        return int(self.dst.shape[1])

    @classmethod
    def build(cls, src: IntArray, prob: FloatArray) -> SparseTables:
        """Forward tables from ``(A, N, W)`` reverse ones (``Localizer._src``, ``_prob``)."""
        actions, n, _ = src.shape
        rows = []
        for a in range(actions):
            keep = prob[a] > 0.0
            dst = np.broadcast_to(np.arange(n)[:, None], keep.shape)[keep]
            source, p = src[a][keep], prob[a][keep]
            order = np.lexsort((dst, source))  # by source, then destination
            rows.append((source[order], dst[order], p[order]))
        inflow = np.append(np.max(np.add.reduce(prob, axis=2), axis=1), 1.0)
        return cls._laid_out(rows, n, inflow)

    @classmethod
    def from_exits(
        cls, rows: Sequence[tuple[IntArray, IntArray, FloatArray]], n: int
    ) -> SparseTables:
        """The tables :meth:`build` makes, from every action's steps (destination,
        source, probability; ``bayes.exit_rows``) between ``n`` states, without the
        reverse tables (what the localisability check needs)."""
        forward = []
        inflow = np.empty(len(rows) + 1)
        seen: tuple[IntArray, IntArray, IntArray] | None = None
        for a, (dst, source, p) in enumerate(rows):
            keep = p > 0.0
            dst, source, p = dst[keep], source[keep], p[keep]
            # Where every turn can happen, the actions list the same steps: sorted once.
            if seen is None or not (_same(seen[0], dst) and _same(seen[1], source)):
                seen = (dst, source, np.lexsort((dst, source)))  # by source, then destination
            order = seen[2]
            forward.append((source[order], dst[order], p[order]))
            # Summed into each state by source, as a reverse table's row holds them.
            into = np.bincount(forward[-1][1], weights=forward[-1][2], minlength=n)
            inflow[a] = into.max() if n else 0.0
        inflow[-1] = 1.0
        return cls._laid_out(forward, n, inflow)

    @classmethod
    def _laid_out(
        cls, rows: Sequence[tuple[IntArray, IntArray, FloatArray]], n: int, inflow: FloatArray
    ) -> SparseTables:
        """The tables of every action's steps ordered by (source, destination)."""
        actions = len(rows)
        width = max(1, *(int(np.bincount(s, minlength=n).max()) for s, _, _ in rows if s.size))
        dst_all = np.zeros((actions + 1, n, width), dtype=np.intp)
        prob_all = np.zeros((actions + 1, n, width))
        slot, slotted = np.empty(0, dtype=np.intp), np.empty(0, dtype=np.intp)
        for a, (source, dst, p) in enumerate(rows):
            if not _same(slotted, source):
                slot = np.arange(source.shape[0]) - np.searchsorted(source, source, side="left")
                slotted = source
            dst_all[a, source, slot] = dst
            prob_all[a, source, slot] = p
        dst_all[actions, :, 0] = np.arange(n)
        prob_all[actions, :, 0] = 1.0
        return cls(dst=dst_all, prob=prob_all, inflow_max=inflow)


def _same(a: IntArray, b: IntArray) -> bool:
    return a is b or np.array_equal(a, b)


@dataclass(frozen=True, eq=False)
class SparseBelief:
    """One belief: ``log_p`` on ``states`` (ascending), ``log_floor`` on every other.

    All N states in ``states`` is a dense belief (its floor unused, ``-inf``); no state
    with ``log_floor = -log N`` is the uniform one.
    """

    size: int
    states: IntArray
    log_p: FloatArray
    log_floor: float

    @classmethod
    def uniform(cls, size: int) -> SparseBelief:
        return cls(size, np.empty(0, dtype=np.intp), np.empty(0), -math.log(size))

    @classmethod
    def on(cls, size: int, states: Sequence[int]) -> SparseBelief:
        """Equally likely on ``states``, impossible elsewhere."""
        chosen = np.unique(np.asarray(states, dtype=np.intp))
        return cls(size, chosen, np.full(chosen.shape[0], -math.log(chosen.shape[0])), -math.inf)

    @classmethod
    def of_dense(cls, log_belief: FloatArray) -> SparseBelief:
        """A dense ``(N,)`` log belief as it is (every state in the support)."""
        values = np.asarray(log_belief, dtype=float)
        return cls(values.shape[0], every_state(values.shape[0]), values.copy(), -math.inf)

    @property
    def log_total(self) -> float:
        """The log of the total probability (0 when normalised)."""
        outside = self.size - self.states.shape[0]
        floor = self.log_floor + math.log(outside) if outside else -math.inf
        return float(np.logaddexp(np.logaddexp.reduce(self.log_p), floor))

    @property
    def is_dense(self) -> bool:
        return int(self.states.shape[0]) == self.size

    def dense(self) -> FloatArray:
        """The ``(N,)`` log belief."""
        out = np.full(self.size, self.log_floor)
        out[self.states] = self.log_p
        return out


@lru_cache(maxsize=8)
def every_state(size: int) -> IntArray:
    """``0 .. size - 1``, read-only (the support of a dense belief)."""
    states = np.arange(size, dtype=np.intp)
    states.flags.writeable = False
    return states


@dataclass(frozen=True, eq=False)
class SparseBeliefs:
    """K beliefs in compressed rows: row k is ``states[bounds[k]:bounds[k + 1]]`` with
    ``log_p`` there and ``log_floor[k]`` on every other state (see SparseBelief)."""

    size: int
    bounds: IntArray
    states: IntArray
    log_p: FloatArray
    log_floor: FloatArray

    @classmethod
    def of(cls, rows: Sequence[SparseBelief]) -> SparseBeliefs:
        if len(rows) == 1:
            (b,) = rows
            return cls(
                b.size,
                np.array([0, b.states.shape[0]], dtype=np.intp),
                b.states,
                b.log_p,
                np.array([b.log_floor]),
            )
        counts = [int(b.states.shape[0]) for b in rows]
        return cls(
            rows[0].size,
            np.concatenate([[0], np.cumsum(counts)]).astype(np.intp),
            np.concatenate([b.states for b in rows]).astype(np.intp, copy=False),
            np.concatenate([b.log_p for b in rows]),
            np.array([b.log_floor for b in rows], dtype=float),
        )

    @classmethod
    def of_dense_rows(cls, log_beliefs: FloatArray) -> SparseBeliefs:
        """``(K, N)`` dense log beliefs as they are (every state in each row's support)."""
        count, n = log_beliefs.shape
        return cls(
            n,
            np.arange(0, count * n + 1, n, dtype=np.intp),
            np.tile(every_state(n), count),
            log_beliefs.ravel().copy(),
            np.full(count, -math.inf),
        )

    @property
    def count(self) -> int:
        return int(self.bounds.shape[0]) - 1

    @property
    def counts(self) -> IntArray:
        counts: IntArray = self.bounds[1:] - self.bounds[:-1]
        return counts

    def row(self, k: int) -> SparseBelief:
        lo, hi = int(self.bounds[k]), int(self.bounds[k + 1])
        return SparseBelief(
            self.size, self.states[lo:hi], self.log_p[lo:hi], float(self.log_floor[k])
        )

    def take(self, rows: IntArray) -> SparseBeliefs:
        """Rows ``rows``, in that order."""
        if rows.shape[0] == 1:  # one row: slices, no gather
            lo, hi = int(self.bounds[rows[0]]), int(self.bounds[rows[0] + 1])
            return SparseBeliefs(
                self.size,
                np.array([0, hi - lo], dtype=np.intp),
                self.states[lo:hi],
                self.log_p[lo:hi],
                self.log_floor[rows],
            )
        counts = self.counts[rows]
        bounds = np.concatenate([[0], np.cumsum(counts)]).astype(np.intp)
        entries = _slices(self.bounds[rows], counts)
        return SparseBeliefs(
            self.size, bounds, self.states[entries], self.log_p[entries], self.log_floor[rows]
        )

    def dense(self) -> FloatArray:
        """``(K, N)`` log beliefs."""
        if self.states.shape[0] == self.count * self.size:  # every row dense
            values: FloatArray = self.log_p.reshape(self.count, self.size).copy()
            return values
        out = np.repeat(self.log_floor[:, None], self.size, axis=1)
        out[_row_index(self.counts), self.states] = self.log_p
        return out

    @classmethod
    def stack(cls, parts: Sequence[tuple[IntArray, SparseBeliefs]], count: int) -> SparseBeliefs:
        """One batch of ``count`` rows from parts ``(rows, beliefs)`` that cover them."""
        order = np.concatenate([rows for rows, _ in parts])
        joined = SparseBeliefs(
            parts[0][1].size,
            np.concatenate([[0], np.cumsum(np.concatenate([b.counts for _, b in parts]))]).astype(
                np.intp
            ),
            np.concatenate([b.states for _, b in parts]),
            np.concatenate([b.log_p for _, b in parts]),
            np.concatenate([b.log_floor for _, b in parts]),
        )
        where = np.empty(count, dtype=np.intp)
        where[order] = np.arange(order.shape[0])
        return joined.take(where)


def _slices(starts: IntArray, counts: IntArray) -> IntArray:
    """Indices ``starts[k] ... starts[k] + counts[k] - 1`` for every k, concatenated."""
    total = int(counts.sum())
    if total == 0:
        return np.empty(0, dtype=np.intp)
    offsets = np.repeat(starts - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
    index: IntArray = np.arange(total, dtype=np.intp) + offsets
    return index


@dataclass(frozen=True, eq=False)
class SparseOutcome:
    """What the sparse kernel gives for K rows: the rows it stepped (``done``, in
    order) and, for every row, whether it must be stepped dense instead."""

    done: IntArray
    beliefs: SparseBeliefs
    """The rows ``done``."""
    log_evidence: FloatArray
    dense: BoolArray
    """(K,)"""


@dataclass(frozen=True, slots=True)
class FilterModel:
    """The numbers of the filter a sparse step reads (from the robot profile)."""

    kidnap_p: float
    tau_m: float
    gate_m: float
    scale_min: float
    scale_max: float
    far_m: float = 0.0
    """The least cost J between two of the map's shapes outside each other's widened
    length band (:func:`far_cost_m`); 0 claims nothing (the perfect-match bound)."""


FAR_SHAPES = 1000
"""Maps with more distinct shapes do not compute :func:`far_cost_m` (U x U pairs)."""


def far_cost_m(bank: ReferenceBank, scale_min: float, scale_max: float) -> float:
    """The least cost between a shape of ``bank`` (as a segment) and another shape whose
    length lies outside its band widened to twice its width; 0 where none or the bank
    has more than :data:`FAR_SHAPES` shapes."""
    count = int(bank.shapes.shape[0])
    if count > FAR_SHAPES:
        return 0.0
    lo, hi = _widened(scale_min, scale_max)
    segments = Resampled.of(bank.x, bank.y, bank.points)
    costs = resampled_costs(bank, segments, scale_min, scale_max)
    ratio = bank.shape_lengths_m[None, :] / polyline_lengths(bank.x, bank.y)[:, None]
    outside = (ratio < lo) | (ratio > hi)
    return float(costs[outside].min()) if outside.any() else 0.0


def _widened(scale_min: float, scale_max: float) -> tuple[float, float]:
    """The scale band widened to twice its width about 1."""
    return 1.0 - 2.0 * (1.0 - scale_min), 1.0 + 2.0 * (scale_max - 1.0)


def sparse_step(
    tables: SparseTables,
    bank: ReferenceBank,
    model: FilterModel,
    params: SparseParams,
    beliefs: SparseBeliefs,
    codes: IntArray,
    segments: Resampled,
    edge_log_factor: EdgeLogFactor | None = None,
    evidence: StateEvidence | None = None,
) -> SparseOutcome:
    """Predict, measure and correct K beliefs over their supports (module docstring).

    Args:
        beliefs: K rows, each with a non-empty support smaller than the map.
        codes: ``(K,)`` each row's action table (``tables.stay``: no prediction).
        segments: K resampled segments, one per row.
        evidence: more evidence per state (None: the shape's alone).
    """
    count = beliefs.count
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        prior = _predict(tables, model.kidnap_p, beliefs, codes, edge_log_factor)
        wide = prior.counts > params.max_support(beliefs.size)  # (a), before measuring
        if count == 1:  # one trial: no rows to pick
            if wide[0]:
                return SparseOutcome(_NO_ROWS, beliefs.take(_NO_ROWS), np.empty(0), wide)
            beliefs_out, log_z, dense = _correct(
                bank, model, params, beliefs.size, prior, segments, evidence
            )
            if dense[0]:
                return SparseOutcome(_NO_ROWS, beliefs.take(_NO_ROWS), np.empty(0), dense)
            return SparseOutcome(_ONE_ROW, beliefs_out, log_z, dense)
        if wide.all():
            return SparseOutcome(_NO_ROWS, beliefs.take(_NO_ROWS), np.empty(0), wide)
        rows = np.arange(count)
        if wide.any():
            rows = (~wide).nonzero()[0]
            prior, segments = prior.take(rows), segments.take(rows)
            evidence = evidence_on_rows(evidence, rows)
        beliefs_out, log_z, dense = _correct(
            bank, model, params, beliefs.size, prior, segments, evidence
        )
    fine = ~dense
    if not fine.all():
        keep = fine.nonzero()[0]
        beliefs_out, log_z = beliefs_out.take(keep), log_z[keep]
        wide[rows[dense]] = True
        rows = rows[keep]
    return SparseOutcome(rows, beliefs_out, log_z, wide)


def evidence_on_rows(evidence: StateEvidence | None, rows: IntArray) -> StateEvidence | None:
    """``evidence`` for a sub-batch: trial t of it is trial ``rows[t]`` of the batch."""
    if evidence is None:
        return None
    outer = evidence.log_factor

    def on_rows(trial: IntArray, state: IntArray) -> FloatArray:
        return outer(rows[trial], state)

    class_log = None if evidence.class_log is None else evidence.class_log[rows]
    return StateEvidence(on_rows, evidence.else_log[rows], class_log, evidence.class_lengths_m)


def _constant(values: npt.ArrayLike, dtype: type) -> npt.NDArray[Any]:
    out: npt.NDArray[Any] = np.array(values, dtype=dtype)
    out.flags.writeable = False
    return out


_NO_ROWS = _constant([], np.intp)
_ONE_ROW = _constant([0], np.intp)


@dataclass(frozen=True, eq=False)
class _Prior:
    """A sparse prediction: P entries ``(q_row, q)`` grouped by row, in state order."""

    q_row: IntArray | None
    """(P,) each entry's row; None for a batch of one row."""
    q: IntArray
    starts: IntArray
    counts: IntArray
    history: FloatArray
    """(P,) the carried mass ``(1 - eps) T b``, relative to ``exp(peak)``."""
    prior: FloatArray
    """(P,) ``history`` plus the floor's share, relative to ``exp(peak)``."""
    peak: FloatArray
    spread: FloatArray
    """(K,) every other state's prior, relative to ``exp(peak)``."""
    spread_max: FloatArray
    """(K,) the most any other state's exact prior can be, relative to ``exp(peak)``."""

    def take(self, rows: IntArray) -> _Prior:
        """Rows ``rows`` (ascending) of this prediction."""
        counts = self.counts[rows]
        entries = _slices(self.starts[rows], counts)
        starts = np.zeros(rows.shape[0], dtype=np.intp)
        np.add.accumulate(counts[:-1], out=starts[1:])
        q_row = None if rows.shape[0] == 1 else _row_index(counts)
        return _Prior(
            q_row,
            self.q[entries],
            starts,
            counts,
            self.history[entries],
            self.prior[entries],
            self.peak[rows],
            self.spread[rows],
            self.spread_max[rows],
        )


def _row_index(counts: IntArray) -> IntArray:
    """Each entry's row, for rows of ``counts`` entries."""
    index: IntArray = np.repeat(np.arange(counts.shape[0]), counts)
    return index


def _group_starts(sorted_keys: IntArray) -> IntArray:
    """Where each run of equal keys starts."""
    change = np.empty(sorted_keys.shape[0], dtype=bool)
    change[:1] = True
    np.not_equal(sorted_keys[1:], sorted_keys[:-1], out=change[1:])
    starts: IntArray = change.nonzero()[0]
    return starts


class _PerEntry:
    """A row's value at each of its entries: the gather ``values[row_of]``, or for a
    single row the value itself (broadcast: the same numbers, one call fewer)."""

    __slots__ = ("row_of",)

    def __init__(self, row_of: IntArray | None) -> None:
        self.row_of = row_of

    def __call__(self, values: FloatArray) -> FloatArray:
        return values if self.row_of is None else values[self.row_of]


def _predict(
    tables: SparseTables,
    kidnap_p: float,
    beliefs: SparseBeliefs,
    codes: IntArray,
    edge_log_factor: EdgeLogFactor | None,
) -> _Prior:
    n, k = beliefs.size, beliefs.count
    if k == 1:
        return _predict_one(tables, kidnap_p, beliefs, codes, edge_log_factor)
    starts = beliefs.bounds[:-1]
    counts = beliefs.bounds[1:] - starts
    row_of = _row_index(counts) if k > 1 else None
    at = _PerEntry(row_of)
    peak = np.maximum(np.maximum.reduceat(beliefs.log_p, starts), beliefs.log_floor)
    weight = np.exp(beliefs.log_p - at(peak))  # (T,) in (0, 1]
    floor_w = np.exp(beliefs.log_floor - peak)  # (K,)
    floor_total = (n - counts) * floor_w
    mass = np.add.reduceat(weight, starts) + floor_total
    moved = codes != tables.stay
    entry_codes = codes[0] if row_of is None else codes[row_of]
    dst = tables.dst[entry_codes, beliefs.states]  # (T, W)
    prob = tables.prob[entry_codes, beliefs.states]
    flow = prob * weight[:, None]
    if edge_log_factor is not None and moved.any():
        entry_row = np.zeros(dst.shape[0], dtype=np.intp) if row_of is None else row_of
        trial = np.broadcast_to(entry_row[:, None], dst.shape)
        src = np.broadcast_to(beliefs.states[:, None], dst.shape)
        flow *= np.exp(np.where(moved[trial], edge_log_factor(trial, src, dst), 0.0))
    edges = prob.ravel().nonzero()[0]
    key = dst.ravel()[edges] if row_of is None else (dst + (row_of * n)[:, None]).ravel()[edges]
    order = np.argsort(key, kind="stable")  # within a row: by state, then as listed
    key = key[order]
    first = _group_starts(key)
    carried = np.add.reduceat(flow.ravel()[edges][order], first)  # sum_j T(q | j) b(j)
    key = key[first]
    if row_of is None:
        q_row, q = np.zeros(key.shape[0], dtype=np.intp), key
        q_counts = np.array([key.shape[0]], dtype=np.intp)
        q_starts = np.zeros(1, dtype=np.intp)
    else:
        q_row = key // n
        q = key - q_row * n
        q_counts = np.bincount(q_row, minlength=k)
        q_starts = np.zeros(k, dtype=np.intp)
        np.add.accumulate(q_counts[:-1], out=q_starts[1:])
    # Moved rows: (1 - eps) carried + f', f' = ((1 - eps) m_F + eps mass) / N; a row
    # without a prediction keeps its support and its floor as they are. (np.where
    # picks elementwise: one row's formula alone gives the same numbers.)
    keep_share = 1.0 - kidnap_p
    spread_moved = (keep_share * floor_total + kidnap_p * mass) / n
    if row_of is None:
        if moved[0]:
            history = keep_share * carried
            prior = history + spread_moved
            spread = spread_moved
            spread_max = keep_share * floor_w * tables.inflow_max[codes] + kidnap_p * mass / n
        else:
            history = prior = carried
            spread = spread_max = floor_w
    else:
        entry_moved = moved[q_row]
        history = np.where(entry_moved, keep_share * carried, carried)
        prior = np.where(entry_moved, history + spread_moved[q_row], history)
        spread = np.where(moved, spread_moved, floor_w)
        spread_max = np.where(
            moved,
            keep_share * floor_w * tables.inflow_max[codes] + kidnap_p * mass / n,
            floor_w,
        )
    return _Prior(
        q_row if row_of is not None else None,
        q,
        q_starts,
        q_counts,
        history,
        prior,
        peak,
        spread,
        spread_max,
    )


def _predict_one(
    tables: SparseTables,
    kidnap_p: float,
    beliefs: SparseBeliefs,
    codes: IntArray,
    edge_log_factor: EdgeLogFactor | None,
) -> _Prior:
    """:func:`_predict` of one row, bit for bit: its arrays' operations, and the row's
    own numbers (the floor's weight, the mass, the spreads) in float arithmetic, which
    rounds as numpy's does (only +, -, x and /; exp and log stay numpy's)."""
    n, states = beliefs.size, beliefs.states
    peak = np.maximum(np.maximum.reduceat(beliefs.log_p, _ZERO_START), beliefs.log_floor)
    weight = np.exp(beliefs.log_p - peak)  # (T,) in (0, 1]
    floor_w = float(np.exp(beliefs.log_floor - peak)[0])
    floor_total = (n - states.shape[0]) * floor_w
    mass = float(np.add.reduceat(weight, _ZERO_START)[0]) + floor_total
    code = int(codes[0])
    dst, prob = tables.dst[code, states], tables.prob[code, states]  # (T, W)
    flow = prob * weight[:, None]
    moved = code != tables.stay
    if edge_log_factor is not None and moved:
        trial = np.zeros(dst.shape, dtype=np.intp)
        flow *= np.exp(edge_log_factor(trial, np.broadcast_to(states[:, None], dst.shape), dst))
    edges = prob.ravel().nonzero()[0]
    key = dst.ravel()[edges]
    order = np.argsort(key, kind="stable")  # by state, then as listed
    key = key[order]
    first = _group_starts(key)
    carried = np.add.reduceat(flow.ravel()[edges][order], first)  # sum_j T(q | j) b(j)
    q = key[first]
    keep_share = 1.0 - kidnap_p
    if moved:
        spread = (keep_share * floor_total + kidnap_p * mass) / n
        history = keep_share * carried
        prior = history + spread
        inflow = float(tables.inflow_max[code])
        spread_max = keep_share * floor_w * inflow + kidnap_p * mass / n
    else:
        history = prior = carried
        spread = spread_max = floor_w
    counts = np.array([q.shape[0]], dtype=np.intp)
    return _Prior(
        None,
        q,
        _ZERO_START,
        counts,
        history,
        prior,
        peak,
        np.array([spread]),
        np.array([spread_max]),
    )


_ZERO_START = _constant([0], np.intp)


PROBES = 5
"""Shapes measured across the length band to estimate its paths' likelihood."""
DISTINCT_PAIRS = 64
"""Above this many pairs, each distinct (segment, shape) pair is measured once (a wide
support on a grid repeats a few hundred shapes)."""


def _costs(
    bank: ReferenceBank,
    model: FilterModel,
    segments: Resampled,
    rows: IntArray,
    shapes: IntArray,
) -> FloatArray:
    """J of each (segment row, shape) pair; a pair's J does not depend on the others, so
    measuring repeated pairs once gives the same numbers."""
    energy = segment_energies(segments)
    if rows.shape[0] <= DISTINCT_PAIRS:
        return pair_costs(bank, segments, energy, rows, shapes, model.scale_min, model.scale_max)
    width = bank.shapes.shape[0]
    distinct, where = np.unique(rows * width + shapes, return_inverse=True)
    costs = pair_costs(
        bank,
        segments,
        energy,
        distinct // width,
        distinct % width,
        model.scale_min,
        model.scale_max,
    )
    out: FloatArray = costs[where]
    return out


def _off_support_log(
    first: IntArray,
    end: IntArray,
    n: int,
    band_lik: FloatArray,
    floor_lik: float,
) -> FloatArray:
    """Log of the summed likelihood of ``n`` paths of which ``end - first`` are in the
    length band (at the band's likelihood) and the rest at the floor's."""
    n_band = end - first
    # An empty band or rest adds nothing: log 0 (sparse_step's errstate lets it pass).
    out: FloatArray = np.logaddexp(np.log(n_band) + band_lik, np.log(n - n_band) + floor_lik)
    return out


def _off_support_by_class(
    evidence: StateEvidence,
    model: FilterModel,
    seg_length: FloatArray,
    band_lik: FloatArray,
    floor_lik: float,
) -> FloatArray:
    """:func:`_off_support_log` class by class, each class's share weighed by its factor."""
    assert evidence.class_log is not None
    terms = []
    for c, lengths in enumerate(evidence.class_lengths_m):
        if not lengths.shape[0]:
            continue
        first = np.searchsorted(lengths, model.scale_min * seg_length, side="left")
        end = np.searchsorted(lengths, model.scale_max * seg_length, side="right")
        share = _off_support_log(first, end, lengths.shape[0], band_lik, floor_lik)
        terms.append(evidence.class_log[:, c] + share)
    out: FloatArray = np.logaddexp.reduce(np.stack(terms), axis=0)
    return out


def _probe_shapes(bank: ReferenceBank, first: IntArray, end: IntArray) -> IntArray:
    """``(K, PROBES)`` shapes of paths evenly spaced through each row's slice
    ``[first, end)`` of the paths in order of length (a sample of the band, each
    shape as often as paths have it); anything, when the slice is empty."""
    span = (end - first - 1)[:, None] * _PROBE_FRACTIONS
    at = first[:, None] + np.rint(span).astype(np.intp)
    np.minimum(np.maximum(at, 0, out=at), bank.by_length.shape[0] - 1, out=at)
    shapes: IntArray = bank.shape_of[bank.by_length[at]]
    return shapes


_PROBE_FRACTIONS = np.linspace(0.0, 1.0, PROBES)


@lru_cache(maxsize=1024)
def _probes_of_band(bank: ReferenceBank, first: int, end: int) -> IntArray:
    """:func:`_probe_shapes` of one row, read-only (a map's bands repeat: its paths
    come in few lengths)."""
    shapes: IntArray = _probe_shapes(bank, np.array([first]), np.array([end]))[0]
    shapes.flags.writeable = False
    return shapes


_ZEROS = _constant(np.zeros(DISTINCT_PAIRS, dtype=np.intp), np.intp)


def _correct(
    bank: ReferenceBank,
    model: FilterModel,
    params: SparseParams,
    n: int,
    pred: _Prior,
    segments: Resampled,
    evidence: StateEvidence | None = None,
) -> tuple[SparseBeliefs, FloatArray, BoolArray]:
    q, starts, counts = pred.q, pred.starts, pred.counts
    k = counts.shape[0]
    at = _PerEntry(pred.q_row)
    rows = np.zeros(q.shape[0], dtype=np.intp) if pred.q_row is None else pred.q_row
    # -- measure the support, and probes of the length band ---------------------------
    seg_length = polyline_lengths(segments.x, segments.y)
    lengths = bank.sorted_lengths_m
    first = np.searchsorted(lengths, model.scale_min * seg_length, side="left")
    end = np.searchsorted(lengths, model.scale_max * seg_length, side="right")
    shape = bank.shape_of[q]
    if k == 1:  # one segment: every pair's row is 0, and its probes are the band's
        pair_shapes = np.concatenate([shape, _probes_of_band(bank, int(first[0]), int(end[0]))])
        pair_rows = _ZEROS[: pair_shapes.shape[0]]
        if pair_shapes.shape[0] > _ZEROS.shape[0]:
            pair_rows = np.zeros(pair_shapes.shape[0], dtype=np.intp)
    else:
        pair_shapes = np.concatenate([shape, _probe_shapes(bank, first, end).ravel()])
        pair_rows = np.concatenate([rows, np.repeat(np.arange(k), PROBES)])
    costs_all = _costs(bank, model, segments, pair_rows, pair_shapes)
    if not np.logical_and.reduce(segments.finite):
        costs_all[~segments.finite[pair_rows]] = math.inf
    floor_lik = -model.gate_m / model.tau_m
    log_lik_all = np.logaddexp(costs_all * (-1.0 / model.tau_m), floor_lik)
    costs, log_lik = costs_all[: q.shape[0]], log_lik_all[: q.shape[0]]
    if evidence is not None:  # e.g. the stripes read: exact on the support, bounded off it
        log_lik = log_lik + evidence.log_factor(rows, q)
    # The band's mean likelihood, from the probes (log of the mean of their L).
    band_lik = np.logaddexp.reduce(log_lik_all[q.shape[0] :].reshape(k, PROBES), axis=1)
    band_lik -= math.log(PROBES)
    # -- the paths off the support: those in the length band at the band's likelihood,
    # the rest at the floor's
    # (The support's own paths in the band are counted too: |S'| more paths at the
    # floor's prior, a few times eps / N each; it errs towards a heavier floor.)
    peak = pred.peak
    log_else = (np.log(pred.spread) + peak) + _off_support_log(first, end, n, band_lik, floor_lik)
    if evidence is not None and evidence.class_log is not None:
        log_else = (np.log(pred.spread) + peak) + _off_support_by_class(
            evidence, model, seg_length, band_lik, floor_lik
        )
    elif evidence is not None:
        log_else = log_else + evidence.else_log
    joint = (np.log(pred.prior) + at(peak)) + log_lik
    # -- correct ---------------------------------------------------------------------
    top = np.maximum.reduceat(joint, starts)
    shift = np.maximum(top, log_else)
    total = np.add.reduceat(np.exp(joint - at(shift)), starts) + np.exp(log_else - shift)
    log_z = shift + np.log(total)
    log_post = joint - at(log_z)
    else_mass = np.exp(log_else - log_z)
    # -- the criterion (module docstring, a-d) ---------------------------------------
    perfect = np.log(pred.spread_max) + peak + math.log1p(math.exp(floor_lik))
    if evidence is not None:
        perfect = perfect + evidence.else_log
    best_cost = np.minimum.reduceat(costs, starts)
    near = perfect >= math.log(params.kidnap_ratio) + top
    if near.any():
        rows_near = near.nonzero()[0]
        best_else = _best_elsewhere(bank, model, segments, rows_near, seg_length, best_cost)
        bound = np.log(pred.spread_max[rows_near]) + peak[rows_near] + best_else
        if evidence is not None:
            bound = bound + evidence.else_log[rows_near]
        near[rows_near] = bound >= math.log(params.kidnap_ratio) + top[rows_near]
    dense = (
        (else_mass > params.floor_mass) | near | (best_cost > model.gate_m) | ~np.isfinite(log_z)
    )
    # -- prune: history mass at most prune_mass / |S'| per state; the top one stays --
    log_history = (np.log(pred.history) + at(peak)) + log_lik - at(log_z)
    limit = math.log(params.prune_mass) - np.log(counts)
    keep = (log_history > at(limit)) | (log_post > math.log(params.prune_mass)) | (joint == at(top))
    if keep.all():  # nothing pruned (the usual case): the same numbers, fewer calls
        log_floor = np.log(else_mass + 0.0) - np.log(n - counts)
        bounds = np.zeros(k + 1, dtype=np.intp)
        np.add.accumulate(counts, out=bounds[1:])
        return SparseBeliefs(n, bounds, q, log_post, log_floor), log_z, dense
    gone = ~keep
    pruned = np.bincount(rows[gone], weights=np.exp(log_post[gone]), minlength=k)
    kept = np.bincount(rows[keep], minlength=k)
    log_floor = np.log(else_mass + pruned) - np.log(n - kept)
    bounds = np.zeros(k + 1, dtype=np.intp)
    np.add.accumulate(kept, out=bounds[1:])
    return SparseBeliefs(n, bounds, q[keep], log_post[keep], log_floor), log_z, dense


def _best_elsewhere(
    bank: ReferenceBank,
    model: FilterModel,
    segments: Resampled,
    rows: IntArray,
    seg_length: FloatArray,
    best_cost: FloatArray,
) -> FloatArray:
    """``(R,)`` the most log likelihood a path off the support can have, for ``rows``
    (criterion c): the best shape in the widened band, measured, or ``J_far - J_top``
    beyond it."""
    lo, hi = _widened(model.scale_min, model.scale_max)
    by_length = _shapes_by_length(bank)
    lengths = bank.shape_lengths_m[by_length]
    first = np.searchsorted(lengths, lo * seg_length[rows], side="left")
    end = np.searchsorted(lengths, hi * seg_length[rows], side="right")
    counts = end - first
    beyond = np.maximum(model.far_m - best_cost[rows], 0.0)
    least = beyond.copy()
    if counts.any():
        shapes = by_length[_slices(first, counts)]
        pair_rows = np.repeat(rows, counts)
        costs = _costs(bank, model, segments, pair_rows, shapes)
        if not segments.finite.all():
            costs[~segments.finite[pair_rows]] = math.inf
        filled = counts > 0
        starts = np.zeros(rows.shape[0], dtype=np.intp)
        np.add.accumulate(counts[:-1], out=starts[1:])
        least[filled] = np.minimum(beyond[filled], np.minimum.reduceat(costs, starts[filled]))
    out: FloatArray = np.logaddexp(least * (-1.0 / model.tau_m), -model.gate_m / model.tau_m)
    return out


@lru_cache(maxsize=8)
def _shapes_by_length(bank: ReferenceBank) -> IntArray:
    """The bank's distinct shapes in order of length (read-only)."""
    order = np.argsort(bank.shape_lengths_m, kind="stable").astype(np.intp)
    order.flags.writeable = False
    return order


def sparse_entropy_fractions(beliefs: SparseBeliefs) -> FloatArray:
    """Entropy over ``log N`` of each row: the support's terms and the floor's (rows
    with a support of finite log probabilities, as sparse steps leave them)."""
    n = beliefs.size
    if n < 2:
        return np.zeros(beliefs.count)
    support = _row_sums(np.exp(beliefs.log_p) * beliefs.log_p, beliefs)
    log_floor = beliefs.log_floor
    with np.errstate(invalid="ignore"):
        floor = (n - beliefs.counts) * np.exp(log_floor) * log_floor
    entropy = support + np.where(np.isfinite(log_floor), floor, 0.0)
    fractions: FloatArray = np.maximum(0.0, entropy * (-1.0 / math.log(n)))
    return fractions


def _row_sums(values: FloatArray, beliefs: SparseBeliefs) -> FloatArray:
    """Per row, the sum of ``values`` over its entries (0 for an empty row)."""
    counts = beliefs.counts
    if counts.all():
        sums: FloatArray = np.add.reduceat(values, beliefs.bounds[:-1])
        return sums
    sums = np.zeros(beliefs.count)
    filled = counts > 0
    if values.shape[0]:
        sums[filled] = np.add.reduceat(values, beliefs.bounds[:-1][filled])
    return sums


def settle(
    posterior: FloatArray,
    prior: FloatArray | None,
    kidnap_log: float,
    max_support: int,
    params: SparseParams,
) -> SparseBelief:
    """A dense step's ``(N,)`` posterior as a support and floor, or dense as it is.

    Args:
        prior: the step's ``(N,)`` log prior, None when it did not predict (then the
            whole posterior is history).
        kidnap_log: ``log(eps mass / N)``, the kidnap share of every state's prior.
    Returns:
        The states with posterior above ``prune_mass``, and the fewest others holding
        all but at most ``settle_mass`` of the history mass (the posterior less its
        kidnap share), with the rest as the floor; the dense posterior itself when that
        is more than ``max_support`` states.
    """
    n = posterior.shape[0]
    if max_support <= 0 or max_support >= n:
        return SparseBelief.of_dense(posterior)
    p = np.exp(posterior)
    must = p > params.prune_mass  # never folded: a kidnapped robot found shows here
    room = max_support - int(np.count_nonzero(must))
    if room < 0:
        return SparseBelief.of_dense(posterior)
    if prior is None:
        history = p.copy()
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            history = p * -np.expm1(np.minimum(kidnap_log - prior, 0.0))
        history[~np.isfinite(history)] = 0.0
    history[must] = 0.0
    # The `room` heaviest others (a partition, not a sort of all N): if what lies
    # beyond them is over budget, no support small enough exists.
    heavy = np.argpartition(history, n - room)[n - room :] if room else history[:0].astype(int)
    outside = float(np.add.reduce(history)) - float(np.add.reduce(history[heavy]))
    if outside > params.settle_mass:
        return SparseBelief.of_dense(posterior)
    order = heavy[np.argsort(history[heavy], kind="stable")]  # lightest first
    light = np.add.accumulate(history[order]) + outside <= params.settle_mass
    kept = np.union1d(must.nonzero()[0], order[int(np.count_nonzero(light)) :])
    if kept.shape[0] == 0:
        return SparseBelief.of_dense(posterior)
    rest = max(0.0, 1.0 - float(np.add.reduce(p[kept])))
    log_floor = math.log(rest / (n - kept.shape[0])) if rest > 0.0 else -math.inf
    return SparseBelief(n, kept.astype(np.intp), posterior[kept], log_floor)


# -- reading sparse beliefs ----------------------------------------------------------


def log_totals(beliefs: SparseBeliefs) -> FloatArray:
    """``(K,)`` log of each row's total probability (support and floor; 0 when normalised)."""
    counts = beliefs.counts
    with np.errstate(divide="ignore"):
        floor = beliefs.log_floor + np.log(beliefs.size - counts)
    peak = np.full(beliefs.count, -math.inf)
    filled = counts > 0
    starts = beliefs.bounds[:-1][filled]
    if beliefs.log_p.shape[0]:
        peak[filled] = np.maximum.reduceat(beliefs.log_p, starts)
    peak = np.maximum(peak, floor)
    row_of = np.repeat(np.arange(beliefs.count), counts)
    support = _row_sums(np.exp(beliefs.log_p - peak[row_of]), beliefs)
    with np.errstate(invalid="ignore"):
        totals: FloatArray = peak + np.log(support + np.exp(floor - peak))
    return totals


@dataclass(frozen=True, eq=False)
class CrossroadMass:
    """The probability of each crossroad that a row's support arrives at:
    ``sum_{q in S, q arrives at c} p(q) + (paths arriving at c off S) p_floor``.
    Crossroads no support state arrives at hold ``arrivals(c) p_floor`` each."""

    row: IntArray
    crossroad: IntArray
    p: FloatArray
    bounds: IntArray
    """(K + 1,) each row's slice of the three arrays (crossroads ascending)."""


def crossroad_mass(
    beliefs: SparseBeliefs, destination: IntArray, arrivals: IntArray, log_total: FloatArray
) -> CrossroadMass:
    """Per row, the support's crossroads and their probabilities (normalised by
    ``log_total``, from :func:`log_totals`)."""
    k, c = beliefs.count, int(arrivals.shape[0])
    row_of = np.repeat(np.arange(k), beliefs.counts)
    p = np.exp(beliefs.log_p - log_total[row_of])
    key = row_of * c + destination[beliefs.states]
    order = np.argsort(key, kind="stable")  # within a crossroad: state order, as dense
    key = key[order]
    first = np.flatnonzero(np.concatenate([[True], key[1:] != key[:-1]])) if key.size else key
    group = key[first]
    rows = group // c
    crossroad = group - rows * c
    inside = np.diff(np.append(first, key.shape[0]))
    floor_p = np.exp(beliefs.log_floor - log_total)
    mass = np.add.reduceat(p[order], first) if key.size else np.empty(0)
    mass = mass + (arrivals[crossroad] - inside) * floor_p[rows]
    bounds = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=k))]).astype(np.intp)
    return CrossroadMass(rows, crossroad, mass, bounds)


def first_absent(states: IntArray, k: int, size: int) -> IntArray:
    """The ``k`` smallest of ``0 .. size - 1`` not in ``states`` (ascending, distinct;
    fewer when fewer are absent)."""
    candidates = np.arange(min(k + states.shape[0], size), dtype=np.intp)
    at = np.minimum(np.searchsorted(states, candidates), max(states.shape[0] - 1, 0))
    present = states[at] == candidates if states.shape[0] else np.zeros(candidates.shape, bool)
    absent: IntArray = candidates[~present][:k]
    return absent


def top_entries(values: FloatArray, ids: IntArray, k: int) -> IntArray:
    """Positions of the ``k`` largest ``values``, largest first, ties by ``ids``."""
    return np.lexsort((ids, -values))[:k]

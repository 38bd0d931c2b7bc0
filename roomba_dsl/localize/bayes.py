"""The discrete Bayes filter over directed paths (paper eq. 7-9), in log space.

State: the directed path the robot has just driven (it stands at that path's arrival
crossroad). A step of the filter, at each crossroad reached::

    predict   p(x_k | u_k) = (1 - eps) sum_j p(x_k | x_j, u_k) b(x_j) + eps / N     (7)
    correct   b(x_k) = eta L(z_k | x_k) p(x_k | u_k)                                 (8, 9)

``p(x_k | x_j, u)`` is the map's transition model, :meth:`Map.exits`: the reliability of
the real turn given the commanded action, over the branches that exist. It is stored
per action in *reverse* form, as the paper's Table 2 does it: for each directed path,
the directed paths one can arrive on before departing on it, with their probabilities
(at most one per branch, so an ``(N, W)`` table with W <= 4; a 100x100 grid's 40,000
states need 160,000 numbers per action, not a 40,000 x 40,000 matrix).

Turn evidence: where the odometry measured the rotation ``r`` made at the crossroad
(:mod:`roomba_dsl.localize.turns`), the transition model is weighted by it,
``p(x_k | x_j, u, r) ~ p(x_k | x_j, u) p(r | x_j -> x_k)``, renormalised over ``x_k``
for each ``x_j`` (:func:`with_turn_evidence`): the rotation says which turn was made
from wherever the robot was, not where it was, so a mis-turn is seen at the crossroad
where it happens. Without a rotation (the first segment, a gap) the model is as is.

Tape marks: where the robot read a stripe count ``k`` before the crossroad
(``Segment.stripes``), the correction is also weighted by ``p(k | the mark state s
arrives with)`` (:mod:`roomba_dsl.localize.marks`, ``Map.arrival_mark``). No reading
(None), or a map without marks, leaves the correction as it was, bit for bit.

``eps`` (the profile's ``kidnap_p``, 2 %) is the probability of being somewhere
unexpected: a robot picked up and put down elsewhere, or a crossroad missed. It keeps
every state's prior above ``eps / N``, so a kidnapped robot is found again within a few
crossroads, at a small cost in confidence (in simulation, recovery within two steps
rose from 84 % to 99-100 %).

Numerical safety: beliefs are natural logs, normalised at every step with a
max-shifted log-sum-exp, so thousands of steps neither underflow nor overflow. The
likelihood is floored (see :mod:`roomba_dsl.localize.shape`), so even when every path
matches badly ("all likelihoods tiny") the correction is finite: it then changes the
belief by at most ``(J_gate - J_min) / tau`` in log terms, and the step is reported as
``unmatched``. A belief without any finite state (only possible with ``eps = 0`` and a
prior the topology contradicts, or non-finite input) is reset to uniform and reported
as ``reset``. The robot is reported ``lost`` when the belief's entropy exceeds the
profile's ``lost_entropy_fraction`` of ``log N`` (the belief is too flat to act on).

The core is pure functions over numpy arrays (:func:`predict`, :func:`correct`,
:func:`normalize`); :class:`Localizer` holds what is built once per map (state order,
reverse transitions, the reference bank) and wraps them.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from types import MappingProxyType
from typing import Any

import numpy as np
import numpy.typing as npt

from roomba_dsl.localize.marks import stripe_log_likelihood
from roomba_dsl.localize.profile import LocalizationParams, MarkParams, RobotProfile
from roomba_dsl.localize.shape import (
    ReferenceBank,
    Resampled,
    log_likelihoods,
    resampled_costs,
)
from roomba_dsl.localize.sparse import (
    EdgeLogFactor,
    FilterModel,
    SparseBelief,
    SparseBeliefs,
    SparseOutcome,
    SparseParams,
    SparseTables,
    StateEvidence,
    crossroad_mass,
    evidence_on_rows,
    far_cost_m,
    first_absent,
    log_totals,
    settle,
    sparse_entropy_fractions,
    sparse_step,
    top_entries,
)
from roomba_dsl.localize.turns import RotationLikelihood, TurnGeometry
from roomba_dsl.map.model import Action, Branch, Map

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]


@dataclass(frozen=True, eq=False)
class Transitions:
    """Reverse transitions of one action: for each state, where it can be entered from.

    ``p(dst = q | src = src[q, w], action) = prob[q, w]``; padding has ``prob == 0``.
    """

    src: IntArray
    prob: FloatArray


ACTIONS: tuple[Action, ...] = tuple(Action)
"""The order of the stacked transition tables (``Localizer._src``, ``_prob``)."""
_ACTION_CODE = {action: a for a, action in enumerate(ACTIONS)}


def build_transitions(the_map: Map, names: tuple[str, ...]) -> Mapping[Action, Transitions]:
    """The reverse transition table of every action, from :meth:`Map.exits`.

    All actions share one width W (padding has ``prob == 0``), so the tables stack
    into one ``(A, N, W)`` array for trials that commanded different actions.
    """
    src, prob = _transition_tables(the_map, names)
    return MappingProxyType(
        {action: Transitions(src[a], prob[a]) for a, action in enumerate(ACTIONS)}
    )


def transition_arrays(the_map: Map, names: tuple[str, ...]) -> tuple[IntArray, FloatArray]:
    """The reverse tables of every action stacked: ``(A, N, W)`` sources and
    probabilities, in :data:`ACTIONS` order (what :func:`build_transitions` splits)."""
    return _transition_tables(the_map, names)


ExitRows = list[tuple[IntArray, IntArray, FloatArray]]
"""Per action (in :data:`ACTIONS` order) every possible step of the map: destination,
source and probability, by source and then by the exit's place in ``Map.exits``."""


def exit_rows(the_map: Map, names: tuple[str, ...]) -> ExitRows:
    """Every action's steps (:data:`ExitRows`) between the states ``names``: what the
    reverse tables are made of, and the forward ones (``SparseTables.from_exits``)
    without the reverse ones in between."""
    return _exit_rows(the_map, names)


def _transition_tables(the_map: Map, names: tuple[str, ...]) -> tuple[IntArray, FloatArray]:
    """``(A, N, W)`` source indices and probabilities of every action's reverse table.
    Within a state's row the sources are in state order (what summing them relies on
    to give the same numbers as a row built path by path)."""
    n = len(names)
    rows = _exit_rows(the_map, names)
    width = 1
    for dst, _, _ in rows:
        if dst.size:
            width = max(width, int(np.bincount(dst, minlength=n).max()))
    src_all = np.zeros((len(ACTIONS), n, width), dtype=np.intp)
    prob_all = np.zeros((len(ACTIONS), n, width))
    for a, (dst, src, p) in enumerate(rows):
        order = np.lexsort((src, dst))
        dst, src, p = dst[order], src[order], p[order]
        first = np.searchsorted(dst, dst, side="left")
        slot = np.arange(dst.shape[0]) - first
        src_all[a, dst, slot] = src
        prob_all[a, dst, slot] = p
    return src_all, prob_all


def _exit_rows(the_map: Map, names: tuple[str, ...]) -> ExitRows:
    """Every action's steps between the states ``names`` (:data:`ExitRows`).

    ``Map.exits(arrive_on, action)`` is the same, turn for turn, at arrivals of one
    :class:`~roomba_dsl.map.model.ExitShape` (:meth:`Map.exit_shape`: the crossroad's
    reliability and the turns of its branches); with the branch arrived by, the
    branches its exits leave by are the same too. So the map is asked once per kind of (exit
    shape, arrival branch) and the answer is carried to every arrival of that kind by
    branch: a 100x100 grid asks 4 x a few dozen questions, not 160,000.
    """
    n = len(names)
    index = {name: i for i, name in enumerate(names)}
    crossroad_ids = {name: c for c, name in enumerate(the_map.crossroads)}
    # Departing path index by (crossroad, branch), -1 where the branch has no path.
    departing = np.full((len(crossroad_ids), 4), -1, dtype=np.intp)
    for name, c in crossroad_ids.items():
        for dp in the_map.departing(name):
            departing[c, dp.departs.branch.index] = index[dp.name]
    kinds: dict[tuple[str | None, tuple[Branch, ...], Branch], int] = {}
    representative: list[str] = []
    kind_of = np.empty(n, dtype=np.intp)
    at = np.empty(n, dtype=np.intp)
    overrides = the_map.reliability_overrides
    # The exit shape is the crossroad's reliability and the turns its branches give
    # from the branch arrived by: the same for one (table, branches, arrival branch),
    # which is cheaper to key on than the shape itself (a table per crossroad that
    # overrides one, so alike overrides are asked apart: the same answers).
    branches = {name: the_map.branches(name) for name in crossroad_ids}
    for i, name in enumerate(names):
        dp = the_map.directed_paths[name]
        crossroad = dp.arrives.crossroad
        owner = crossroad if crossroad in overrides else None
        key = (owner, branches[crossroad], dp.arrives.branch)
        kind = kinds.get(key)
        if kind is None:
            kind = kinds[key] = len(representative)
            representative.append(name)
        kind_of[i] = kind
        at[i] = crossroad_ids[crossroad]
    rows: ExitRows = []
    for action in ACTIONS:
        # Per kind: the branches its exits leave by and their probabilities.
        exit_branch = np.full((len(representative), 4), -1, dtype=np.intp)
        exit_p = np.zeros((len(representative), 4))
        for kind, name in enumerate(representative):
            for w, ex in enumerate(the_map.exits(name, action)):
                exit_branch[kind, w] = ex.depart_on.departs.branch.index
                exit_p[kind, w] = ex.p
        branch = exit_branch[kind_of]  # (N, 4)
        p = exit_p[kind_of]
        dst = np.where(branch >= 0, departing[at[:, None], np.maximum(branch, 0)], -1)
        keep = (p > 0.0) & (dst >= 0)
        src = np.broadcast_to(np.arange(n)[:, None], branch.shape)
        rows.append((dst[keep], src[keep], p[keep]))
    return rows


# -- pure functions over log beliefs -------------------------------------------------
#
# Each works on a (K, N) matrix of log beliefs, one trial per row, and every operation
# runs along a row: row k is bit for bit what the same belief gives alone. The (N,)
# forms are these with K = 1, so a single trial and a Monte Carlo trial cannot drift
# apart.


def logsumexp(log_values: FloatArray) -> float:
    """``log(sum(exp(v)))`` without overflow; ``-inf`` when every value is ``-inf``."""
    return float(normalize_rows(np.asarray(log_values, dtype=float)[None])[1][0])


def normalize(log_values: FloatArray) -> tuple[FloatArray, float]:
    """Shift log weights to sum to one; returns them and the log of their old sum.

    The peak is subtracted first, so large log values keep their precision. A vector
    without a finite entry comes back unchanged with a non-finite total; the caller
    decides (see :func:`correct`).
    """
    shifted, totals = normalize_rows(np.asarray(log_values, dtype=float)[None])
    return shifted[0], float(totals[0])


def normalize_rows(log_values: FloatArray) -> tuple[FloatArray, FloatArray]:
    """:func:`normalize` of each row of ``(K, N)``; returns ``(K, N)`` and ``(K,)`` totals."""
    peak = np.maximum.reduce(log_values, axis=1)
    finite = np.isfinite(peak)
    if not np.logical_and.reduce(finite):  # such rows come back as they are, their total the peak
        shifted = log_values.copy()
        totals = peak.copy()
        if finite.any():
            rows, row_totals = normalize_rows(log_values[finite])
            shifted[finite] = rows
            totals[finite] = row_totals
        return shifted, totals
    shifted = log_values - peak[:, None]
    rest = np.log(np.add.reduce(np.exp(shifted), axis=1))
    shifted -= rest[:, None]
    return shifted, peak + rest


def uniform(n: int) -> FloatArray:
    """The uniform log belief over ``n`` states."""
    return np.full(n, -math.log(n))


def predict(log_belief: FloatArray, transitions: Transitions, kidnap_p: float) -> FloatArray:
    """Eq. 7 with the kidnap mixture: the prior after the commanded action.

    Args:
        log_belief: log belief over states (the path just driven).
        transitions: the commanded action's reverse transitions.
        kidnap_p: probability mass spread uniformly over all states.
    Returns:
        The log prior over the path about to be driven, normalised when the belief
        is (every state's exits sum to one, so mass is kept). A state no path leads to
        under this action gets ``-inf`` when ``kidnap_p`` is 0. A belief without a
        finite entry gives the uniform prior.
    """
    rows = np.asarray(log_belief, dtype=float)[None]
    prior: FloatArray = predict_rows(rows, transitions.src[None], transitions.prob[None], kidnap_p)[
        0
    ]
    return prior


def predict_rows(
    log_beliefs: FloatArray,
    src: IntArray,
    prob: FloatArray,
    kidnap_p: float,
    log_factor: FloatArray | None = None,
) -> FloatArray:
    """:func:`predict` of each row of ``(K, N)``, each with its own action's table.

    Args:
        src, prob: ``(K, N, W)`` reverse transitions per row, or ``(1, N, W)`` for one
            table shared by every row.
        log_factor: ``(K, N, W)`` a log-likelihood per transition (turn evidence),
            multiplied into the carried mass (not the kidnap mass); None: none.
    """
    count, n = log_beliefs.shape
    peak = np.maximum.reduce(log_beliefs, axis=1)
    usable = np.isfinite(peak)
    if not np.logical_and.reduce(
        usable
    ):  # no usable belief: start over (the caller sees `reset` later)
        restart: FloatArray = np.tile(uniform(n), (count, 1))
        if usable.any():
            keep = np.flatnonzero(usable)
            rows_src = src if src.shape[0] == 1 else src[keep]
            rows_prob = prob if prob.shape[0] == 1 else prob[keep]
            rows_factor = None if log_factor is None else log_factor[keep]
            restart[keep] = predict_rows(
                log_beliefs[keep], rows_src, rows_prob, kidnap_p, rows_factor
            )
        return restart
    weights = np.exp(log_beliefs - peak[:, None])  # in (0, 1]; below e^-745 of the peak: 0
    # weights[k, src[k, q, w]], one flat gather (row k's states start at k n).
    flat = src if count == 1 else src + (np.arange(count) * n)[:, None, None]
    gathered = weights.take(flat)  # (K, N, W)
    gathered *= prob
    if log_factor is not None:
        gathered *= np.exp(log_factor)
    mass: FloatArray = np.add.reduce(gathered, axis=2)
    prior: FloatArray
    if kidnap_p > 0.0:
        mass *= 1.0 - kidnap_p
        mass += (kidnap_p * np.add.reduce(weights, axis=1) / n)[:, None]
        prior = np.log(mass)
    else:
        prior = np.full(mass.shape, -math.inf)
        np.log(mass, out=prior, where=mass > 0.0)
    prior += peak[:, None]
    return prior


def with_turn_evidence(
    src: IntArray,
    prob: FloatArray,
    rotations_rad: FloatArray,
    geometry: TurnGeometry,
    likelihood: RotationLikelihood,
) -> FloatArray:
    """``(K, N, W)`` reverse transition probabilities given each row's measured rotation.

    Each edge ``src[k, q, w] -> q`` is weighted by ``p(rotations_rad[k] | nominal turn of
    the edge)``, then every source's outgoing weights are renormalised to sum to one
    (mass is kept; the rotation is evidence about the turn, not about the source).

    Args:
        src, prob: ``(K, N, W)`` or ``(1, N, W)`` reverse transitions (padding: prob 0).
        rotations_rad: ``(K,)`` measured rotations, all finite.
    """
    count, n = rotations_rad.shape[0], src.shape[1]
    src = np.broadcast_to(src, (count, *src.shape[1:]))
    nominal = geometry.nominal_rad(src, np.arange(n)[None, :, None])
    weighted = prob * np.exp(likelihood.log_likelihood(rotations_rad[:, None, None], nominal))
    return _per_source(src, weighted)


@dataclass(frozen=True, eq=False)
class NominalTable:
    """Every transition's nominal rotation as an index into its distinct values (a grid
    has four: its turns are right angles), so that a measured rotation's likelihood is
    computed once per value, not once per transition (an elementwise function of the
    same numbers: the same results)."""

    values: FloatArray
    """(U,) the distinct nominal rotations."""
    index: npt.NDArray[np.integer[Any]]
    """(A, N, W) which of them each entry of the reverse tables turns by."""

    @classmethod
    def build(cls, src: IntArray, geometry: TurnGeometry) -> NominalTable:
        """From the stacked ``(A, N, W)`` reverse tables (padding turns by something too:
        its probability, 0, keeps it out)."""
        nominal = geometry.nominal_rad(src, np.arange(src.shape[1])[None, :, None])
        values, inverse = np.unique(nominal, return_inverse=True)
        index: IntArray = np.asarray(inverse, dtype=np.intp).reshape(nominal.shape)
        if values.shape[0] <= 1 << 16:  # a small index: a grid's is an eighth the size
            small: npt.NDArray[np.integer[Any]] = index.astype(
                np.uint8 if values.shape[0] <= 1 << 8 else np.uint16
            )
            return cls(values, small)
        return cls(values, index)


def turn_weighted(
    src: IntArray,
    prob: FloatArray,
    index: npt.NDArray[np.integer[Any]],
    table: NominalTable,
    rotations_rad: FloatArray,
    likelihood: RotationLikelihood,
) -> FloatArray:
    """:func:`with_turn_evidence`, bit for bit, with the nominal rotations taken from
    ``table`` (``index``: ``(K, N, W)`` or ``(1, N, W)``, the rows' actions' entries)."""
    count, values = rotations_rad.shape[0], table.values.shape[0]
    fit = np.exp(likelihood.log_likelihood(rotations_rad[:, None], table.values[None, :]))
    at = index + (np.arange(count) * values)[:, None, None]
    weighted = prob * fit.take(at)
    return _per_source(np.broadcast_to(src, (count, *src.shape[1:])), weighted)


def _per_source(src: IntArray, weighted: FloatArray) -> FloatArray:
    """``(K, N, W)`` transition weights renormalised so every source's sum to one."""
    count, n = src.shape[0], src.shape[1]
    flat = src + (np.arange(count) * n)[:, None, None]
    total = np.bincount(flat.ravel(), weights=weighted.ravel(), minlength=count * n)
    out: FloatArray = weighted / np.where(total > 0.0, total, 1.0)[flat]
    return out


def correct(log_prior: FloatArray, log_likelihood: FloatArray) -> tuple[FloatArray, float, bool]:
    """Eq. 8-9: multiply by the likelihood and normalise.

    Returns:
        ``(log_posterior, log_evidence, reset)``: ``log_evidence`` is
        ``log sum_x L(z | x) p(x)`` (how well the measurement fitted the prediction);
        ``reset`` is True when the product had no finite entry, in which case the
        posterior is the likelihood alone (a uniform prior) and the evidence ``-inf``.
    """
    posterior, evidence, reset = correct_rows(
        np.asarray(log_prior, dtype=float)[None], np.asarray(log_likelihood, dtype=float)[None]
    )
    return posterior[0], float(evidence[0]), bool(reset[0])


def correct_rows(
    log_prior: FloatArray, log_likelihood: FloatArray
) -> tuple[FloatArray, FloatArray, npt.NDArray[np.bool_]]:
    """:func:`correct` of each row of ``(K, N)``: posteriors, ``(K,)`` evidence and resets."""
    posterior, evidence = normalize_rows(log_prior + log_likelihood)
    reset = ~np.isfinite(evidence)
    if np.logical_or.reduce(reset):
        rows = np.flatnonzero(reset)
        likelihood = log_likelihood[rows]
        fallback = np.where(np.isfinite(likelihood), likelihood, -math.inf)
        restarted, total = normalize_rows(fallback)
        restarted[~np.isfinite(total)] = uniform(log_prior.shape[1])
        posterior[rows] = restarted
        evidence[rows] = -math.inf
    return posterior, evidence, reset


def entropy_fraction(log_belief: FloatArray) -> float:
    """Entropy of the belief over ``log N``: 0 for certainty, 1 for uniform."""
    return float(entropy_fractions(np.asarray(log_belief, dtype=float)[None])[0])


def entropy_fractions(log_beliefs: FloatArray) -> FloatArray:
    """:func:`entropy_fraction` of each row of ``(K, N)``."""
    count, n = log_beliefs.shape
    if n < 2:
        return np.zeros(count)
    p = np.exp(log_beliefs)
    terms = np.zeros_like(p)
    np.multiply(p, log_beliefs, out=terms, where=p > 0.0)
    entropy = -np.add.reduce(terms, axis=1)
    fractions: FloatArray = np.maximum(0.0, entropy / math.log(n))
    return fractions


# -- the per-map filter ------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Measurement:
    """What one segment says about every state."""

    log_likelihood: FloatArray
    """(N,) log L(z | path), floored."""
    costs_m: FloatArray
    """(N,) shape cost J per path (inf where the segment was not finite)."""
    unmatched: bool
    """Every path's J is above the gate: the segment matched nothing (a slip, a bump)."""


@dataclass(frozen=True, eq=False)
class Measurements:
    """What K segments say about every state, one row per segment (see Measurement)."""

    log_likelihood: FloatArray
    """(K, N) log L(z | path), floored."""
    shape_costs_m: FloatArray
    """(K, U) shape cost J per distinct shape of the bank (expand with ``bank.shape_of``)."""
    unmatched: npt.NDArray[np.bool_]
    """(K,) every path's J is above the gate."""

    @classmethod
    def concatenate(cls, parts: Sequence[Measurements]) -> Measurements:
        """The rows of ``parts``, in order (segments of different lengths, measured apart)."""
        if len(parts) == 1:
            return parts[0]
        return cls(
            np.concatenate([m.log_likelihood for m in parts]),
            np.concatenate([m.shape_costs_m for m in parts]),
            np.concatenate([m.unmatched for m in parts]),
        )


@dataclass(frozen=True, eq=False)
class Estimate:
    """The belief after one filter step and what to know about the step."""

    log_belief: FloatArray
    log_evidence: float
    unmatched: bool
    reset: bool
    entropy_fraction: float
    lost: bool


@dataclass(frozen=True, eq=False)
class Estimates:
    """K filter steps at once, one row per trial (see :class:`Estimate`)."""

    log_belief: FloatArray
    """(K, N)"""
    log_evidence: FloatArray
    unmatched: npt.NDArray[np.bool_]
    reset: npt.NDArray[np.bool_]
    entropy_fraction: FloatArray
    lost: npt.NDArray[np.bool_]

    def row(self, k: int) -> Estimate:
        """Trial ``k``'s step as an :class:`Estimate`."""
        return Estimate(
            log_belief=self.log_belief[k],
            log_evidence=float(self.log_evidence[k]),
            unmatched=bool(self.unmatched[k]),
            reset=bool(self.reset[k]),
            entropy_fraction=float(self.entropy_fraction[k]),
            lost=bool(self.lost[k]),
        )


@dataclass(frozen=True, eq=False)
class SparseEstimate:
    """The belief after one :meth:`Localizer.step` and what to know about the step."""

    belief: SparseBelief
    log_evidence: float
    unmatched: bool
    reset: bool
    dense: bool
    """The step touched every state (see :mod:`roomba_dsl.localize.sparse`)."""
    lost_entropy_fraction: float
    dense_entropy_fraction: float
    """The dense step's entropy fraction; NaN after a sparse step (computed on demand)."""

    @property
    def entropy_fraction(self) -> float:
        """Entropy of the belief over ``log N`` (:func:`entropy_fraction`)."""
        if not math.isnan(self.dense_entropy_fraction):
            return self.dense_entropy_fraction
        return float(sparse_entropy_fractions(SparseBeliefs.of((self.belief,)))[0])

    @property
    def lost(self) -> bool:
        """The belief is too flat to act on (the profile's ``lost_entropy_fraction``)."""
        return self.entropy_fraction > self.lost_entropy_fraction


@dataclass(frozen=True, eq=False)
class SparseEstimates:
    """K :meth:`Localizer.step_batch` steps, one row per trial (see SparseEstimate)."""

    beliefs: SparseBeliefs
    log_evidence: FloatArray
    unmatched: npt.NDArray[np.bool_]
    reset: npt.NDArray[np.bool_]
    dense: npt.NDArray[np.bool_]
    lost_entropy_fraction: float
    dense_entropy_fraction: FloatArray
    """(K,) the dense steps' entropy fractions, NaN for sparse steps."""

    @property
    def entropy_fraction(self) -> FloatArray:
        """(K,) entropy of each belief over ``log N`` (sparse rows computed on demand)."""
        fractions = self.dense_entropy_fraction.copy()
        sparse = np.isnan(fractions).nonzero()[0]
        if sparse.shape[0]:
            fractions[sparse] = sparse_entropy_fractions(self.beliefs.take(sparse))
        return fractions

    @property
    def lost(self) -> npt.NDArray[np.bool_]:
        lost: npt.NDArray[np.bool_] = self.entropy_fraction > self.lost_entropy_fraction
        return lost

    def row(self, k: int) -> SparseEstimate:
        return SparseEstimate(
            belief=self.beliefs.row(k),
            log_evidence=float(self.log_evidence[k]),
            unmatched=bool(self.unmatched[k]),
            reset=bool(self.reset[k]),
            dense=bool(self.dense[k]),
            lost_entropy_fraction=self.lost_entropy_fraction,
            dense_entropy_fraction=float(self.dense_entropy_fraction[k]),
        )


Belief = FloatArray | SparseBelief
"""What the reading methods take: an ``(N,)`` log belief or a sparse one."""

DENSE_CHUNK_ENTRIES = 1 << 22
"""Transition entries (trials x states x W) a dense step takes at once: its (K, N, W)
temporaries stay about 32 MB each (a 100x100 grid: 26 trials at once; the paper map:
every trial in one call)."""


def _constant(values: npt.ArrayLike, dtype: type) -> npt.NDArray[Any]:
    out: npt.NDArray[Any] = np.array(values, dtype=dtype)
    out.flags.writeable = False
    return out


_NO = _constant([False], bool)
_NAN = _constant([math.nan], float)
_CODES = tuple(_constant([code], np.intp) for code in range(len(ACTIONS) + 1))
"""One trial's action table, by code (the last: no prediction), read-only."""


@dataclass(frozen=True, eq=False)
class Localizer:
    """The Bayes filter for one map: built once (:meth:`build`), then pure steps.

    State ``i`` is directed path ``names[i]``; beliefs are ``(N,)`` natural-log arrays.
    Every step also has a batched form over ``(K, N)`` matrices (one trial per row,
    each with its own action and segment) for Monte Carlo runs; the single-trial
    methods are those with K = 1, so both give the same numbers.
    """

    names: tuple[str, ...]
    index: Mapping[str, int]
    crossroads: tuple[str, ...]
    destination: IntArray
    """(N,) index into ``crossroads`` of each state's arrival crossroad."""
    transitions: Mapping[Action, Transitions]
    bank: ReferenceBank
    params: LocalizationParams
    _starts: Mapping[str, tuple[int, ...]]
    """The paths a belief starts on from each crossroad and station (directed paths:
    :attr:`index`)."""
    _src: IntArray
    """(A, N, W) every action's reverse-transition sources, in :data:`ACTIONS` order."""
    _prob: FloatArray
    _arrivals: IntArray
    """(C, V) the states arriving at each crossroad, in state order (padding: 0)."""
    _arrival_weight: FloatArray
    """(C, V) 1 for a real entry of ``_arrivals``, 0 for padding."""
    turn_geometry: TurnGeometry
    rotation: RotationLikelihood
    _arrival_counts: IntArray
    """(C,) how many states arrive at each crossroad."""
    _by_arrivals: IntArray
    """(C,) crossroads by most arrivals, then map order (how a floor ranks them)."""
    sparse: SparseTables
    sparse_params: SparseParams
    arrival_marks: IntArray
    """(N,) the stripes each state arrives with (0: no mark)."""
    mark_params: MarkParams
    far_m: float = 0.0
    """:func:`~roomba_dsl.localize.sparse.far_cost_m` of the bank (0 on a map stepped
    dense throughout)."""
    mark_lengths_m: tuple[FloatArray, ...] = ()
    """For each stripe count 0..max, its states' resampled lengths, ascending (how a
    sparse step weighs the paths off its support by the stripes read)."""

    @classmethod
    def build(
        cls, the_map: Map, profile: RobotProfile, sparse_params: SparseParams | None = None
    ) -> Localizer:
        """Precompute the state order, reverse transitions and reference bank of ``the_map``.

        Args:
            sparse_params: when :meth:`step` may step over the support (default
                :class:`SparseParams`).
        """
        names = tuple(the_map.directed_paths)
        index = {name: i for i, name in enumerate(names)}
        crossroads = tuple(the_map.crossroads)
        where = {name: i for i, name in enumerate(crossroads)}
        destination = np.array(
            [where[the_map.directed_paths[n].destination] for n in names], dtype=np.intp
        )
        starts: dict[str, tuple[int, ...]] = {
            c: tuple(index[dp.name] for dp in the_map.departing(c)) for c in crossroads
        }
        for station, crossroad in the_map.stations.items():
            starts.setdefault(station, starts[crossroad])
        # A directed path's name is read from `index` (a tuple per path here was 15 MB
        # on a 200x200 grid); a crossroad or station of the same name wins, as before.
        src, prob = _transition_tables(the_map, names)
        arrivals, arrival_weight = _arrival_table(destination, len(crossroads))
        arrival_counts = np.bincount(destination, minlength=len(crossroads))
        params = profile.localization
        bank = ReferenceBank.build(the_map, params.resample_points)
        sparse_params = sparse_params or SparseParams()
        far_m = 0.0
        if sparse_params.max_support(len(names)) > 0:
            far_m = far_cost_m(bank, params.scale_min, params.scale_max)
        marks = np.array([the_map.arrival_mark(n) for n in names], dtype=np.intp)
        return cls(
            names=names,
            index=MappingProxyType(index),
            crossroads=crossroads,
            destination=destination,
            transitions=MappingProxyType(
                {action: Transitions(src[a], prob[a]) for a, action in enumerate(ACTIONS)}
            ),
            bank=bank,
            params=params,
            _starts=MappingProxyType(starts),
            _src=src,
            _prob=prob,
            _arrivals=arrivals,
            _arrival_weight=arrival_weight,
            turn_geometry=TurnGeometry.build(the_map, names),
            rotation=RotationLikelihood.from_params(params),
            _arrival_counts=arrival_counts,
            _by_arrivals=np.lexsort((np.arange(len(crossroads)), -arrival_counts)),
            sparse=SparseTables.build(src, prob),
            sparse_params=sparse_params,
            far_m=far_m,
            arrival_marks=marks,
            mark_params=profile.marks,
            mark_lengths_m=_lengths_by_mark(bank, marks, profile.marks.max_stripes),
        )

    @property
    def size(self) -> int:
        return len(self.names)

    @cached_property
    def nominal_table(self) -> NominalTable:
        """The transitions' nominal rotations, built on the first dense step that weighs
        a measured rotation (a few MB on a large grid; most runs never need it)."""
        return NominalTable.build(self._src, self.turn_geometry)

    # -- beliefs ---------------------------------------------------------------------

    def uniform(self) -> FloatArray:
        """Every directed path equally likely (the paper's start)."""
        return uniform(self.size)

    def initial(self, start: str | None = None) -> FloatArray:
        """The belief before the first segment.

        Args:
            start: None for uniform; a crossroad or station for "the first segment
                departs from here" (uniform over the paths leaving it); a directed path
                for "the first segment drives this path" (if the first segment carries
                an action instead, this is read as the path arrived on).
        Raises:
            KeyError: ``start`` names nothing on the map.
        """
        if start is None:
            return self.uniform()
        chosen = self._start_states(start)
        belief = np.full(self.size, -math.inf)
        belief[list(chosen)] = -math.log(len(chosen))
        return belief

    def is_start(self, name: str) -> bool:
        return name in self._starts or name in self.index

    def _start_states(self, start: str) -> tuple[int, ...]:
        """The states ``start`` names (:meth:`initial`). Raises KeyError for no name."""
        found = self._starts.get(start)
        return found if found is not None else (self.index[start],)

    # -- steps -----------------------------------------------------------------------

    def predict(self, log_belief: FloatArray, action: Action) -> FloatArray:
        """Eq. 7 for the commanded ``action`` (kidnap mixture included)."""
        prior: FloatArray = self.predict_batch(
            np.asarray(log_belief, dtype=float)[None], (action,)
        )[0]
        return prior

    def predict_batch(
        self,
        log_beliefs: FloatArray,
        actions: Sequence[Action],
        rotations_rad: Sequence[float | None] | None = None,
        edge_log_factor: EdgeLogFactor | None = None,
    ) -> FloatArray:
        """:meth:`predict` of each row of ``(K, N)`` with its own commanded action and,
        where given (not None), the rotation measured at the crossroad.

        Args:
            edge_log_factor: a log-likelihood per transition multiplied into the
                carried mass (see :data:`~roomba_dsl.localize.sparse.EdgeLogFactor`).
        """
        codes = [_ACTION_CODE[a] for a in actions] if len(set(actions)) > 1 else None
        if codes is None:  # one table for every row: no copy
            a = _ACTION_CODE[actions[0]]
            src, prob = self._src[a : a + 1], self._prob[a : a + 1]
        else:
            src, prob = self._src[codes], self._prob[codes]
        turned = [k for k, r in enumerate(rotations_rad or ()) if r is not None]
        if turned:
            assert rotations_rad is not None
            count = log_beliefs.shape[0]
            prob = np.array(np.broadcast_to(prob, (count, *prob.shape[1:])))
            rows_src = src if src.shape[0] == 1 else src[turned]
            measured = np.array([rotations_rad[k] for k in turned], dtype=float)
            table = self.nominal_table
            if codes is None:
                index = table.index[a : a + 1]
            else:
                index = table.index[[codes[k] for k in turned]]
            prob[turned] = turn_weighted(
                rows_src, prob[turned], index, table, measured, self.rotation
            )
            if src.shape[0] == 1:
                src = np.broadcast_to(src, prob.shape)
        factor = None
        if edge_log_factor is not None:
            shape = (log_beliefs.shape[0], *src.shape[1:])
            trial = np.broadcast_to(np.arange(shape[0])[:, None, None], shape)
            dst = np.broadcast_to(np.arange(shape[1])[None, :, None], shape)
            factor = edge_log_factor(trial, np.broadcast_to(src, shape), dst)
        return predict_rows(log_beliefs, src, prob, self.params.kidnap_p, factor)

    def measure(self, samples: npt.ArrayLike) -> Measurement:
        """Shape-match a segment's odometry against every directed path.

        Args:
            samples: ``(n, 4)`` rows ``t, x, y, phi`` (or ``(n, 2)`` rows ``x, y``).
        """
        rows = np.asarray(samples, dtype=float)
        xy = rows[:, 1:3] if rows.ndim == 2 and rows.shape[1] >= 3 else rows.reshape(-1, 2)
        batch = self.measure_batch(xy[None])
        return Measurement(
            log_likelihood=batch.log_likelihood[0],
            costs_m=batch.shape_costs_m[0][self.bank.shape_of],
            unmatched=bool(batch.unmatched[0]),
        )

    def measure_batch(self, xy: FloatArray) -> Measurements:
        """:meth:`measure` of K segments of equal sample count, ``(K, n, 2)`` positions."""
        points = np.asarray(xy, dtype=float)
        return self.measure_resampled(
            Resampled.of(points[:, :, 0], points[:, :, 1], self.bank.points)
        )

    def measure_resampled(self, segments: Resampled) -> Measurements:
        """:meth:`measure` of K segments already resampled to the bank's point count
        (segments of different lengths, resampled apart and joined)."""
        p = self.params
        # Per distinct shape, then expanded to the states (a grid has few shapes).
        costs = resampled_costs(self.bank, segments, p.scale_min, p.scale_max)
        log_lik = log_likelihoods(costs, p.tau_m, p.gate_m)
        return Measurements(
            log_likelihood=log_lik[:, self.bank.shape_of],
            shape_costs_m=costs,
            unmatched=np.minimum.reduce(costs, axis=1) > p.gate_m,
        )

    def correct(self, log_prior: FloatArray, measurement: Measurement) -> Estimate:
        """Eq. 8-9 with ``measurement``, and the step's report."""
        batch = Measurements(
            measurement.log_likelihood[None],
            np.empty((1, 0)),
            np.array([measurement.unmatched]),
        )
        return self.correct_batch(np.asarray(log_prior, dtype=float)[None], batch).row(0)

    def correct_batch(self, log_priors: FloatArray, measurements: Measurements) -> Estimates:
        """:meth:`correct` of each row of ``(K, N)`` with its own measurement."""
        posterior, evidence, reset = correct_rows(log_priors, measurements.log_likelihood)
        flat = entropy_fractions(posterior)
        return Estimates(
            log_belief=posterior,
            log_evidence=evidence,
            unmatched=measurements.unmatched,
            reset=reset,
            entropy_fraction=flat,
            lost=flat > self.params.lost_entropy_fraction,
        )

    def update(
        self,
        log_belief: FloatArray,
        action: Action | None,
        samples: npt.ArrayLike,
        rotation_rad: float | None = None,
        stripes: int | None = None,
    ) -> Estimate:
        """One crossroad: predict with ``action`` (None: no prediction, the first
        segment) and the rotation measured there (None: not measured), then correct with
        the segment's ``samples`` and the stripes read before the crossroad (None: not
        read)."""
        rows = np.asarray(samples, dtype=float)
        xy = rows[:, 1:3] if rows.ndim == 2 and rows.shape[1] >= 3 else rows.reshape(-1, 2)
        belief = np.asarray(log_belief, dtype=float)[None]
        measured = self.measure_batch(xy[None])
        return self.advance_batch(belief, (action,), measured, (rotation_rad,), (stripes,)).row(0)

    def advance_batch(
        self,
        log_beliefs: FloatArray,
        actions: Sequence[Action | None],
        measurements: Measurements,
        rotations_rad: Sequence[float | None] | None = None,
        stripes: Sequence[int | None] | None = None,
    ) -> Estimates:
        """:meth:`update` of each row of ``(K, N)``: predict with its action (None: not
        at all) and its measured rotation (None, or no ``rotations_rad``: the transition
        model alone), and correct with its measurement and its stripe count (None, or
        no ``stripes``: not read)."""
        return self.correct_batch(
            self.priors_batch(log_beliefs, actions, rotations_rad=rotations_rad),
            self.with_stripes(measurements, stripes),
        )

    def reads_marks(self, stripes: Sequence[int | None] | None) -> bool:
        """Whether ``stripes`` say anything here: a count was read, on a map with marks."""
        return stripes is not None and any(k is not None for k in stripes) and self.has_marks

    @cached_property
    def has_marks(self) -> bool:
        return bool(self.arrival_marks.any())

    def stripe_evidence(self, stripes: Sequence[int | None] | None) -> StateEvidence | None:
        """The stripes read as per-state evidence for a sparse step (None: nothing read,
        or a map without marks); a trial without a reading gets factor 1."""
        if stripes is None or not self.reads_marks(stripes):
            return None
        counts = np.arange(self.mark_params.max_stripes + 1)
        rows = np.zeros((len(stripes), counts.shape[0]))
        for k, read in enumerate(stripes):
            if read is not None:
                rows[k] = stripe_log_likelihood(read, counts, self.mark_params)
        present = np.unique(np.append(self.arrival_marks, 0))
        marks = self.arrival_marks

        def log_factor(trial: IntArray, state: IntArray) -> FloatArray:
            out: FloatArray = rows[trial, marks[state]]
            return out

        return StateEvidence(
            log_factor, np.max(rows[:, present], axis=1), rows, self.mark_lengths_m
        )

    def with_stripes(
        self, measurements: Measurements, stripes: Sequence[int | None] | None
    ) -> Measurements:
        """``measurements`` with each row's stripe count as evidence (rows without one,
        and every row on a map without marks, as they are)."""
        if stripes is None or not self.reads_marks(stripes):
            return measurements
        log_lik = measurements.log_likelihood.copy()
        for k, read in enumerate(stripes):
            if read is not None:
                log_lik[k] += stripe_log_likelihood(read, self.arrival_marks, self.mark_params)
        return Measurements(log_lik, measurements.shape_costs_m, measurements.unmatched)

    def priors_batch(
        self,
        log_beliefs: FloatArray,
        actions: Sequence[Action | None],
        edge_log_factor: EdgeLogFactor | None = None,
        rotations_rad: Sequence[float | None] | None = None,
    ) -> FloatArray:
        """Each row of ``(K, N)`` predicted with its action; a row whose action is None
        is its own prior (the first segment)."""
        moved = [k for k, a in enumerate(actions) if a is not None]
        chosen = [a for a in actions if a is not None]
        turns = [rotations_rad[k] for k in moved] if rotations_rad is not None else None
        if len(moved) == len(actions):
            return self.predict_batch(log_beliefs, chosen, turns, edge_log_factor)
        if not moved:
            return log_beliefs
        factor = _on_rows(edge_log_factor, np.array(moved))
        priors = log_beliefs.copy()
        priors[moved] = self.predict_batch(log_beliefs[moved], chosen, turns, factor)
        return priors

    # -- steps over the support (roomba_dsl.localize.sparse) --------------------------

    def initial_sparse(self, start: str | None = None) -> SparseBelief:
        """:meth:`initial` as a sparse belief, what :meth:`step` takes.

        Raises:
            KeyError: ``start`` names nothing on the map.
        """
        if start is None:
            return SparseBelief.uniform(self.size)
        return SparseBelief.on(self.size, self._start_states(start))

    def step(
        self,
        belief: SparseBelief,
        action: Action | None,
        samples: npt.ArrayLike,
        edge_log_factor: EdgeLogFactor | None = None,
        rotation_rad: float | None = None,
        stripes: int | None = None,
    ) -> SparseEstimate:
        """:meth:`update` over the belief's support where that is close enough to the
        dense step, the dense step where not (:mod:`roomba_dsl.localize.sparse`); with
        the rotation measured at the crossroad as :meth:`update` takes it."""
        rows = np.asarray(samples, dtype=float)
        xy = rows[:, 1:3] if rows.ndim == 2 and rows.shape[1] >= 3 else rows.reshape(-1, 2)
        segments = Resampled.of(xy[None, :, 0], xy[None, :, 1], self.bank.points)
        beliefs = SparseBeliefs.of((belief,))
        actions, rotations, read = (action,), (rotation_rad,), (stripes,)
        tried = 0 < belief.states.shape[0] <= self.sparse_limit
        if tried:  # what step_batch does first for one trial, without its batch's arrays
            factor = self._sparse_factor(edge_log_factor, actions, rotations)
            outcome = self._sparse_alone(
                beliefs, action, segments, factor, self.stripe_evidence(read)
            )
            if outcome is not None:
                return SparseEstimate(
                    belief=outcome.beliefs.row(0),
                    log_evidence=float(outcome.log_evidence[0]),
                    unmatched=False,
                    reset=False,
                    dense=False,
                    lost_entropy_fraction=self.params.lost_entropy_fraction,
                    dense_entropy_fraction=math.nan,
                )
        return self._step_rows(
            beliefs, actions, segments, edge_log_factor, rotations, read, tried_alone=tried
        ).row(0)

    def step_batch(
        self,
        beliefs: SparseBeliefs,
        actions: Sequence[Action | None],
        segments: Resampled,
        edge_log_factor: EdgeLogFactor | None = None,
        *,
        rotations_rad: Sequence[float | None] | None = None,
        stripes: Sequence[int | None] | None = None,
    ) -> SparseEstimates:
        """:meth:`step` of K trials, each with its action (None: no prediction) and its
        resampled segment; row k is bit for bit what trial k gives alone.

        Args:
            edge_log_factor: called with the trial's row in this batch.
            rotations_rad: the rotation measured at each trial's crossroad (None: not
                measured). A dense step weighs the transitions by it as
                :meth:`advance_batch` does (the same numbers); a sparse step takes it
                as an edge factor (:meth:`turn_log_factor`).
            stripes: each trial's stripe count (None: not read).
        """
        return self._step_rows(
            beliefs, actions, segments, edge_log_factor, rotations_rad, stripes, tried_alone=False
        )

    def _step_rows(
        self,
        beliefs: SparseBeliefs,
        actions: Sequence[Action | None],
        segments: Resampled,
        edge_log_factor: EdgeLogFactor | None,
        rotations_rad: Sequence[float | None] | None,
        stripes: Sequence[int | None] | None,
        *,
        tried_alone: bool,
    ) -> SparseEstimates:
        """:meth:`step_batch`; ``tried_alone``: one trial whose sparse step
        :meth:`_sparse_alone` found must be dense (:meth:`step` tried it)."""
        count = beliefs.count
        limit = self.sparse_limit
        sizes = beliefs.counts
        sparse_factor = self._sparse_factor(edge_log_factor, actions, rotations_rad)
        read = self.stripe_evidence(stripes)
        dense = (sizes == 0) | (sizes > limit)
        if count == 1 and not dense[0]:  # one trial, sparse: the short way
            if not tried_alone:
                outcome = self._sparse_alone(beliefs, actions[0], segments, sparse_factor, read)
                if outcome is not None:
                    return SparseEstimates(
                        beliefs=outcome.beliefs,
                        log_evidence=outcome.log_evidence,
                        unmatched=_NO,
                        reset=_NO,
                        dense=_NO,
                        lost_entropy_fraction=self.params.lost_entropy_fraction,
                        dense_entropy_fraction=_NAN,
                    )
            dense[0] = True  # the same as the general way finds
        evidence, entropy = np.zeros(count), np.full(count, math.nan)
        unmatched, reset = np.zeros(count, dtype=bool), np.zeros(count, dtype=bool)
        parts: list[tuple[IntArray, SparseBeliefs]] = []
        if not dense.all():
            rows = (~dense).nonzero()[0]
            whole = rows.shape[0] == count
            stay = self.sparse.stay
            chosen = [actions[r] for r in rows.tolist()]
            codes = np.array(
                [stay if a is None else _ACTION_CODE[a] for a in chosen], dtype=np.intp
            )
            outcome = sparse_step(
                self.sparse,
                self.bank,
                self.filter_model,
                self.sparse_params,
                beliefs if whole else beliefs.take(rows),
                codes,
                segments if whole else segments.take(rows),
                sparse_factor if whole else _on_rows(sparse_factor, rows),
                read if whole else evidence_on_rows(read, rows),
            )
            if outcome.done.shape[0]:
                done = rows[outcome.done]
                parts.append((done, outcome.beliefs))
                evidence[done] = outcome.log_evidence
            dense[rows[outcome.dense]] = True
        todo = dense.nonzero()[0]
        width = self.sparse.dst.shape[2]
        chunk_rows = max(1, DENSE_CHUNK_ENTRIES // (self.size * width))
        for at in range(0, todo.shape[0], chunk_rows):
            chunk = todo[at : at + chunk_rows]
            rows_list = chunk.tolist()
            # A support the next prediction can fan out (W successors a state)
            # and still step sparse.
            settled, estimates = self._dense_steps(
                beliefs if chunk.shape[0] == count else beliefs.take(chunk),
                [actions[r] for r in rows_list],
                segments if chunk.shape[0] == count else segments.take(chunk),
                _on_rows(edge_log_factor, chunk),
                limit // width,
                None if rotations_rad is None else [rotations_rad[r] for r in rows_list],
                None if stripes is None else [stripes[r] for r in rows_list],
            )
            parts.append((chunk, settled))
            evidence[chunk] = estimates.log_evidence
            entropy[chunk] = estimates.entropy_fraction
            unmatched[chunk] = estimates.unmatched
            reset[chunk] = estimates.reset
        if len(parts) == 1 and parts[0][0].shape[0] == count:
            out = parts[0][1]
        else:
            out = SparseBeliefs.stack(parts, count)
        return SparseEstimates(
            beliefs=out,
            log_evidence=evidence,
            unmatched=unmatched,
            reset=reset,
            dense=dense,
            lost_entropy_fraction=self.params.lost_entropy_fraction,
            dense_entropy_fraction=entropy,
        )

    def _sparse_alone(
        self,
        beliefs: SparseBeliefs,
        action: Action | None,
        segments: Resampled,
        edge_log_factor: EdgeLogFactor | None,
        evidence: StateEvidence | None = None,
    ) -> SparseOutcome | None:
        """The sparse step of one trial (None: it must be dense); the same numbers as
        the general way, with less bookkeeping."""
        code = self.sparse.stay if action is None else _ACTION_CODE[action]
        outcome = sparse_step(
            self.sparse,
            self.bank,
            self.filter_model,
            self.sparse_params,
            beliefs,
            _CODES[code],
            segments,
            edge_log_factor,
            evidence,
        )
        return outcome if outcome.done.shape[0] else None

    def _sparse_factor(
        self,
        edge_log_factor: EdgeLogFactor | None,
        actions: Sequence[Action | None],
        rotations_rad: Sequence[float | None] | None,
    ) -> EdgeLogFactor | None:
        """The edge factor of a sparse step: the caller's and the turn evidence's."""
        turned = self.turn_log_factor(actions, rotations_rad) if self.sparse_limit > 0 else None
        return _product(edge_log_factor, turned)

    def _dense_steps(
        self,
        beliefs: SparseBeliefs,
        actions: Sequence[Action | None],
        segments: Resampled,
        edge_log_factor: EdgeLogFactor | None,
        limit: int,
        rotations_rad: Sequence[float | None] | None,
        stripes: Sequence[int | None] | None = None,
    ) -> tuple[SparseBeliefs, Estimates]:
        """The dense step (:meth:`advance_batch`'s numbers) of a few trials, each posterior
        handed back as a support where it fits (:func:`~roomba_dsl.localize.sparse.settle`)."""
        log_beliefs = beliefs.dense()
        priors = self.priors_batch(log_beliefs, actions, edge_log_factor, rotations_rad)
        measured = self.with_stripes(self.measure_resampled(segments), stripes)
        estimates = self.correct_batch(priors, measured)
        kidnap = self.params.kidnap_p
        if limit <= 0:  # a map stepped dense throughout: nothing to hand back
            return SparseBeliefs.of_dense_rows(estimates.log_belief), estimates
        # A belief whose effective number of states (e^entropy) is past e x the room
        # would hardly fit it: it stays dense untried (the safe side: a dense belief is
        # the dense filter's; trying costs a third of a dense step).
        spread_out = estimates.entropy_fraction * math.log(self.size) > math.log(limit) + 1
        settled = []
        for k, action in enumerate(actions):
            if spread_out[k]:
                settled.append(SparseBelief.of_dense(estimates.log_belief[k]))
                continue
            kidnap_log = -math.inf
            if action is not None and kidnap > 0.0:
                kidnap_log = math.log(kidnap) + logsumexp(log_beliefs[k]) - math.log(self.size)
            settled.append(
                settle(
                    estimates.log_belief[k],
                    None if action is None else priors[k],
                    kidnap_log,
                    limit,
                    self.sparse_params,
                )
            )
        return SparseBeliefs.of(settled), estimates

    def turn_log_factor(
        self,
        actions: Sequence[Action | None],
        rotations_rad: Sequence[float | None] | None,
    ) -> EdgeLogFactor | None:
        """Turn evidence as an edge factor: for trial k arriving on ``src`` and leaving on
        ``dst``, ``log p(r_k | turn src -> dst)`` less the log of its marginal over
        ``src``'s exits under the trial's action. Multiplied into the transition, that
        is :func:`with_turn_evidence`'s reweighted, renormalised table (up to rounding).
        None when no trial measured a rotation.
        """
        if rotations_rad is None or all(r is None for r in rotations_rad):
            return None
        measured = np.array([0.0 if r is None else r for r in rotations_rad])
        has = np.array([r is not None for r in rotations_rad])
        stay = self.sparse.stay
        codes = np.array([stay if a is None else _ACTION_CODE[a] for a in actions], dtype=np.intp)
        geometry, rotation, tables = self.turn_geometry, self.rotation, self.sparse

        def factor(trial: IntArray, src: IntArray, dst: IntArray) -> FloatArray:
            r = measured[trial]
            log_p = rotation.log_likelihood(r, geometry.nominal_rad(src, dst))
            exits, p_exit = tables.dst[codes[trial], src], tables.prob[codes[trial], src]
            nominal = geometry.nominal_rad(src[..., None], exits)
            each = p_exit * np.exp(rotation.log_likelihood(r[..., None], nominal))
            marginal = np.add.reduce(each, axis=-1)
            out: FloatArray = np.where(has[trial], log_p - np.log(marginal), 0.0)
            return out

        return factor

    @cached_property
    def filter_model(self) -> FilterModel:
        """The numbers a sparse step reads."""
        p = self.params
        return FilterModel(p.kidnap_p, p.tau_m, p.gate_m, p.scale_min, p.scale_max, self.far_m)

    @cached_property
    def sparse_limit(self) -> int:
        """The largest support a sparse step takes on this map (0: every step dense)."""
        return self.sparse_params.max_support(self.size)

    # -- reading beliefs -------------------------------------------------------------

    def probabilities(self, log_belief: FloatArray) -> FloatArray:
        """The belief as probabilities over directed paths (sums to 1)."""
        p: FloatArray = self.probabilities_batch(np.asarray(log_belief, dtype=float)[None])[0]
        return p

    def probabilities_batch(self, log_beliefs: FloatArray) -> FloatArray:
        """:meth:`probabilities` of each row of ``(K, N)``."""
        p: FloatArray = np.exp(log_beliefs - np.maximum.reduce(log_beliefs, axis=1, keepdims=True))
        p /= np.add.reduce(p, axis=1, keepdims=True)
        return p

    def crossroad_probabilities(self, log_belief: FloatArray) -> FloatArray:
        """p(at crossroad c) = sum of the paths arriving there, in ``crossroads`` order."""
        at: FloatArray = self.crossroads_of(self.probabilities(log_belief)[None])[0]
        return at

    def crossroads_of(self, p: FloatArray) -> FloatArray:
        """``(K, C)`` crossroad probabilities from ``(K, N)`` path probabilities."""
        arrivals, weight = self._arrivals, self._arrival_weight
        # Added in state order, one arriving path at a time (at most one per branch).
        total = p[:, arrivals[:, 0]] * weight[:, 0]
        for v in range(1, arrivals.shape[1]):
            total += p[:, arrivals[:, v]] * weight[:, v]
        return total

    def best_batch(
        self, log_beliefs: FloatArray
    ) -> tuple[IntArray, FloatArray, IntArray, FloatArray]:
        """Per row of ``(K, N)``: the most likely state and its probability, the most
        likely crossroad (index into ``crossroads``) and its probability; ties go to
        the first in order, as in :meth:`top` and :meth:`top_crossroads`."""
        p = self.probabilities_batch(log_beliefs)
        rows = np.arange(p.shape[0])
        state = np.argmax(p, axis=1)
        at = self.crossroads_of(p)
        crossroad = np.argmax(at, axis=1)
        return state, p[rows, state], crossroad, at[rows, crossroad]

    def top(self, log_belief: Belief, k: int = 1) -> tuple[tuple[str, float], ...]:
        """The ``k`` most likely directed paths with their probabilities, best first
        (ties: map order)."""
        if isinstance(log_belief, SparseBelief):
            found = self._top_sparse(log_belief, k)
            if found is not None:
                return found
            log_belief = log_belief.dense()
        return _top(self.names, self.probabilities(log_belief), k)

    def top_crossroads(self, log_belief: Belief, k: int = 1) -> tuple[tuple[str, float], ...]:
        """The ``k`` most likely crossroads with their probabilities, best first
        (ties: map order)."""
        if isinstance(log_belief, SparseBelief):
            found = self._top_crossroads_sparse(log_belief, k)
            if found is not None:
                return found
            log_belief = log_belief.dense()
        return _top(self.crossroads, self.crossroad_probabilities(log_belief), k)

    def _top_sparse(self, belief: SparseBelief, k: int) -> tuple[tuple[str, float], ...] | None:
        """:meth:`top` of a sparse belief: the support and, as the floor's states all
        hold the same probability, the first ``k`` of them in map order. None for a
        dense belief. (:meth:`best_sparse` gives the same first entry, bit for bit.)"""
        if belief.is_dense:
            return None
        log_total = log_totals(SparseBeliefs.of((belief,)))
        floor_p = np.exp(belief.log_floor - log_total)
        off = first_absent(belief.states, min(k, self.size), self.size)
        values = np.concatenate(
            [np.exp(belief.log_p - log_total), np.repeat(floor_p, off.shape[0])]
        )
        ids = np.concatenate([belief.states, off])
        chosen = top_entries(values, ids, k)
        return tuple(
            (self.names[i], float(v)) for i, v in zip(ids[chosen], values[chosen], strict=True)
        )

    def _top_crossroads_sparse(
        self, belief: SparseBelief, k: int
    ) -> tuple[tuple[str, float], ...] | None:
        """:meth:`top_crossroads` of a sparse belief: the support's crossroads and, as a
        crossroad only the floor arrives at holds (arrivals) x the floor, the first
        ``k`` of those by most arrivals, then map order. None for a dense belief."""
        if belief.is_dense:
            return None
        beliefs = SparseBeliefs.of((belief,))
        log_total = log_totals(beliefs)
        mass = crossroad_mass(beliefs, self.destination, self._arrival_counts, log_total)
        floor_p = np.exp(belief.log_floor - log_total)
        # The floor-only crossroads worth a look: the first k + |support's| in that order
        # (map order alone when the floor is empty: they all hold 0).
        look = min(k + mass.crossroad.shape[0], len(self.crossroads))
        ranked = self._by_arrivals[:look] if floor_p[0] > 0.0 else np.arange(look)
        others = ranked[~np.isin(ranked, mass.crossroad)][:k]
        values = np.concatenate([mass.p, self._arrival_counts[others] * floor_p])
        ids = np.concatenate([mass.crossroad, others])
        chosen = top_entries(values, ids, k)
        return tuple(
            (self.crossroads[c], float(v)) for c, v in zip(ids[chosen], values[chosen], strict=True)
        )

    def best_sparse(
        self, beliefs: SparseBeliefs
    ) -> tuple[IntArray, FloatArray, IntArray, FloatArray]:
        """:meth:`best_batch` of sparse beliefs: per row the most likely state and
        crossroad with their probabilities, bit for bit what :meth:`top` and
        :meth:`top_crossroads` give for the row alone (ties: map order). Most rows are
        read together (dense rows apart from sparse ones); a row whose floor could hold
        the best, alone."""
        count = beliefs.count
        state, crossroad = np.zeros(count, dtype=np.intp), np.zeros(count, dtype=np.intp)
        p_state, p_crossroad = np.zeros(count), np.zeros(count)
        sizes = beliefs.counts
        together = (sizes > 0) & (sizes < self.size)
        if together.any():
            rows = together.nonzero()[0]
            part = beliefs.take(rows)
            log_total = log_totals(part)
            starts = part.bounds[:-1]
            row_of = np.repeat(np.arange(rows.shape[0]), part.counts)
            peak = np.maximum.reduceat(part.log_p, starts)
            first = _first_per_row((part.log_p == peak[row_of]).nonzero()[0], row_of)
            mass = crossroad_mass(part, self.destination, self._arrival_counts, log_total)
            best_c = np.maximum.reduceat(mass.p, mass.bounds[:-1])
            first_c = _first_per_row((mass.p == best_c[mass.row]).nonzero()[0], mass.row)
            floor_p = np.exp(part.log_floor - log_total)
            clear = (peak > part.log_floor) & (best_c > self._arrival_counts.max() * floor_p)
            state[rows] = part.states[first]
            p_state[rows] = np.exp(part.log_p[first] - log_total)
            crossroad[rows] = mass.crossroad[first_c]
            p_crossroad[rows] = best_c
            together[rows[~clear]] = False
        whole = sizes == self.size
        if whole.any():  # dense rows: read together, as best_batch reads them
            rows = whole.nonzero()[0]
            together[rows] = True
            dense_rows = beliefs if rows.shape[0] == count else beliefs.take(rows)
            picked = self.best_batch(dense_rows.dense())
            state[rows], p_state[rows], crossroad[rows], p_crossroad[rows] = picked
        for k in (~together).nonzero()[0].tolist():
            belief = beliefs.row(k)
            ((path, p),) = self.top(belief, 1)
            ((at, p_at),) = self.top_crossroads(belief, 1)
            state[k], p_state[k] = self.index[path], p
            crossroad[k], p_crossroad[k] = self.crossroads.index(at), p_at
        return state, p_state, crossroad, p_crossroad


def _first_per_row(positions: IntArray, row_of: IntArray) -> IntArray:
    """The first of ``positions`` (ascending) in each row, every row having one."""
    rows = row_of[positions]
    first: IntArray = positions[np.concatenate([[True], rows[1:] != rows[:-1]])]
    return first


def _arrival_table(destination: IntArray, crossroads: int) -> tuple[IntArray, FloatArray]:
    order = np.argsort(destination, kind="stable")  # state order within a crossroad
    counts = np.bincount(destination, minlength=crossroads)
    width = max(1, int(counts.max()) if counts.size else 1)
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    slot = np.arange(order.shape[0]) - first[destination[order]]
    arrivals = np.zeros((crossroads, width), dtype=np.intp)
    weight = np.zeros((crossroads, width))
    arrivals[destination[order], slot] = order
    weight[destination[order], slot] = 1.0
    return arrivals, weight


def _product(a: EdgeLogFactor | None, b: EdgeLogFactor | None) -> EdgeLogFactor | None:
    """Both edge factors at once (their logs add); either alone when the other is None."""
    if a is None or b is None:
        return a if b is None else b
    first, second = a, b

    def both(trial: IntArray, src: IntArray, dst: IntArray) -> FloatArray:
        out: FloatArray = first(trial, src, dst) + second(trial, src, dst)
        return out

    return both


def _on_rows(factor: EdgeLogFactor | None, rows: IntArray) -> EdgeLogFactor | None:
    """``factor`` for a sub-batch: trial t of it is trial ``rows[t]`` of the batch."""
    if factor is None:
        return None
    outer = factor

    def on_rows(trial: IntArray, src: IntArray, dst: IntArray) -> FloatArray:
        return outer(rows[trial], src, dst)

    return on_rows


def run_trip(
    localizer: Localizer,
    segments: Iterable[tuple[Action | None, npt.ArrayLike]],
    start: str | None = None,
) -> Iterator[Estimate]:
    """Filter a whole trip: one :class:`Estimate` per segment ``(action, samples)``.

    Args:
        start: the initial belief, as :meth:`Localizer.initial` reads it.
    Raises:
        KeyError: ``start`` names nothing on the map.
    """
    log_belief = localizer.initial(start)
    for action, samples in segments:
        estimate = localizer.update(log_belief, action, samples)
        log_belief = estimate.log_belief
        yield estimate


def _top(names: tuple[str, ...], p: FloatArray, k: int) -> tuple[tuple[str, float], ...]:
    n = p.shape[0]
    k = max(0, min(k, n))
    if k == 0:
        return ()
    if k < n:  # every state at least as likely as the k-th: ties at the edge included
        kth = np.partition(p, n - k)[n - k]
        candidates = np.flatnonzero(p >= kth)
    else:
        candidates = np.arange(n)
    order = candidates[np.lexsort((candidates, -p[candidates]))][:k]  # ties: map order
    return tuple((names[i], float(p[i])) for i in order)


def _lengths_by_mark(bank: ReferenceBank, marks: IntArray, most: int) -> tuple[FloatArray, ...]:
    """Each stripe count's states' resampled lengths, ascending (empty without marks)."""
    if not marks.any():
        return ()
    lengths = bank.shape_lengths_m[bank.shape_of]
    return tuple(np.sort(lengths[marks == m]) for m in range(most + 1))

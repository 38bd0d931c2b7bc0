"""p(turn | action) as arrays, and their fit to expected turn counts (calibrate's M-step).

Stage: under :mod:`roomba_dsl.localize.calibrate`. Input: where the map's exits lead
from each arrival (:class:`ExitLayout`) and expected counts of (arrival, commanded
action, real turn); output: the map's table and each crossroad's, the most probable
under Dirichlet priors, with a standard deviation for each figure and, per crossroad, a
likelihood-ratio statistic against the map's table. Pure (numpy).

A robot arriving where a turn has no branch chooses among the others in proportion to
their figures (:meth:`Map.exits`), so each arrival's counts are multinomial over its
own turns: a turn a crossroad has no branch for is never seen, and the counts do not
simply add up (a dead end's say nothing at all). In log-odds the posterior is concave,
so Newton's method finds its maximum in a few steps, and its Hessian gives the standard
deviations (the Laplace approximation, carried to probabilities).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from roomba_dsl.localize.bayes import ACTIONS, normalize_rows
from roomba_dsl.map.model import Map, ReliabilityTable, Turn, freeze_table

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]

TURNS: tuple[Turn, ...] = tuple(Turn)
"""Column ``t`` of every reliability array is ``TURNS[t]``; row ``a`` is ``ACTIONS[a]``."""
GLOBAL_PRIOR = 4.0
"""Pseudo-crossings per action toward the starting table: 80 % as it is, 20 % spread
evenly, so that a turn the starting table rules out can still be found."""
MAX_NEWTON = 50
NEWTON_TOLERANCE = 1e-7
"""The tables' Newton steps stop when no gradient component (in crossings) is larger."""
TEST_PRIOR = 1.0
"""Pseudo-crossings toward the map's table in a crossroad's own estimate for the test:
enough to give a turn its branches never show a value, too few to hide a difference."""
HALVINGS = 40
"""A Newton step that does not gain is halved at most this often."""


@dataclass(frozen=True, eq=False)
class Reliabilities:
    """p(turn | action): ``table`` (A, T) the map's, ``at`` (C, A, T) each crossroad's."""

    table: FloatArray
    at: FloatArray

    @classmethod
    def of_map(cls, the_map: Map, crossroads: Sequence[str]) -> Reliabilities:
        return cls(
            _array(the_map.reliability),
            np.stack([_array(the_map.reliability_at(c)) for c in crossroads]),
        )

    def on(self, the_map: Map, crossroads: Sequence[str]) -> Map:
        """``the_map`` with these tables (an override at every crossroad whose table is
        not the map's)."""
        overrides = {
            c: table_of(self.at[i])
            for i, c in enumerate(crossroads)
            if not np.array_equal(self.at[i], self.table)
        }
        return Map.build(
            name=the_map.name,
            crossroads=the_map.crossroads,
            paths=the_map.paths,
            geometry={n: dp.geometry for n, dp in the_map.directed_paths.items()},
            reliability=table_of(self.table),
            reliability_overrides=overrides,
            stations=the_map.stations,
            arrival_marks=the_map.arrival_marks,
        )


def _array(table: ReliabilityTable) -> FloatArray:
    return np.array([[table[a][t] for t in TURNS] for a in ACTIONS])


def table_of(rows: FloatArray) -> ReliabilityTable:
    """An ``(A, T)`` array as the map model's reliability table."""
    return freeze_table(
        {a: {t: float(rows[i, j]) for j, t in enumerate(TURNS)} for i, a in enumerate(ACTIONS)}
    )


@dataclass(frozen=True, eq=False)
class ExitLayout:
    """Where each arrival stands and where each turn leads from it, in the filter's
    state order: what the fit needs of the map."""

    crossroads: tuple[str, ...]
    destination: IntArray
    """(N,) index into ``crossroads`` of each directed path's arrival crossroad."""
    depart: IntArray
    """(N, T) the path left by turn ``t`` after arriving on ``i``; -1 where there is none."""

    @classmethod
    def build(cls, the_map: Map, names: Sequence[str], crossroads: Sequence[str]) -> ExitLayout:
        index = {name: i for i, name in enumerate(names)}
        where = {name: c for c, name in enumerate(crossroads)}
        depart = np.full((len(names), len(TURNS)), -1, dtype=np.intp)
        for i, name in enumerate(names):
            for t, turn in enumerate(TURNS):
                leaving = the_map.depart_for(name, turn)
                if leaving is not None:
                    depart[i, t] = index[leaving.name]
        destination = np.array([where[the_map.directed_paths[n].destination] for n in names])
        return cls(tuple(crossroads), destination.astype(np.intp), depart)

    def turns_at(self) -> npt.NDArray[np.bool_]:
        """(C, T) whether some arrival at each crossroad can make each turn."""
        out = np.zeros((len(self.crossroads), len(TURNS)), dtype=bool)
        np.logical_or.at(out, self.destination, self.depart >= 0)
        return out


@dataclass(frozen=True, eq=False)
class TableFit:
    """Fitted reliabilities with what they rest on."""

    reliabilities: Reliabilities
    table_sd: FloatArray
    """(A, T) standard deviation of each figure of the map's table (observed information)."""
    at_sd: FloatArray
    """(C, A, T) the same for each crossroad's."""
    crossings: FloatArray
    """(C, A) expected crossings of each crossroad with each commanded action."""
    pooled_crossings: FloatArray
    """(A,) expected crossings the map's table rests on ..."""
    pooled_crossroads: IntArray
    """(A,) ... at how many crossroads (those with at least one)."""


@dataclass(frozen=True, eq=False)
class _Arrivals:
    """The arrivals that offer a choice of exits (a dead end's say nothing about the
    table), sorted by crossroad, with their expected turn counts."""

    counts: FloatArray
    """(n, A, T) expected real turns by commanded action."""
    present: npt.NDArray[np.bool_]
    """(n, 1, T) the turns that have a branch."""
    crossroad: IntArray
    starts: IntArray
    """Where each crossroad's arrivals start (for ``np.add.reduceat``) ..."""
    owners: IntArray
    """... and which crossroads those are."""
    places: int

    @classmethod
    def of(cls, layout: ExitLayout, counts: FloatArray) -> _Arrivals:
        choice = np.count_nonzero(layout.depart >= 0, axis=1) > 1
        order = np.flatnonzero(choice)
        order = order[np.argsort(layout.destination[order], kind="stable")]
        crossroad = layout.destination[order]
        starts = np.flatnonzero(np.diff(np.concatenate([[-1], crossroad])))
        present = (layout.depart[order] >= 0)[:, None, :]
        places = len(layout.crossroads)
        return cls(counts[order], present, crossroad, starts, crossroad[starts], places)

    def total(self, values: FloatArray, per_crossroad: bool) -> FloatArray:
        """Per-arrival ``values`` (n, ...) summed by crossroad (C, ...), or over all (1, ...)."""
        if not per_crossroad:
            out: FloatArray = np.sum(values, axis=0, keepdims=True)
            return out
        out = np.zeros((self.places, *values.shape[1:]))
        if self.starts.size:
            out[self.owners] = np.add.reduceat(values, self.starts, axis=0)
        return out

    def only(self, keep: npt.NDArray[np.bool_]) -> _Arrivals:
        """These arrivals with the counts of the (arrival, action) pairs not in ``keep``
        (n, A) left out."""
        return replace(self, counts=self.counts * keep[:, :, None])

    def rows(self, keep: npt.NDArray[np.bool_]) -> _Arrivals:
        """The arrivals ``keep`` (n,) selects (for a fit over all of them at once)."""
        crossroad = self.crossroad[keep]
        starts = np.flatnonzero(np.diff(np.concatenate([[-1], crossroad])))
        return _Arrivals(
            self.counts[keep], self.present[keep], crossroad, starts, crossroad[starts], self.places
        )

    def log_likelihood(self, theta: FloatArray) -> FloatArray:
        """(n, A) each arrival's log-likelihood of its counts at log-odds ``theta``
        (n, A, T): the real turn among the turns that have a branch."""
        masked = np.where(self.present, theta, -math.inf)
        _, lse = normalize_rows(masked.reshape(-1, len(TURNS)))
        own: FloatArray = np.sum(self.counts * np.where(self.present, theta, 0.0), axis=2)
        own -= self.counts.sum(axis=2) * lse.reshape(own.shape)
        return own


def fit_reliabilities(
    layout: ExitLayout,
    counts: FloatArray,
    current: Reliabilities,
    start: Reliabilities,
    prior_strength: float,
    pooled: npt.NDArray[np.bool_] | None = None,
) -> TableFit:
    """The reliabilities of maximum posterior given the expected counts ``counts``
    (N, A, T) by arrival path (see the module docstring).

    Args:
        current: where Newton's method starts (the last estimate).
        start: the table the map's own is pulled toward (:data:`GLOBAL_PRIOR`).
        prior_strength: pseudo-crossings pulling each crossroad's table to the map's.
        pooled: (C, A) the crossroads and actions the map's table is fitted on; default
            all (a crossroad with a column of its own should not drag the rest).
    """
    arrivals = _Arrivals.of(layout, counts)
    pool = arrivals if pooled is None else arrivals.only(pooled[arrivals.crossroad])
    table, table_sd = _posterior_mode(pool, False, _pull_to(start)[None], current.table[None])
    pull = table * np.ones((arrivals.places, 1, 1))
    at, at_sd = _posterior_mode(arrivals, True, prior_strength * pull, current.at)
    pooled_crossings = pool.total(pool.counts.sum(axis=2), per_crossroad=True)
    return TableFit(
        reliabilities=Reliabilities(table[0], at),
        table_sd=table_sd[0],
        at_sd=at_sd,
        crossings=arrivals.total(arrivals.counts.sum(axis=2), per_crossroad=True),
        pooled_crossings=pooled_crossings.sum(axis=0),
        pooled_crossroads=np.count_nonzero(pooled_crossings >= 1.0, axis=0),
    )


def leave_one_out_ratio(
    layout: ExitLayout,
    counts: FloatArray,
    current: Reliabilities,
    start: Reliabilities,
    candidates: Sequence[int],
) -> FloatArray:
    """(C, A) for each crossroad in ``candidates`` (0 for the rest): the log-likelihood
    of its crossings under its own table minus under the map's table fitted without it
    (half the likelihood-ratio statistic). Left out, an odd crossroad cannot pull the
    map's table toward itself and hide its own difference."""
    arrivals = _Arrivals.of(layout, counts)
    out = np.zeros((arrivals.places, len(ACTIONS)))
    for c in candidates:
        here = arrivals.crossroad == c
        others = arrivals.only(np.repeat(~here[:, None], len(ACTIONS), axis=1))
        table, _ = _posterior_mode(others, False, _pull_to(start)[None], current.table[None])
        mine = arrivals.rows(here)
        # Its own table, with a pseudo-crossing toward the map's for turns it never shows.
        alone, _ = _posterior_mode(mine, False, TEST_PRIOR * table, current.at[c][None])
        ratio = mine.log_likelihood(np.log(alone[np.zeros_like(mine.crossroad)]))
        ratio -= mine.log_likelihood(np.log(table[np.zeros_like(mine.crossroad)]))
        out[c] = ratio.sum(axis=0)
    return out


def _pull_to(start: Reliabilities) -> FloatArray:
    """The map's table's prior: :data:`GLOBAL_PRIOR` pseudo-crossings per action."""
    out: FloatArray = GLOBAL_PRIOR * (0.8 * start.table + 0.2 / len(TURNS))
    return out


def _posterior_mode(
    arrivals: _Arrivals, per_crossroad: bool, prior: FloatArray, guess: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The most probable tables (G, A, T) given the arrivals (one table per crossroad,
    or one for all) and the Dirichlet pseudo-counts ``prior`` (G, A, T), and each
    figure's standard deviation (the inverse Hessian, carried to probabilities).

    Newton's method on the log-odds (the last turn's fixed at 0), halving a step
    where the full one would not gain.
    """
    group = arrivals.crossroad if per_crossroad else np.zeros_like(arrivals.crossroad)
    free = len(TURNS) - 1

    def value(theta: FloatArray) -> FloatArray:
        own = arrivals.total(arrivals.log_likelihood(theta[group]), per_crossroad)
        _, lse = normalize_rows(theta.reshape(-1, len(TURNS)))
        weight = prior.sum(axis=2)
        total: FloatArray = own + np.sum(prior * theta, axis=2) - weight * lse.reshape(weight.shape)
        return total

    theta = np.log(np.clip(guess, 1e-12, None))
    theta = theta - theta[..., -1:]
    for _ in range(MAX_NEWTON):
        gradient, hessian = _derivatives(arrivals, per_crossroad, group, prior, theta)
        if float(np.max(np.abs(gradient[..., :free]))) < NEWTON_TOLERANCE:
            break
        step = -np.linalg.solve(hessian[..., :free, :free], gradient[..., :free, None])[..., 0]
        full = np.concatenate([step, np.zeros((*step.shape[:-1], 1))], axis=-1)
        now, scale = value(theta), np.ones(step.shape[:-1])
        for _ in range(HALVINGS):
            gained = value(theta + scale[..., None] * full) >= now - 1e-12 * np.abs(now)
            if np.all(gained):
                break
            scale = np.where(gained, scale, scale / 2)
        theta = theta + scale[..., None] * full
    _, hessian = _derivatives(arrivals, per_crossroad, group, prior, theta)
    p = _softmax(theta)
    covariance = np.linalg.inv(-hessian[..., :free, :free])
    jacobian = _spread(p)[..., :free]
    variance = np.einsum("...ti,...ij,...tj->...t", jacobian, covariance, jacobian)
    return p, np.sqrt(np.clip(variance, 0.0, 0.25))


def _softmax(theta: FloatArray) -> FloatArray:
    """Probabilities from log-odds along the last axis (-inf: probability 0)."""
    shifted, _ = normalize_rows(theta.reshape(-1, theta.shape[-1]))
    out: FloatArray = np.exp(shifted).reshape(theta.shape)
    return out


def _spread(p: FloatArray) -> FloatArray:
    """``diag(p) - p p^T`` along the last axis: the derivative of softmax."""
    out: FloatArray = p[..., :, None] * np.eye(p.shape[-1]) - p[..., :, None] * p[..., None, :]
    return out


def _derivatives(
    arrivals: _Arrivals,
    per_crossroad: bool,
    group: IntArray,
    prior: FloatArray,
    theta: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Gradient (G, A, T) and Hessian (G, A, T, T) of the log posterior in ``theta``."""
    chosen = _softmax(np.where(arrivals.present, theta[group], -math.inf))
    seen = arrivals.counts.sum(axis=2)[:, :, None]
    gradient = arrivals.total(arrivals.counts - seen * chosen, per_crossroad)
    hessian = -arrivals.total(seen[..., None] * _spread(chosen), per_crossroad)
    weight = prior.sum(axis=2, keepdims=True)
    p = _softmax(theta)
    gradient += prior - weight * p
    hessian -= weight[..., None] * _spread(p)
    return gradient, hessian

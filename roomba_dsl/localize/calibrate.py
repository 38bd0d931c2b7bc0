"""Calibration: unlabeled trip logs ▶ the floor's sensing profile and turn reliabilities, by EM.

Stage: beside the filter (:mod:`roomba_dsl.localize.bayes`), over whole trips. Input: a
map, the robot profile to start from, and trip logs (the commanded action and the
odometry of each segment, and the tape mark read at its end where one was; no truth);
output: a :class:`Calibration`: the shape likelihood's scale and floor (``tau_m``,
``gate_m``), the rotation spread and floor (``turn_spread_deg``, ``turn_floor``), the
marks' reading errors (``miss_p``, ``miscount_p``, ``false_p``), p(turn | action) for
the whole map and per crossroad with the crossings each figure rests on, and the
log-likelihood before and after. Pure (numpy).

**EM** over the filter's model (:mod:`roomba_dsl.localize.smoother`: its transitions,
turn evidence, stripe readings and shape likelihood, the latter scaled so that tau and
the gate have a likelihood at all). E-step: forward-backward smoothing of every trip, giving each
segment's belief over directed paths and each crossroad's posterior over (arrived on,
left on). M-step:

- reliabilities (:mod:`roomba_dsl.localize.reliabilities`): the expected counts of
  (crossroad, action, real turn) give the map's table (pooled, with a weak prior toward
  the starting table, :data:`~roomba_dsl.localize.reliabilities.GLOBAL_PRIOR`) and each
  crossroad's, shrunk toward the map's by ``prior_strength`` pseudo-crossings (a
  Dirichlet prior), so a crossroad seldom driven keeps the map's figures;
- ``tau_m`` and ``gate_m``: maximise the expected log of each segment's shape
  posterior under its smoothed belief (golden section on log tau, then on the gate,
  taking the lowest gate as good as the best);
- ``turn_spread_deg`` and ``turn_floor``: one EM step of the normal-plus-uniform
  mixture on the rotation errors, weighted by the pair posteriors;
- the tape marks' ``miss_p``, ``miscount_p``, ``false_p``
  (:mod:`roomba_dsl.localize.mark_rates`): the expected arrivals by (the smoothed
  path's ``Map.arrival_mark``, the count read), split over the reading model's cases,
  with a weak prior toward the profile's rates. The readings are also evidence in the
  E-step, as in the filter. The profile gets a rate's estimate only where the readings
  reject its own value (likelihood ratio): logs without a marked arrival, or that did
  not read marks, keep the profile's rates exactly.

It stops when an iteration gains less than ``tolerance`` per crossroad. Then each
crossroad and action gets a column of its own in the new map only where it rests on
:data:`MIN_OVERRIDE_CROSSINGS` crossings and its counts reject the map's table
(likelihood ratio, family-wise level :data:`OVERRIDE_LEVEL`); an override the map had
is kept where too few crossings could refit it. The counts are expectations over
beliefs, so the standard deviations given with each figure ignore what is unknown about
the path (a lower bound); ``benchmarks/bench_calibrate.py`` checks them against the truth.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from statistics import NormalDist

import numpy as np
import numpy.typing as npt

from roomba_dsl.errors import TripLogError
from roomba_dsl.localize.bayes import ACTIONS, normalize_rows
from roomba_dsl.localize.mark_rates import RATES, MarkFit, fit_mark_rates
from roomba_dsl.localize.profile import RobotProfile, profile_from_values
from roomba_dsl.localize.reliabilities import (
    TURNS,
    ExitLayout,
    Reliabilities,
    TableFit,
    fit_reliabilities,
    leave_one_out_ratio,
    table_of,
)
from roomba_dsl.localize.shape import log_likelihoods
from roomba_dsl.localize.smoother import Expectation, Model, Sensing, Smoother, TripEvidence
from roomba_dsl.map.model import Action, Map, ReliabilityTable, Turn

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]

Segments = Sequence[tuple[Action | None, FloatArray]]
TripInput = tuple[str, Segments] | tuple[str, Segments, Sequence[int | None]]
"""A trip to calibrate on: where it came from (named in errors), its segments, and
optionally the tape mark read at the end of each (None: not read)."""

MIN_SEGMENTS = 2
"""A trip log needs a crossroad between two segments to say anything about turns."""
MIN_CROSSROADS = 20
"""Fewer crossroads in all leave every figure to its prior."""
MAX_UNMATCHED_SHARE = 0.5
"""A trip more than half of whose segments match no path was not driven on this map."""
PRIOR_STRENGTH = 20.0
"""Default pseudo-crossings pulling each crossroad's table toward the map's."""
MIN_OVERRIDE_CROSSINGS = 20.0
"""A crossroad's own table is written when it rests on at least this many crossings ..."""
OVERRIDE_LEVEL = 0.01
"""... and its counts reject the map's table (a likelihood-ratio test at this family-wise
level, split over every crossroad and action tested): an ordinary crossroad keeps the map's."""
TAU_BOUNDS_M = (0.01, 10.0)
"""A tau at its lower bound means the shapes never contradicted the smoothing: the data
cannot say how sharp, and a centimetre already turns 0.1 m of J into a factor e^10."""
GATE_MIN_M = 0.01
GATE_SLACK = 0.1
"""Log-likelihood (nats, over all segments) a lower gate may give up against the best."""
SPREAD_BOUNDS_DEG = (0.2, 89.0)
"""Within the profile's range (0, 90]; a spread of 90 degrees says nothing anyway."""
FLOOR_BOUNDS = (0.001, 0.5)
"""A floor at its lower bound: no rotation was an outlier; one in a thousand is kept, so
that a bump the logs never showed cannot rule out the truth."""
MIN_ROTATIONS = 10.0
"""Fewer measured rotations (expected, over the pair posteriors) keep the spread as it was."""
GOLDEN_STEPS = 40
SHAPE_GRID = 16
"""Points per axis of the coarse (log tau, log gate) grid the shape fit starts from."""


@dataclass(frozen=True, slots=True)
class CrossroadFigure:
    """One crossroad's p(turn | action) and whether the new map carries it."""

    crossroad: str
    action: Action
    p: tuple[float, ...]
    """In :data:`TURNS` order: its own estimate (shrunk toward the map's table)."""
    sd: tuple[float, ...]
    crossings: float
    """Expected crossings of this crossroad with this action the estimate rests on."""
    written: tuple[float, ...] | None
    """The override the new map gets (None: the map's table applies)."""
    reason: str


@dataclass(frozen=True, eq=False)
class Calibration:
    """What :func:`calibrate` found (see the module docstring)."""

    before: Sensing
    after: Sensing
    rotation_fitted: bool
    """False: too few rotations were measured; the spread and floor are the start's."""
    marks: MarkFit
    """The reading rates' last fit: each estimate, the readings it rests on and whether
    the profile gets it (``after.marks`` is what it gets)."""
    at_bounds: tuple[str, ...]
    """The sensing keys the fit left at a bound of their range (see the bounds)."""
    table: FloatArray
    """(A, T) the fitted p(turn | action) of the whole map."""
    table_sd: FloatArray
    crossings: FloatArray
    """(A,) expected crossings each action's figures rest on ..."""
    crossroads_used: IntArray
    """(A,) ... at how many crossroads (those with at least one expected crossing)."""
    figures: tuple[CrossroadFigure, ...]
    final: Model
    """The model as written: the fitted sensing, the table and the overrides kept."""
    log_likelihood_before: float
    log_likelihood_after: float
    history: tuple[float, ...]
    """The log-likelihood at each E-step of the fit."""
    segments: int
    crossroads: int
    rotations: int
    """Crossroads whose rotation was measured."""
    expectation: Expectation
    """The E-step of the final model (smoothed beliefs, counts)."""

    def profile(self, base: RobotProfile) -> RobotProfile:
        return self.after.applied(base)

    def map_table(self) -> ReliabilityTable:
        return table_of(self.table)

    def overrides(self) -> dict[str, dict[Action, dict[Turn, float]]]:
        """The per-crossroad columns the new map carries, by crossroad and action."""
        out: dict[str, dict[Action, dict[Turn, float]]] = {}
        for f in self.figures:
            if f.written is not None:
                out.setdefault(f.crossroad, {})[f.action] = dict(zip(TURNS, f.written, strict=True))
        return out


def calibrate(
    the_map: Map,
    profile: RobotProfile,
    trips: Sequence[TripInput],
    *,
    prior_strength: float = PRIOR_STRENGTH,
    max_iterations: int = 100,
    tolerance: float = 1e-4,
    progress: Callable[[int, float], None] | None = None,
) -> Calibration:
    """Fit the sensing profile and the reliabilities to ``trips`` by EM.

    Args:
        profile: where the fit starts (its other keys are kept as they are).
        trips: ``(source, segments)`` per trip log; ``segments`` as
            :func:`~roomba_dsl.localize.bayes.run_trip` takes them.
        prior_strength: pseudo-crossings pulling a crossroad's table to the map's.
        tolerance: stop when an iteration gains less log-likelihood than this per crossroad.
        progress: called after each E-step with its number and log-likelihood.
    Raises:
        TripLogError: a trip too short or not of this map (see :func:`measure_trips`).
    """
    smoother = Smoother.build(the_map, profile)
    evidence = measure_trips(smoother, trips)
    start = Model(Sensing.of(profile), Reliabilities.of_map(the_map, smoother.layout.crossroads))
    crossroads = sum(e.size - 1 for e in evidence)
    model = start
    history: list[float] = []
    fit: TableFit | None = None
    rotation_fitted = False
    marks: MarkFit | None = None
    for _ in range(max_iterations):
        expectation = smoother.expect(model, evidence)
        gain = expectation.log_likelihood - history[-1] if history else math.inf
        history.append(expectation.log_likelihood)
        if progress:
            progress(len(history), expectation.log_likelihood)
        if abs(gain) < tolerance * crossroads:
            break
        model, fit, rotation_fitted, marks = _maximize(
            smoother, model, start, expectation, evidence, prior_strength
        )
    if fit is None or marks is None:  # pragma: no cover - max_iterations < 1
        raise ValueError("max_iterations must be at least 1")
    fit, figures = _decide(smoother.layout, expectation, model, start, prior_strength)
    written = _written(smoother.layout, fit, figures)
    final = Model(replace(model.sensing, marks=marks.written()), written)
    after = smoother.expect(final, evidence)
    _check_finite(model.sensing, fit)
    return Calibration(
        before=start.sensing,
        after=final.sensing,
        rotation_fitted=rotation_fitted,
        marks=marks,
        at_bounds=_at_bounds(model.sensing),
        table=fit.reliabilities.table,
        table_sd=fit.table_sd,
        crossings=fit.pooled_crossings,
        crossroads_used=fit.pooled_crossroads,
        figures=figures,
        final=final,
        log_likelihood_before=history[0],
        log_likelihood_after=after.log_likelihood,
        history=tuple(history),
        segments=sum(e.size for e in evidence),
        crossroads=crossroads,
        rotations=int(sum(np.count_nonzero(np.isfinite(e.rotations_rad)) for e in evidence)),
        expectation=after,
    )


def measure_trips(smoother: Smoother, trips: Sequence[TripInput]) -> tuple[TripEvidence, ...]:
    """Every trip's evidence.

    Raises:
        TripLogError: a trip too short to calibrate on, or one that does not fit the
            map (most segments match no directed path); every such trip is named,
            with what is missing, in one message.
    """
    problems: list[str] = []
    out: list[TripEvidence] = []
    for trip in trips:
        source, segments = trip[0], trip[1]
        if len(segments) < MIN_SEGMENTS:
            problems.append(
                f"{source}: {len(segments)} segment{'' if len(segments) == 1 else 's'}; "
                "calibrate needs at least "
                f"{MIN_SEGMENTS} in a trip log (what it counts is the turn at the "
                "crossroad between two segments)"
            )
            continue
        evidence = smoother.evidence(source, segments, trip[2] if len(trip) == 3 else None)
        problem = _mismatch(smoother, evidence)
        if problem:
            problems.append(problem)
        out.append(evidence)
    crossroads = sum(e.size - 1 for e in out)
    if not problems and crossroads < MIN_CROSSROADS:
        names = ", ".join(trip[0] for trip in trips)
        problems.append(
            f"{names}: {crossroads} crossroads between segments in all; calibrate "
            f"needs at least {MIN_CROSSROADS} (more trip logs, or longer ones)"
        )
    if problems:
        raise TripLogError("\n".join(problems))
    return tuple(out)


def _mismatch(smoother: Smoother, evidence: TripEvidence) -> str | None:
    gate = smoother.localizer.params.gate_m
    unmatched = int(np.count_nonzero(np.min(evidence.shape_costs_m, axis=1) > gate))
    if unmatched <= MAX_UNMATCHED_SHARE * evidence.size:
        return None
    return (
        f"{evidence.source}: {unmatched} of {evidence.size} segments match no directed "
        f"path of map {smoother.the_map.name!r} (J above gate_m {gate:g} m against every "
        "path): was it driven on another map, or is its odometry broken? (if the map is "
        "right, start from a profile with a larger gate_m)"
    )


def _maximize(
    smoother: Smoother,
    model: Model,
    start: Model,
    expectation: Expectation,
    evidence: Sequence[TripEvidence],
    prior_strength: float,
) -> tuple[Model, TableFit, bool, MarkFit]:
    fit = fit_reliabilities(
        smoother.layout,
        expectation.turn_counts,
        model.reliabilities,
        start.reliabilities,
        prior_strength,
    )
    tau, gate = fit_shape(smoother, model.sensing, evidence, expectation.smoothed)
    spread, floor, fitted = fit_rotation(
        model.sensing, expectation.rotation_error_rad, expectation.rotation_weight
    )
    marks = fit_mark_rates(expectation.mark_counts, model.sensing.marks, start.sensing.marks)
    sensing = Sensing(tau, gate, spread, floor, marks.marks)
    return Model(sensing, fit.reliabilities), fit, fitted, marks


def fit_shape(
    smoother: Smoother,
    sensing: Sensing,
    trips: Sequence[TripEvidence],
    smoothed: Sequence[FloatArray],
) -> tuple[float, float]:
    """``(tau_m, gate_m)`` maximising the expected log shape posterior of the segments."""
    costs = np.concatenate([e.shape_costs_m for e in trips])
    belief = np.concatenate(list(smoothed)) @ smoother.shape_onehot
    finite = np.all(np.isfinite(costs), axis=1)
    costs, belief = costs[finite], belief[finite]
    if not costs.size:
        return sensing.tau_m, sensing.gate_m
    log_count = np.log(smoother.shape_onehot.sum(axis=0))

    def objective(tau_m: float, gate_m: float) -> float:
        log_l = log_likelihoods(costs, tau_m, gate_m)
        _, totals = normalize_rows(log_l + log_count)
        return float(np.sum(belief * log_l) - np.sum(totals))

    # The objective can have two modes (a sharp likelihood with a low floor, a soft one
    # with a high floor): a coarse grid over both finds the better, golden sections
    # between the grid's neighbours refine it.
    top = max(float(np.max(costs)) + GATE_MIN_M, 2 * GATE_MIN_M)  # above every J: no floor
    taus = np.geomspace(*TAU_BOUNDS_M, SHAPE_GRID)
    gates = np.geomspace(GATE_MIN_M, top, SHAPE_GRID)
    scores = np.array([[objective(t, g) for g in gates] for t in taus])
    i, j = (int(k) for k in np.unravel_index(int(np.argmax(scores)), scores.shape))
    tau, gate = float(taus[i]), float(gates[j])
    tau_low, tau_high = (math.log(taus[k]) for k in (max(i - 1, 0), min(i + 1, SHAPE_GRID - 1)))
    gate_low, gate_high = (float(gates[k]) for k in (max(j - 1, 0), min(j + 1, SHAPE_GRID - 1)))
    for _ in range(2):
        tau = math.exp(_golden(functools.partial(_at_log_tau, objective, gate), tau_low, tau_high))
        gate = _golden(functools.partial(objective, tau), gate_low, gate_high)
    # Where no J lies between two gates the data cannot tell them apart: take the
    # lowest gate as good as the best, the floor that protects soonest.
    return tau, _lowest_as_good(functools.partial(objective, tau), gate_low, gate, GATE_SLACK)


def _at_log_tau(objective: Callable[[float, float], float], gate_m: float, log_tau: float) -> float:
    return objective(math.exp(log_tau), gate_m)


def fit_rotation(
    sensing: Sensing, errors_rad: FloatArray, weights: FloatArray
) -> tuple[float, float, bool]:
    """``(turn_spread_deg, turn_floor, fitted)``: one EM step of the rotation mixture;
    the old values (``fitted`` False) where too few rotations were measured."""
    total = float(np.sum(weights))
    if total < MIN_ROTATIONS:
        return sensing.turn_spread_deg, sensing.turn_floor, False
    spread, floor = math.radians(sensing.turn_spread_deg), sensing.turn_floor
    z = errors_rad / spread
    core = (1 - floor) * np.exp(-0.5 * z * z) / (spread * math.sqrt(2 * math.pi))
    flat = floor / (2 * math.pi)
    outlier = flat / (core + flat)
    inlier = weights * (1 - outlier)
    spread_new = math.sqrt(
        float(np.sum(inlier * errors_rad**2)) / max(float(np.sum(inlier)), 1e-300)
    )
    low, high = SPREAD_BOUNDS_DEG
    return (
        min(max(math.degrees(spread_new), low), high),
        min(max(float(np.sum(weights * outlier)) / total, FLOOR_BOUNDS[0]), FLOOR_BOUNDS[1]),
        True,
    )


def _lowest_as_good(f: Callable[[float], float], low: float, best: float, slack: float) -> float:
    """The lowest ``x`` in ``[low, best]`` with ``f(x) >= f(best) - slack`` (bisection;
    ``f`` rises toward ``best``)."""
    target = f(best) - slack
    if f(low) >= target:
        return low
    a, b = low, best
    for _ in range(GOLDEN_STEPS):
        middle = 0.5 * (a + b)
        if f(middle) >= target:
            b = middle
        else:
            a = middle
    return b


def _golden(f: Callable[[float], float], low: float, high: float) -> float:
    """The maximiser of a unimodal ``f`` on ``[low, high]`` by golden-section search."""
    ratio = (math.sqrt(5) - 1) / 2
    a, b = low, high
    c, d = b - ratio * (b - a), a + ratio * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(GOLDEN_STEPS):
        if fc >= fd:
            b, d, fd = d, c, fc
            c = b - ratio * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + ratio * (b - a)
            fd = f(d)
    return c if fc >= fd else d


def _decide(
    layout: ExitLayout,
    expectation: Expectation,
    model: Model,
    start: Model,
    prior_strength: float,
) -> tuple[TableFit, tuple[CrossroadFigure, ...]]:
    """The final tables and which crossroads get columns of their own: those whose
    crossings reject the map's table fitted without them; the map's table is then
    fitted on the other crossroads."""
    counts, tables = expectation.turn_counts, model.reliabilities
    fit = fit_reliabilities(layout, counts, tables, start.reliabilities, prior_strength)
    enough = fit.crossings >= MIN_OVERRIDE_CROSSINGS
    candidates = [int(c) for c in np.flatnonzero(enough.any(axis=1))]
    ratio = leave_one_out_ratio(layout, counts, tables, start.reliabilities, candidates)
    dof = np.count_nonzero(layout.turns_at(), axis=1) - 1
    level = OVERRIDE_LEVEL / max(1, int(np.count_nonzero(enough)))
    threshold = np.array([_chi2_quantile(1.0 - level, int(k)) if k > 0 else math.inf for k in dof])
    differs = enough & (2.0 * ratio > threshold[:, None])
    had = ~np.all(np.isclose(start.reliabilities.at, start.reliabilities.table[None]), axis=2)
    own = differs | (had & ~enough)
    if own.any():
        fit = fit_reliabilities(
            layout, counts, tables, start.reliabilities, prior_strength, pooled=~own
        )
    return fit, _figures(layout, fit, start.reliabilities, differs)


def _figures(
    layout: ExitLayout, fit: TableFit, start: Reliabilities, differs: npt.NDArray[np.bool_]
) -> tuple[CrossroadFigure, ...]:
    """Each crossroad and action: its estimate, and what the new map does with it."""
    out = []
    for c, name in enumerate(layout.crossroads):
        for a, action in enumerate(ACTIONS):
            p, n = fit.reliabilities.at[c, a], float(fit.crossings[c, a])
            had = not np.allclose(start.at[c, a], start.table[a])
            written: FloatArray | None = None
            if differs[c, a]:
                written, reason = p, "differs from the map's table"
            elif had and n < MIN_OVERRIDE_CROSSINGS:
                written, reason = start.at[c, a], "kept from the map: too few crossings to refit"
            elif had:
                reason = "the map's override dropped: its crossings agree with the table"
            elif n < MIN_OVERRIDE_CROSSINGS:
                reason = "too few crossings for a table of its own"
            else:
                reason = "agrees with the map's table"
            out.append(
                CrossroadFigure(
                    name,
                    action,
                    tuple(float(v) for v in p),
                    tuple(float(v) for v in fit.at_sd[c, a]),
                    n,
                    None if written is None else tuple(float(v) for v in written),
                    reason,
                )
            )
    return tuple(out)


def _chi2_quantile(q: float, dof: int) -> float:
    """The chi-square quantile: exact for 1 and 2 degrees of freedom, Wilson-Hilferty above."""
    if dof == 1:
        return NormalDist().inv_cdf(0.5 + q / 2) ** 2
    if dof == 2:
        return -2.0 * math.log(1.0 - q)
    z = NormalDist().inv_cdf(q)
    k = float(dof)
    return k * (1 - 2 / (9 * k) + z * math.sqrt(2 / (9 * k))) ** 3


def _written(
    layout: ExitLayout, fit: TableFit, figures: Sequence[CrossroadFigure]
) -> Reliabilities:
    table = fit.reliabilities.table
    at = np.repeat(table[None], len(layout.crossroads), axis=0)
    where = {name: c for c, name in enumerate(layout.crossroads)}
    for f in figures:
        if f.written is not None:
            at[where[f.crossroad], ACTIONS.index(f.action)] = f.written
    return Reliabilities(table, at)


def _at_bounds(sensing: Sensing) -> tuple[str, ...]:
    bounds = {
        "tau_m": (sensing.tau_m, TAU_BOUNDS_M),
        "turn_spread_deg": (sensing.turn_spread_deg, SPREAD_BOUNDS_DEG),
        "turn_floor": (sensing.turn_floor, FLOOR_BOUNDS),
    }
    return tuple(
        f"{key} at its {'lower' if math.isclose(value, low, rel_tol=1e-6) else 'upper'} bound"
        for key, (value, (low, high)) in bounds.items()
        if math.isclose(value, low, rel_tol=1e-6) or math.isclose(value, high, rel_tol=1e-6)
    )


def _check_finite(sensing: Sensing, fit: TableFit) -> None:
    """A bug guard: never a profile of NaNs, nor one the profile loader would refuse."""
    values = {
        key: getattr(sensing, key) for key in ("tau_m", "gate_m", "turn_spread_deg", "turn_floor")
    }
    rates = {key: getattr(sensing.marks, key) for key in RATES}
    finite = all(math.isfinite(v) for v in [*values.values(), *rates.values()])
    if not (finite and np.all(np.isfinite(fit.reliabilities.at))):
        raise ValueError(f"calibration produced a non-finite value: {sensing}")
    profile_from_values("calibrated", {"localization": values, "marks": rates})  # range checks

"""Forward-backward over directed paths: trip logs ▶ smoothed beliefs and expected turns.

Stage: the E-step of :mod:`roomba_dsl.localize.calibrate`, beside the filter
(:mod:`roomba_dsl.localize.bayes`). Input: a map, a robot profile, trips (the commanded
action and the odometry of each segment, the tape mark read at its end where one was;
no truth) and a :class:`Model` (sensing values and reliabilities); output: an
:class:`Expectation`: the data's log-likelihood, each segment's smoothed belief over
directed paths, the expected counts of (arrival, action, real turn), the rotation
errors with their weights and the expected (true mark, read) counts. Pure (numpy).

The model is the filter's:

- transitions: the Localizer's reverse tables of :meth:`Map.exits`
  (:func:`~roomba_dsl.localize.bayes.build_transitions`, from the map rebuilt with the
  model's reliabilities) with the kidnap mixture, applied by
  :func:`~roomba_dsl.localize.bayes.predict_rows`;
- turn evidence (:mod:`roomba_dsl.localize.turns`): at a crossroad whose rotation was
  measured, each transition is weighted by p(rotation | arrived on p, left on q); a
  kidnapped move by the uniform 1 / 2 pi;
- stripe evidence (:func:`~roomba_dsl.localize.marks.stripe_log_likelihood`): where a
  segment's log records the mark read, p(read | ``Map.arrival_mark`` of each path);
- shape evidence (:func:`~roomba_dsl.localize.shape.log_likelihoods` of each segment's
  J). That likelihood is not a density of the segment, so it enters as a *scaled
  likelihood* (as hybrid HMMs use a classifier's output): normalised over the directed
  paths and multiplied by N, p(path | this segment alone) / p(path). The data's
  log-likelihood is then finite for every tau and gate and tells them apart: it rewards
  a sharp shape likelihood exactly as far as the transitions and turns bear it out. The
  filter's beliefs are the same either way (a constant per segment cancels).

All trips run in step, a row each; a trip's steps past its end are padding. Memory:
a few ``(longest trip, trips, directed paths)`` arrays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from roomba_dsl.localize.bayes import (
    ACTIONS,
    Localizer,
    build_transitions,
    normalize_rows,
    predict_rows,
    uniform,
)
from roomba_dsl.localize.marks import stripe_log_likelihood
from roomba_dsl.localize.profile import MarkParams, RobotProfile
from roomba_dsl.localize.reliabilities import TURNS, ExitLayout, Reliabilities
from roomba_dsl.localize.shape import Resampled, log_likelihoods
from roomba_dsl.localize.turns import RotationLikelihood, TurnGeometry, trip_rotations
from roomba_dsl.map.model import Action, Map

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
LOG_2PI = math.log(2 * math.pi)
NOMINAL_DECIMALS = 9
"""Nominal rotations equal to a nanoradian are one."""


@dataclass(frozen=True, slots=True)
class Sensing:
    """The profile keys calibration fits (see :class:`LocalizationParams`)."""

    tau_m: float
    gate_m: float
    turn_spread_deg: float
    turn_floor: float
    marks: MarkParams
    """How tape marks read (calibration fits ``miss_p``, ``miscount_p``, ``false_p``)."""

    @classmethod
    def of(cls, profile: RobotProfile) -> Sensing:
        params = profile.localization
        return cls(
            params.tau_m, params.gate_m, params.turn_spread_deg, params.turn_floor, profile.marks
        )

    def applied(self, profile: RobotProfile) -> RobotProfile:
        """``profile`` with these values."""
        params = replace(
            profile.localization,
            tau_m=self.tau_m,
            gate_m=self.gate_m,
            turn_spread_deg=self.turn_spread_deg,
            turn_floor=self.turn_floor,
        )
        return replace(profile, localization=params, marks=self.marks)

    @property
    def rotation(self) -> RotationLikelihood:
        return RotationLikelihood(math.radians(self.turn_spread_deg), self.turn_floor)


@dataclass(frozen=True, slots=True)
class Model:
    """Everything EM varies."""

    sensing: Sensing
    reliabilities: Reliabilities


@dataclass(frozen=True, eq=False)
class TripEvidence:
    """What one trip log says, measured once: the parts EM does not change."""

    source: str
    actions: IntArray
    """(K,) index into :data:`ACTIONS` of the action before each segment; -1 for the first."""
    shape_costs_m: FloatArray
    """(K, U) J of each segment against each distinct shape of the bank."""
    rotations_rad: FloatArray
    """(K,) the rotation measured where each segment began; NaN where it cannot be."""
    stripes: IntArray
    """(K,) the tape mark read at the crossroad each segment reached; -1: not read."""

    @property
    def size(self) -> int:
        return int(self.actions.shape[0])


@dataclass(frozen=True, eq=False)
class Expectation:
    """The E-step's result for one model."""

    log_likelihood: float
    trip_log_likelihood: FloatArray
    """(trips,) each trip's share of ``log_likelihood``."""
    smoothed: tuple[FloatArray, ...]
    """Per trip ``(K, N)``: p(segment k drove path x | the whole trip)."""
    turn_counts: FloatArray
    """(N, A, T) expected crossings by arrival path, commanded action and real turn."""
    rotation_error_rad: FloatArray
    """(M,) measured minus nominal rotation of each (crossroad, arrival, departure) ..."""
    rotation_weight: FloatArray
    """(M,) ... and its pair posterior."""
    mark_counts: FloatArray
    """(S + 1, S + 1) expected arrivals read, by the arrival's true stripe count (rows,
    ``Map.arrival_mark`` of the smoothed path) and the count read (columns, clipped to
    the ``max_stripes`` S of the model)."""


@dataclass(frozen=True, eq=False)
class _Tables:
    """One model's transitions, each entry with its turn and nominal rotation."""

    src: IntArray
    """(A, N, W) as :class:`~roomba_dsl.localize.bayes.Transitions`, stacked by action."""
    prob: FloatArray
    turn: IntArray
    """(A, N, W) index into :data:`TURNS` of the turn each entry makes."""
    nominal: IntArray
    """(A, N, W) the map's rotation of each entry (arrived on src, leaving on the state),
    as an index into ``nominal_rad``: a map has few distinct rotations (a grid's are
    quarter turns), so each measured rotation is compared with those alone."""
    nominal_rad: FloatArray
    """(V,) the distinct nominal rotations."""


@dataclass(frozen=True, eq=False)
class Smoother:
    """The model over one map, built once: the filter's states, tables and reference
    bank, the map's turn geometry and exits."""

    the_map: Map
    localizer: Localizer
    geometry: TurnGeometry
    layout: ExitLayout
    shape_onehot: FloatArray
    """(N, U) 1 where directed path ``i`` has bank shape ``u``."""
    arrival_marks: IntArray
    """(N,) the stripes seen arriving on each directed path (0: no mark)."""

    @classmethod
    def build(cls, the_map: Map, profile: RobotProfile) -> Smoother:
        localizer = Localizer.build(the_map, profile)
        names = localizer.names
        layout = ExitLayout.build(the_map, names, localizer.crossroads)
        shape_of = localizer.bank.shape_of
        onehot = np.zeros((len(names), int(shape_of.max()) + 1))
        onehot[np.arange(len(names)), shape_of] = 1.0
        marks = np.array([the_map.arrival_mark(name) for name in names], dtype=np.intp)
        geometry = TurnGeometry.build(the_map, names)
        return cls(the_map, localizer, geometry, layout, onehot, marks)

    @property
    def crossroads(self) -> tuple[str, ...]:
        return self.localizer.crossroads

    def evidence(
        self,
        source: str,
        segments: Sequence[tuple[Action | None, FloatArray]],
        stripes: Sequence[int | None] | None = None,
    ) -> TripEvidence:
        """What a trip's segments say, measured once (J per shape, rotations, and the
        tape mark read at the end of each, ``stripes``: None where none was read).

        Raises:
            ValueError: not one reading per segment.
        """
        if stripes is not None and len(stripes) != len(segments):
            raise ValueError("one stripe reading (or None) per segment")
        read = (
            [-1] * len(segments) if stripes is None else [-1 if k is None else k for k in stripes]
        )
        points = self.localizer.bank.points
        parts = [Resampled.of(s[None, :, 1], s[None, :, 2], points) for _, s in segments]
        costs = self.localizer.measure_resampled(Resampled.concatenate(parts)).shape_costs_m
        rotations = trip_rotations([s for _, s in segments])
        return TripEvidence(
            source=source,
            actions=np.array([-1 if a is None else ACTIONS.index(a) for a, _ in segments]),
            shape_costs_m=costs,
            rotations_rad=np.array([math.nan if r is None else r for r in rotations]),
            stripes=np.array(read, dtype=np.intp),
        )

    def tables(self, reliabilities: Reliabilities) -> _Tables:
        """The transitions of ``reliabilities``, as the filter builds them from a map."""
        built = build_transitions(
            reliabilities.on(self.the_map, self.crossroads), self.localizer.names
        )
        src = np.stack([built[a].src for a in ACTIONS])
        prob = np.stack([built[a].prob for a in ACTIONS])
        dst = np.broadcast_to(np.arange(src.shape[1])[None, :, None], src.shape)
        turn = np.argmax(self.layout.depart[src] == dst[..., None], axis=-1)
        nominal = self.geometry.nominal_rad(src, dst)
        values, index = np.unique(np.round(nominal, NOMINAL_DECIMALS), return_inverse=True)
        return _Tables(src, prob, turn, index.reshape(nominal.shape), values)

    def scaled_shape(self, sensing: Sensing, evidence: TripEvidence) -> FloatArray:
        """(K, N) log of N p(path | segment alone): the scaled shape likelihood."""
        per_shape = log_likelihoods(evidence.shape_costs_m, sensing.tau_m, sensing.gate_m)
        log_n = math.log(self.localizer.size)
        counts = self.shape_onehot.sum(axis=0)
        _, totals = normalize_rows(per_shape + np.log(counts))
        scaled: FloatArray = (per_shape - totals[:, None] + log_n)[:, self.localizer.bank.shape_of]
        return scaled

    def stripe_terms(self, marks: MarkParams, evidence: TripEvidence) -> FloatArray:
        """(K, N) log p(the mark read | arriving on each path); 0 where none was read."""
        truth = np.minimum(self.arrival_marks, marks.max_stripes)
        by_read = np.stack(
            [stripe_log_likelihood(k, truth, marks) for k in range(marks.max_stripes + 1)]
        )
        read = evidence.stripes
        terms: FloatArray = np.where(
            (read >= 0)[:, None], by_read[np.clip(read, 0, marks.max_stripes)], 0.0
        )
        return terms

    def mark_counts(
        self, marks: MarkParams, trips: Sequence[TripEvidence], smoothed: Sequence[FloatArray]
    ) -> FloatArray:
        """Expected arrivals by (true stripes, stripes read) under the smoothed beliefs."""
        most = marks.max_stripes
        onehot = np.zeros((self.localizer.size, most + 1))
        onehot[np.arange(self.localizer.size), np.minimum(self.arrival_marks, most)] = 1.0
        counts = np.zeros((most + 1, most + 1))
        for e, p in zip(trips, smoothed, strict=True):
            read = np.flatnonzero(e.stripes >= 0)
            if read.size:
                truth = p[read] @ onehot  # (readings, most + 1)
                columns = np.minimum(e.stripes[read], most)
                np.add.at(counts.T, columns, truth)
        return counts

    def expect(self, model: Model, trips: Sequence[TripEvidence]) -> Expectation:
        """The E-step: scaled forward-backward over every trip at once."""
        steps = self._steps(model, trips)
        alpha, log_c = steps.forward()
        beta = steps.backward(log_c)
        counts, errors, weights = steps.pairs(alpha, beta, log_c)
        measured = np.isfinite(steps.rotations)
        measured[0] = False  # the first segment's rotation is no evidence of a turn
        per_trip = log_c.sum(axis=0) - LOG_2PI * measured.sum(axis=0)
        n = self.localizer.size
        smoothed = np.exp(normalize_rows((alpha + beta).reshape(-1, n))[0]).reshape(alpha.shape)
        beliefs = tuple(smoothed[: e.size, k] for k, e in enumerate(trips))
        return Expectation(
            log_likelihood=float(per_trip.sum()),
            trip_log_likelihood=per_trip,
            smoothed=beliefs,
            turn_counts=counts.reshape(n, len(ACTIONS), len(TURNS)),
            rotation_error_rad=errors,
            rotation_weight=weights,
            mark_counts=self.mark_counts(model.sensing.marks, trips, beliefs),
        )

    def filtered(self, model: Model, trips: Sequence[TripEvidence]) -> tuple[FloatArray, ...]:
        """Per trip ``(K, N)``: the filter's belief after each segment under ``model``,
        turn evidence included (the forward pass alone)."""
        alpha, _ = self._steps(model, trips).forward()
        return tuple(np.exp(alpha[: e.size, k]) for k, e in enumerate(trips))

    def _steps(self, model: Model, trips: Sequence[TripEvidence]) -> _Steps:
        lengths = np.array([e.size for e in trips])
        steps, n = int(lengths.max()), self.localizer.size
        emit = np.zeros((steps, len(trips), n))
        actions = np.full((steps, len(trips)), -1, dtype=np.intp)
        rotations = np.full((steps, len(trips)), math.nan)
        for k, e in enumerate(trips):
            emit[: e.size, k] = self.scaled_shape(model.sensing, e)
            emit[: e.size, k] += self.stripe_terms(model.sensing.marks, e)
            actions[: e.size, k] = e.actions
            rotations[: e.size, k] = e.rotations_rad
        return _Steps(
            self.tables(model.reliabilities),
            emit,
            actions,
            rotations,
            lengths,
            model.sensing.rotation,
            self.localizer.params.kidnap_p,
        )


def _wrap(angle_rad: FloatArray) -> FloatArray:
    return np.asarray((angle_rad + math.pi) % (2 * math.pi) - math.pi)


@dataclass(frozen=True, eq=False)
class _Steps:
    """The trips of one E-step, step-aligned: row ``k`` of each array is trip ``k``
    (``(T, K, ...)``; a trip's steps past its length are padding)."""

    tables: _Tables
    emit: FloatArray
    """(T, K, N) each segment's evidence: scaled shape log-likelihoods plus the stripe
    reading's log-likelihood where a mark was read."""
    actions: IntArray
    rotations: FloatArray
    lengths: IntArray
    rotation: RotationLikelihood
    kidnap_p: float

    def step(self, t: int, rows: IntArray) -> tuple[IntArray, FloatArray]:
        """The transitions into step ``t`` of ``rows``: sources and probabilities, each
        weighted by 2 pi p(measured rotation) where the rotation was measured (2 pi: the
        kidnap mixture's share then has the uniform density 1 / 2 pi implicitly)."""
        a = self.actions[t, rows]
        src, prob = self.tables.src[a], self.tables.prob[a]
        theta = self.rotations[t, rows]
        measured = np.flatnonzero(np.isfinite(theta))
        if measured.size:
            prob = prob.copy()
            # log_likelihood(0, nominal - theta) is the density of theta about nominal.
            offset = self.tables.nominal_rad[None, :] - theta[measured, None]
            density = 2 * math.pi * np.exp(self.rotation.log_likelihood(0.0, offset))
            kinds = self.tables.nominal[a[measured]]
            prob[measured] *= np.take_along_axis(
                density, kinds.reshape(measured.size, -1), axis=1
            ).reshape(kinds.shape)
        return src, prob

    def forward(self) -> tuple[FloatArray, FloatArray]:
        """Normalised forward beliefs ``(T, K, N)`` (logs) and each step's log normaliser."""
        steps, trips, n = self.emit.shape
        alpha = np.full((steps, trips, n), -math.inf)
        log_c = np.zeros((steps, trips))
        alpha[0], log_c[0] = normalize_rows(uniform(n)[None, :] + self.emit[0])
        for t in range(1, steps):
            rows = np.flatnonzero(self.lengths > t)
            src, prob = self.step(t, rows)
            prior = predict_rows(alpha[t - 1, rows], src, prob, self.kidnap_p)
            alpha[t, rows], log_c[t, rows] = normalize_rows(prior + self.emit[t, rows])
        return alpha, log_c

    def backward(self, log_c: FloatArray) -> FloatArray:
        """Backward messages ``(T, K, N)`` (logs), scaled by the forward normalisers."""
        steps, trips, n = self.emit.shape
        beta = np.zeros((steps, trips, n))
        for t in range(steps - 1, 0, -1):
            rows = np.flatnonzero(self.lengths > t)
            src, prob = self.step(t, rows)
            ahead = self.emit[t, rows] + beta[t, rows]
            peak = np.max(ahead, axis=1)
            v = np.exp(ahead - peak[:, None])
            # The reverse tables list each state's sources: scatter back onto them.
            flat = src + (np.arange(rows.size) * n)[:, None, None]
            weights = (prob * v[:, :, None]).ravel()
            scattered = np.bincount(flat.ravel(), weights, minlength=rows.size * n)
            back = scattered.reshape(rows.size, n) * (1.0 - self.kidnap_p)
            back += (self.kidnap_p / n) * np.sum(v, axis=1)[:, None]
            with np.errstate(divide="ignore"):  # 0 only without kidnapping: impossible
                beta[t - 1, rows] = np.log(back) + (peak - log_c[t, rows])[:, None]
        return beta

    def pairs(
        self, alpha: FloatArray, beta: FloatArray, log_c: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Pair posteriors over the real transitions (the kidnap share left out), as
        ``(N * A * T,)`` expected counts by (arrival, action, turn), and the rotation
        errors of measured crossroads with their weights."""
        steps, _, n = self.emit.shape
        cells = len(ACTIONS) * len(TURNS)
        counts = np.zeros(n * cells)
        errors: list[FloatArray] = []
        weights: list[FloatArray] = []
        keep_real = math.log1p(-self.kidnap_p)
        for t in range(1, steps):
            rows = np.flatnonzero(self.lengths > t)
            src, prob = self.step(t, rows)
            a = self.actions[t, rows]
            before = np.take_along_axis(alpha[t - 1, rows], src.reshape(rows.size, -1), axis=1)
            after = self.emit[t, rows] + beta[t, rows] - log_c[t, rows][:, None]
            with np.errstate(divide="ignore"):  # padding has probability 0
                log_xi = before.reshape(src.shape) + np.log(prob) + after[:, :, None]
            xi = np.exp(log_xi + keep_real)
            cell = src * cells + (a[:, None, None] * len(TURNS) + self.tables.turn[a])
            counts += np.bincount(cell.ravel(), xi.ravel(), minlength=n * cells)
            theta = self.rotations[t, rows]
            measured = np.flatnonzero(np.isfinite(theta))
            if measured.size:
                kinds = self.tables.nominal[a[measured]]
                per_kind = _wrap(theta[measured, None] - self.tables.nominal_rad[None, :])
                flat = kinds.reshape(measured.size, -1)
                error = np.take_along_axis(per_kind, flat, axis=1).reshape(kinds.shape)
                mass = xi[measured]
                real = mass > 1e-12
                errors.append(error[real])
                weights.append(mass[real])
        if not errors:
            return counts, np.zeros(0), np.zeros(0)
        return counts, np.concatenate(errors), np.concatenate(weights)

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

``eps`` (the profile's ``kidnap_p``, 2 %) is the probability of being somewhere
unexpected: a robot picked up and put down elsewhere, or a crossroad missed. It keeps
every state's prior above ``eps / N``, so a kidnapped robot is found again within a few
crossroads, at a small cost in confidence (shared/LOCALIZATION.md: recovery within two
steps rose from 84 % to 99-100 % in simulation).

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
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
import numpy.typing as npt

from roomba_dsl.localize.profile import LocalizationParams, RobotProfile
from roomba_dsl.localize.shape import ReferenceBank, log_likelihoods, shape_costs
from roomba_dsl.map.model import Action, Map

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]


@dataclass(frozen=True, eq=False)
class Transitions:
    """Reverse transitions of one action: for each state, where it can be entered from.

    ``p(dst = q | src = src[q, w], action) = prob[q, w]``; padding has ``prob == 0``.
    """

    src: IntArray
    prob: FloatArray


def build_transitions(map_: Map, names: tuple[str, ...]) -> Mapping[Action, Transitions]:
    """The reverse transition table of every action, from :meth:`Map.exits`."""
    index = {name: i for i, name in enumerate(names)}
    out: dict[Action, Transitions] = {}
    for action in Action:
        incoming: list[list[tuple[int, float]]] = [[] for _ in names]
        for i, name in enumerate(names):
            for ex in map_.exits(name, action):
                if ex.p > 0.0:
                    incoming[index[ex.depart_on.name]].append((i, ex.p))
        width = max(1, max(len(row) for row in incoming))
        src = np.zeros((len(names), width), dtype=np.intp)
        prob = np.zeros((len(names), width))
        for q, row in enumerate(incoming):
            for w, (i, p) in enumerate(row):
                src[q, w] = i
                prob[q, w] = p
        out[action] = Transitions(src, prob)
    return MappingProxyType(out)


# -- pure functions over log beliefs -------------------------------------------------


def logsumexp(log_values: FloatArray) -> float:
    """``log(sum(exp(v)))`` without overflow; ``-inf`` when every value is ``-inf``."""
    peak = float(np.max(log_values))
    if not math.isfinite(peak):  # all -inf: -inf; an inf or NaN entry: that
        return peak
    return peak + math.log(float(np.exp(log_values - peak).sum()))


def normalize(log_values: FloatArray) -> tuple[FloatArray, float]:
    """Shift log weights to sum to one; returns them and the log of their old sum.

    The peak is subtracted first, so large log values keep their precision. A vector
    without a finite entry comes back unchanged with a non-finite total; the caller
    decides (see :func:`correct`).
    """
    peak = float(np.max(log_values))
    if not math.isfinite(peak):
        return log_values, peak
    shifted = log_values - peak
    rest = math.log(float(np.exp(shifted).sum()))
    shifted -= rest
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
    peak = float(np.max(log_belief))
    if not math.isfinite(peak):  # no usable belief: start over (the caller sees `reset` later)
        return uniform(log_belief.shape[0])
    weights = np.exp(log_belief - peak)  # in (0, 1]; states below e^-745 of the peak are 0
    mass: FloatArray = (transitions.prob * weights[transitions.src]).sum(axis=1)
    prior: FloatArray
    if kidnap_p > 0.0:
        mass *= 1.0 - kidnap_p
        mass += kidnap_p * float(weights.sum()) / weights.shape[0]
        prior = np.log(mass)
    else:
        prior = np.full(mass.shape[0], -math.inf)
        np.log(mass, out=prior, where=mass > 0.0)
    prior += peak
    return prior


def correct(log_prior: FloatArray, log_likelihood: FloatArray) -> tuple[FloatArray, float, bool]:
    """Eq. 8-9: multiply by the likelihood and normalise.

    Returns:
        ``(log_posterior, log_evidence, reset)``: ``log_evidence`` is
        ``log sum_x L(z | x) p(x)`` (how well the measurement fitted the prediction);
        ``reset`` is True when the product had no finite entry, in which case the
        posterior is the likelihood alone (a uniform prior) and the evidence ``-inf``.
    """
    posterior, evidence = normalize(log_prior + log_likelihood)
    if math.isfinite(evidence):
        return posterior, evidence, False
    fallback = np.where(np.isfinite(log_likelihood), log_likelihood, -math.inf)
    posterior, total = normalize(fallback)
    if not math.isfinite(total):
        posterior = uniform(log_prior.shape[0])
    return posterior, -math.inf, True


def entropy_fraction(log_belief: FloatArray) -> float:
    """Entropy of the belief over ``log N``: 0 for certainty, 1 for uniform."""
    n = log_belief.shape[0]
    if n < 2:
        return 0.0
    p = np.exp(log_belief)
    finite = p > 0.0
    entropy = -float(np.dot(p[finite], log_belief[finite]))
    return max(0.0, entropy / math.log(n))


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
class Estimate:
    """The belief after one filter step and what to know about the step."""

    log_belief: FloatArray
    log_evidence: float
    unmatched: bool
    reset: bool
    entropy_fraction: float
    lost: bool


@dataclass(frozen=True, eq=False)
class Localizer:
    """The Bayes filter for one map: built once (:meth:`build`), then pure steps.

    State ``i`` is directed path ``names[i]``; beliefs are ``(N,)`` natural-log arrays.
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

    @classmethod
    def build(cls, map_: Map, profile: RobotProfile) -> Localizer:
        """Precompute the state order, reverse transitions and reference bank of ``map_``."""
        names = tuple(map_.directed_paths)
        index = {name: i for i, name in enumerate(names)}
        crossroads = tuple(map_.crossroads)
        where = {name: i for i, name in enumerate(crossroads)}
        destination = np.array(
            [where[map_.directed_paths[n].destination] for n in names], dtype=np.intp
        )
        starts: dict[str, tuple[int, ...]] = {
            c: tuple(index[dp.name] for dp in map_.departing(c)) for c in crossroads
        }
        for station, crossroad in map_.stations.items():
            starts.setdefault(station, starts[crossroad])
        for name in names:
            starts.setdefault(name, (index[name],))
        params = profile.localization
        return cls(
            names=names,
            index=MappingProxyType(index),
            crossroads=crossroads,
            destination=destination,
            transitions=build_transitions(map_, names),
            bank=ReferenceBank.build(map_, params.resample_points),
            params=params,
            _starts=MappingProxyType(starts),
        )

    @property
    def size(self) -> int:
        return len(self.names)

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
        chosen = self._starts[start]
        belief = np.full(self.size, -math.inf)
        belief[list(chosen)] = -math.log(len(chosen))
        return belief

    def is_start(self, name: str) -> bool:
        return name in self._starts

    # -- steps -----------------------------------------------------------------------

    def predict(self, log_belief: FloatArray, action: Action) -> FloatArray:
        """Eq. 7 for the commanded ``action`` (kidnap mixture included)."""
        return predict(log_belief, self.transitions[action], self.params.kidnap_p)

    def measure(self, samples: npt.ArrayLike) -> Measurement:
        """Shape-match a segment's odometry against every directed path.

        Args:
            samples: ``(n, 4)`` rows ``t, x, y, phi`` (or ``(n, 2)`` rows ``x, y``).
        """
        rows = np.asarray(samples, dtype=float)
        xy = rows[:, 1:3] if rows.ndim == 2 and rows.shape[1] >= 3 else rows.reshape(-1, 2)
        p = self.params
        # Per distinct shape, then expanded to the states (a grid has few shapes).
        costs = shape_costs(self.bank, xy, p.scale_min, p.scale_max)
        log_lik = log_likelihoods(costs, p.tau_m, p.gate_m)
        return Measurement(
            log_likelihood=log_lik[self.bank.shape_of],
            costs_m=costs[self.bank.shape_of],
            unmatched=bool(np.min(costs) > p.gate_m),
        )

    def correct(self, log_prior: FloatArray, measurement: Measurement) -> Estimate:
        """Eq. 8-9 with ``measurement``, and the step's report."""
        posterior, evidence, reset = correct(log_prior, measurement.log_likelihood)
        flat = entropy_fraction(posterior)
        return Estimate(
            log_belief=posterior,
            log_evidence=evidence,
            unmatched=measurement.unmatched,
            reset=reset,
            entropy_fraction=flat,
            lost=flat > self.params.lost_entropy_fraction,
        )

    def update(
        self, log_belief: FloatArray, action: Action | None, samples: npt.ArrayLike
    ) -> Estimate:
        """One crossroad: predict with ``action`` (None: no prediction, the first
        segment), then correct with the segment's ``samples``."""
        prior = log_belief if action is None else self.predict(log_belief, action)
        return self.correct(prior, self.measure(samples))

    # -- reading beliefs -------------------------------------------------------------

    def probabilities(self, log_belief: FloatArray) -> FloatArray:
        """The belief as probabilities over directed paths (sums to 1)."""
        p = np.exp(log_belief - np.max(log_belief))
        total: FloatArray = p / p.sum()
        return total

    def crossroad_probabilities(self, log_belief: FloatArray) -> FloatArray:
        """p(at crossroad c) = sum of the paths arriving there, in ``crossroads`` order."""
        counts = np.bincount(
            self.destination, weights=self.probabilities(log_belief), minlength=len(self.crossroads)
        )
        return np.asarray(counts, dtype=np.float64)

    def top(self, log_belief: FloatArray, k: int = 1) -> tuple[tuple[str, float], ...]:
        """The ``k`` most likely directed paths with their probabilities, best first."""
        return _top(self.names, self.probabilities(log_belief), k)

    def top_crossroads(self, log_belief: FloatArray, k: int = 1) -> tuple[tuple[str, float], ...]:
        """The ``k`` most likely crossroads with their probabilities, best first."""
        return _top(self.crossroads, self.crossroad_probabilities(log_belief), k)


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
    k = max(0, min(k, p.shape[0]))
    if k == 0:
        return ()
    best = np.argpartition(-p, k - 1)[:k] if k < p.shape[0] else np.arange(p.shape[0])
    order = best[np.lexsort((best, -p[best]))]  # ties: map order
    return tuple((names[i], float(p[i])) for i in order)

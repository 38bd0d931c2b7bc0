"""The tape marks' reading errors refitted: expected (true, read) counts ▶ new rates.

Stage: a part of calibration's M-step (:mod:`roomba_dsl.localize.calibrate`). Input:
the E-step's expected arrivals by true stripe count and count read
(:attr:`~roomba_dsl.localize.smoother.Expectation.mark_counts`), the rates they were
counted under and the profile's; output: :class:`MarkFit`, an estimate of ``miss_p``,
``miscount_p``, ``false_p`` each with the readings it rests on. Pure numpy.

Some cells of the reading model have two causes (a 1-stripe mark read 0: missed, or
seen and counted one fewer), so each cell's count is split over its causes
(:func:`~roomba_dsl.localize.marks.stripe_event_probabilities`, under the rates it was
counted with): one EM step of the reading model inside calibration's. Each rate is
then its share of the cases it decides, pulled toward the profile's value by
:data:`PRIOR_READINGS` pseudo-readings (a Beta prior), so that a reading the logs never
show (no false 1 in a few hundred arrivals) does not become impossible while EM runs.

What the new profile gets (:meth:`MarkFit.written`): the estimate where the readings
reject the profile's value (a likelihood-ratio test, family-wise level
:data:`LEVEL` over the three rates), else the profile's value exactly: logs without a
marked arrival, or too few readings to tell, keep what the profile says. Readings the
model gives no case (3 stripes where there is no mark) say nothing about the three
rates and are left out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from statistics import NormalDist

import numpy as np
import numpy.typing as npt

from roomba_dsl.localize.marks import Reading, stripe_event_probabilities, stripe_probabilities
from roomba_dsl.localize.profile import MarkParams

FloatArray = npt.NDArray[np.float64]

PRIOR_READINGS = 20.0
"""Pseudo-readings pulling each estimate toward the profile's rate."""
LEVEL = 0.01
"""Family-wise level of the tests that the readings differ from the profile's rates."""
RATES = ("miss_p", "miscount_p", "false_p")
"""The profile keys fitted, in the order :class:`MarkFit` reports them."""
DECIDED_BY = ("marked arrivals read", "marks seen", "unmarked arrivals read")
"""What the readings deciding each rate are, in :data:`RATES` order."""


@dataclass(frozen=True, slots=True)
class RateFigure:
    """One reading rate: the profile's, the estimate, and what the new profile gets."""

    key: str
    profile: float
    estimate: float
    sd: float
    """Binomial standard deviation of the estimate (ignores what is unknown about the
    path, as calibration's other figures do: a lower bound)."""
    readings: float
    """Expected readings that decide it ..."""
    decided_by: str
    """... what they are (see :data:`DECIDED_BY`) ..."""
    events: float
    """... and how many of them were this error."""
    differs: bool
    """The readings reject the profile's value: the estimate is written."""

    @property
    def written(self) -> float:
        return self.estimate if self.differs else self.profile


@dataclass(frozen=True, slots=True)
class MarkFit:
    """The three rates fitted from one E-step's counts."""

    marks: MarkParams
    """The rates counted with, the three replaced by their estimates (for the next E-step)."""
    figures: tuple[RateFigure, ...]
    """In :data:`RATES` order."""

    def written(self) -> MarkParams:
        """``marks`` with what the new profile gets (see the module docstring)."""
        miss, miscount, false = (f.written for f in self.figures)
        return replace(self.marks, miss_p=miss, miscount_p=miscount, false_p=false)


def fit_mark_rates(counts: FloatArray, current: MarkParams, prior: MarkParams) -> MarkFit:
    """One EM step of the reading rates on ``counts``, with the prior.

    Args:
        counts: ``(S + 1, S + 1)`` expected arrivals by (true stripes, stripes read).
        current: the rates ``counts`` were taken under (they split the cells' causes).
        prior: the profile's rates, where the pseudo-readings pull and the tests compare.
    """
    events = stripe_event_probabilities(current)
    total = stripe_probabilities(current)  # the events' sum
    with np.errstate(divide="ignore", invalid="ignore"):
        share = {r: np.where(total > 0, table / total, 0.0) for r, table in events.items()}
    n = {r: float(np.sum(counts * share[r])) for r in Reading}
    seen = n[Reading.RIGHT] + n[Reading.MISCOUNT]
    trials = (n[Reading.MISS] + seen, seen, n[Reading.FALSE] + n[Reading.CLEAN])
    hits = (n[Reading.MISS], n[Reading.MISCOUNT], n[Reading.FALSE])
    threshold = NormalDist().inv_cdf(1.0 - LEVEL / len(RATES) / 2) ** 2  # chi-square, 1 dof
    figures = tuple(
        _figure(key, what, getattr(prior, key), hit, trial, threshold)
        for key, hit, trial, what in zip(RATES, hits, trials, DECIDED_BY, strict=True)
    )
    miss, miscount, false = (f.estimate for f in figures)
    return MarkFit(replace(current, miss_p=miss, miscount_p=miscount, false_p=false), figures)


def _figure(
    key: str, what: str, prior_p: float, hits: float, trials: float, threshold: float
) -> RateFigure:
    estimate = (PRIOR_READINGS * prior_p + hits) / (PRIOR_READINGS + trials)
    sd = math.sqrt(estimate * (1.0 - estimate) / (PRIOR_READINGS + trials))
    ratio = _log_ratio(hits, trials, prior_p)
    return RateFigure(key, prior_p, estimate, sd, trials, what, hits, 2.0 * ratio > threshold)


def _log_ratio(hits: float, trials: float, prior_p: float) -> float:
    """log max_p L(p) - log L(``prior_p``) of ``hits`` in ``trials`` (binomial)."""
    misses = trials - hits
    if trials <= 0:
        return 0.0
    p = hits / trials
    out = 0.0
    if hits > 0:
        out += hits * math.log(p / prior_p) if prior_p > 0 else math.inf
    if misses > 0:
        out += misses * math.log((1.0 - p) / (1.0 - prior_p))
    return out

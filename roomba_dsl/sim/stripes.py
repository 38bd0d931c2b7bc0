"""Reading a tape mark in a simulator: the true stripe count ▶ the count the robot reads.

Stage: beside a simulator's drive (the topological robot, the odometry worlds). Input:
the arrival's true count (``Map.arrival_mark``), the reading's error rates (a profile's
``marks`` section, or a world's own) and a seeded generator; output: the count read,
drawn from the reading model of :mod:`roomba_dsl.localize.marks` with one uniform
number, so a simulator's random sequence moves on by exactly one draw per arrival.
"""

from __future__ import annotations

import bisect
import functools

import numpy as np

from roomba_dsl.localize.marks import stripe_probabilities
from roomba_dsl.localize.profile import MarkParams


def read_stripes(true_count: int, params: MarkParams, rng: np.random.Generator) -> int:
    """The count read arriving at a mark of ``true_count`` stripes (0: no mark)."""
    cdf = _cumulative(params)[min(max(true_count, 0), params.max_stripes)]
    return min(bisect.bisect_right(cdf, rng.random()), params.max_stripes)


@functools.cache
def _cumulative(params: MarkParams) -> tuple[list[float], ...]:
    table = stripe_probabilities(params)
    return tuple((row.cumsum() / row.sum()).tolist() for row in table)

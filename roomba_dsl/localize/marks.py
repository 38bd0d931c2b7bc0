"""Tape-mark evidence: how likely a stripe count read at a crossroad is, given the mark.

Stage: one likelihood term of the filter's correction, beside the segment's shape and
the turn evidence. Input: the count the controller read (``Segment.stripes``) and the
true stripe count of each state's arrival (``Map.arrival_mark``); output: log p(read |
true) per state. Pure numpy.

The reading model (the profile's ``marks`` section, :class:`MarkParams`):

- a mark of ``n`` stripes is missed altogether with ``miss_p`` (read 0); otherwise it
  is read as ``n`` or, with ``miscount_p``, one more or one fewer (half each), clipped
  to 0..``max_stripes``;
- no mark reads 1 with ``false_p`` (a scuff, a seam of the tape), else 0.

Every other reading gets :data:`UNEXPLAINED_P`: one odd reading (a stray piece of
tape) must lower the true place's belief, not rule it out.
"""

from __future__ import annotations

import functools
from enum import Enum

import numpy as np
import numpy.typing as npt

from roomba_dsl.localize.profile import MarkParams

UNEXPLAINED_P = 1e-6
"""The probability of a reading the model gives none (e.g. 3 stripes where there is no mark)."""

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int_]


def stripe_probabilities(params: MarkParams) -> FloatArray:
    """p(read | true) as a ``(max + 1, max + 1)`` table: row true count, column read;
    rows sum to 1. What a simulator draws readings from."""
    return _table(params).copy()


class Reading(Enum):
    """What happened when an arrival was read: the cases of the reading model."""

    CLEAN = "clean"
    """No mark, read 0."""
    FALSE = "false"
    """No mark, read 1 (``false_p``)."""
    MISS = "miss"
    """A mark not seen at all, read 0 (``miss_p``)."""
    RIGHT = "right"
    """A mark seen and counted right."""
    MISCOUNT = "miscount"
    """A mark seen and read one stripe more or one fewer (``miscount_p``)."""


def stripe_event_probabilities(params: MarkParams) -> dict[Reading, FloatArray]:
    """p(case, read | true) for each case, as :func:`stripe_probabilities` tables that
    sum to it: what calibration splits its expected (true, read) counts by to refit
    the three rates."""
    return {reading: table.copy() for reading, table in _events(params).items()}


@functools.cache
def _events(params: MarkParams) -> dict[Reading, FloatArray]:
    most = params.max_stripes
    out = {reading: np.zeros((most + 1, most + 1)) for reading in Reading}
    out[Reading.CLEAN][0, 0] = 1.0 - params.false_p
    out[Reading.FALSE][0, 1] = params.false_p
    seen = 1.0 - params.miss_p
    for true in range(1, most + 1):
        out[Reading.MISS][true, 0] = params.miss_p
        out[Reading.RIGHT][true, true] = seen * (1.0 - params.miscount_p)
        out[Reading.MISCOUNT][true, true - 1] += seen * params.miscount_p / 2
        out[Reading.MISCOUNT][true, min(true + 1, most)] += seen * params.miscount_p / 2
    for table in out.values():
        table.setflags(write=False)
    return out


@functools.cache
def _table(params: MarkParams) -> FloatArray:
    table: FloatArray = np.sum(np.stack(list(_events(params).values())), axis=0)
    table.setflags(write=False)
    return table


@functools.cache
def _log_table(params: MarkParams) -> FloatArray:
    logs = np.log(np.maximum(_table(params), UNEXPLAINED_P))
    logs.setflags(write=False)
    return logs


def stripe_log_likelihood(observed: int, true_counts: IntArray, params: MarkParams) -> FloatArray:
    """log p(``observed`` | each of ``true_counts``), elementwise.

    Counts outside 0..``max_stripes`` are clipped into it (the controller reports at
    most that many; the map loader refuses larger marks).
    """
    most = params.max_stripes
    read = min(max(int(observed), 0), most)
    truth = np.clip(np.asarray(true_counts, dtype=np.int_), 0, most)
    result: FloatArray = _log_table(params)[truth, read]
    return result

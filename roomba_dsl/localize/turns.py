"""Turn evidence: the rotation the odometry measured at a crossroad ▶ which turn was made.

Stage: beside the shape likelihood (:mod:`roomba_dsl.localize.shape`), before the filter.
Input: the odometry of the segment the robot arrived on and of the one it left on
(continuous odometry across trip-log records, as every Robot and the trip log give it);
output: the measured rotation, and ``log p(rotation | arrived on p, left on q)`` for any
pair of directed paths meeting at a crossroad. Pure.

**Measuring.** The rotation is the odometry heading over the first stretch of the
departing segment (:data:`DEPART_WINDOW_M`, past the spot turn and the first wobble of
re-acquiring the line) minus the heading over the last stretch of the arriving one
(:data:`ARRIVE_WINDOW_M`), each the length-weighted mean of the samples' ``phi`` there.
``phi`` is continuous, so a U-turn measures about +pi or -pi by the way the robot spun.
It cannot be measured (None) for the first segment, where the two records do not join
(a gap in the log, a pose that jumped: a robot picked up and put down), or where either
segment is too short to fill half its window.

**The likelihood.** The nominal rotation of arriving on ``p`` and leaving on ``q`` is
the mean heading of ``q``'s reference geometry over the same departure window minus
``p``'s over the arrival window (:func:`~roomba_dsl.map.headings.window_heading_rad`),
so bends near a crossroad are measured alike on both sides. The measurement differs
from it by spot-turn slip, over-rotation the line follower corrects, and the heading
offset of re-acquiring the line; its density is a normal of the profile's
``turn_spread_deg`` on the wrapped difference, mixed with a uniform share
``turn_floor`` over the circle, so one rotation that says nothing (a bump, a slip)
cannot rule out the truth: a hypothesis a quarter turn off is at most about
``turn_floor / (2 pi)`` / peak times as likely, not zero.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from roomba_dsl.localize.profile import LocalizationParams
from roomba_dsl.map.headings import window_heading_rad
from roomba_dsl.map.model import Map

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]

ARRIVE_WINDOW_M = (0.0, 0.30)
"""Metres back from the arrival over which the arriving heading is averaged: the line
follower's last stretch, straight on the line (it drives over the crossroad)."""
DEPART_WINDOW_M = (0.05, 0.35)
"""Metres from the departure over which the departing heading is averaged: past the
spot turn, where the re-acquisition offset has mostly decayed (about 0.15 m)."""
MIN_COVER = 0.5
"""A window the odometry covers less than this share of gives no measurement."""
MAX_GAP_M = 0.05
"""Records whose poses are further apart than this where they meet do not join."""
MAX_GAP_RAD = math.radians(5.0)
"""... nor records whose headings differ by more than this where they meet."""


_TURN_RAD = 2 * math.pi


def wrap_angles_rad(angle_rad: FloatArray | float) -> FloatArray:
    """Angles wrapped to [-pi, pi): ``(angle + pi) % (2 pi) - pi``, bit for bit.

    ``np.remainder`` is a division and an ``fmod`` per element, and the filter wraps
    hundreds of thousands of angles a step, nearly all within two turns of the range.
    There ``fmod`` is one exact subtraction of a turn (Sterbenz: within a factor of two
    of it) and the floor's sign fix one rounded addition of a turn, so shifting by
    whole turns gives the same numbers; anything further out (or not finite) takes
    the remainder as before.
    """
    shifted = np.asarray(np.add(angle_rad, math.pi, dtype=float))
    if shifted.size == 0:
        return shifted
    low, high = float(np.min(shifted)), float(np.max(shifted))
    if not (low >= -2 * _TURN_RAD and high < 2 * _TURN_RAD):  # NaN lands here too
        out: FloatArray = np.asarray(shifted % _TURN_RAD - math.pi)
        return out
    if high >= _TURN_RAD:
        np.subtract(shifted, _TURN_RAD, out=shifted, where=shifted >= _TURN_RAD)
    if low < 0.0:
        np.add(shifted, _TURN_RAD, out=shifted, where=shifted < 0.0)
        if low < -_TURN_RAD:  # fmod took one turn off; the sign fix adds one more
            np.add(shifted, _TURN_RAD, out=shifted, where=shifted < 0.0)
    shifted -= math.pi
    return shifted


def odometry_heading_rad(
    samples: FloatArray, window_m: tuple[float, float], *, from_end: bool
) -> float | None:
    """The length-weighted mean ``phi`` of ``samples`` (``t, x, y, phi`` rows) over an
    arc-length window (from the start, or back from the end); None when the samples
    cover less than :data:`MIN_COVER` of it."""
    rows = samples.T[:, None, :]
    heading = float(window_headings_rad(rows[1], rows[2], rows[3], window_m, from_end=from_end)[0])
    return None if math.isnan(heading) else heading


def window_headings_rad(
    x_m: FloatArray,
    y_m: FloatArray,
    phi_rad: FloatArray,
    window_m: tuple[float, float],
    *,
    from_end: bool,
) -> FloatArray:
    """:func:`odometry_heading_rad` of K drives of n samples at once, ``(K, n)`` arrays;
    ``(K,)``, NaN where a drive covers too little of the window. Row by row, the same
    numbers as one drive alone."""
    arc, phi = _arc_and_phi(x_m, y_m, phi_rad)
    if from_end:
        arc = arc[:, -1:] - arc
    return _window_mean(arc, phi, window_m)


def crossroad_headings_rad(
    x_m: FloatArray,
    y_m: FloatArray,
    phi_rad: FloatArray,
    steps: npt.NDArray[np.intp] | None = None,
) -> tuple[FloatArray, FloatArray]:
    """:func:`window_headings_rad` of K drives over both windows a rotation is measured
    with: the departure's (:data:`DEPART_WINDOW_M` from the start) and the arrival's
    (:data:`ARRIVE_WINDOW_M` back from the end), the arc lengths computed once. The
    same numbers as the two calls.

    A window covers a few dozen of a drive's hundreds of steps: only the columns some
    row has in it are weighed (the arc only grows along a row, so they are a run at
    each end), and the sums run over zeros elsewhere, as wide as before, since their
    rounding depends on how many terms they have.

    Args:
        steps: for rows padded past their end by repeating their last sample, each
            row's own steps (its samples: the first ``steps + 1``). Each window is then
            summed over the row's own steps, rows of one length together.
    """
    arc = _arc(x_m, y_m)
    width = arc.shape[1] - 1
    if width < 2:
        phi = _mid_phi(phi_rad)
        departs = _window_mean(arc, phi, DEPART_WINDOW_M, steps)
        return departs, _window_mean(arc[:, -1:] - arc, phi, ARRIVE_WINDOW_M, steps)
    # Departure: the steps before the first column where every row is past the window.
    into = int(np.searchsorted(np.minimum.reduce(arc, axis=0), DEPART_WINDOW_M[1]))
    into = min(into, width)
    departs = _mean(
        *_overlaps(arc[:, : into + 1], _mid_phi(phi_rad[:, : into + 1]), DEPART_WINDOW_M),
        DEPART_WINDOW_M,
        steps,
        0,
        width,
    )
    # Arrival: from the last column where every row is still short of it (padding adds
    # steps of no length: a row's end is its own); a margin for the subtraction's rounding.
    short = float(np.min(arc[:, -1])) - ARRIVE_WINDOW_M[1] - 1e-9
    first = max(int(np.searchsorted(np.maximum.reduce(arc, axis=0), short, side="right")) - 1, 0)
    back = arc[:, -1:] - arc[:, first:]
    arrives = _mean(
        *_overlaps(back, _mid_phi(phi_rad[:, first:]), ARRIVE_WINDOW_M),
        ARRIVE_WINDOW_M,
        steps,
        first,
        width,
    )
    return departs, arrives


def _arc(x_m: FloatArray, y_m: FloatArray) -> FloatArray:
    """Each sample's arc length from the first."""
    count, n = x_m.shape
    arc = np.empty((count, n))
    arc[:, 0] = 0.0
    np.add.accumulate(
        np.hypot(np.diff(x_m, axis=1), np.diff(y_m, axis=1)), axis=1, out=arc[:, 1:]
    )  # np.cumsum, without its wrapper
    return arc


def _mid_phi(phi_rad: FloatArray) -> FloatArray:
    """Each step's mean ``phi``."""
    out: FloatArray = 0.5 * (phi_rad[:, :-1] + phi_rad[:, 1:])
    return out


def _arc_and_phi(
    x_m: FloatArray, y_m: FloatArray, phi_rad: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Each sample's arc length from the first, and each step's mean ``phi``."""
    return _arc(x_m, y_m), _mid_phi(phi_rad)


def _window_mean(
    arc: FloatArray,
    phi: FloatArray,
    window_m: tuple[float, float],
    steps: npt.NDArray[np.intp] | None = None,
) -> FloatArray:
    """The length-weighted mean of ``phi`` over ``window_m`` of ``arc`` (NaN: covered
    too little); the sums over each row's own ``steps`` where given."""
    return _mean(*_overlaps(arc, phi, window_m), window_m, steps, 0, phi.shape[1])


def _overlaps(
    arc: FloatArray, phi: FloatArray, window_m: tuple[float, float]
) -> tuple[FloatArray, FloatArray]:
    """Each step's share of the window (a step's arc runs between its two samples),
    and that share times the step's ``phi``."""
    near, far = window_m
    lo, hi = np.minimum(arc[:, :-1], arc[:, 1:]), np.maximum(arc[:, :-1], arc[:, 1:])
    overlap = np.clip(np.minimum(hi, far) - np.maximum(lo, near), 0.0, None)
    return overlap, overlap * phi


def _mean(
    overlap: FloatArray,
    weights: FloatArray,
    window_m: tuple[float, float],
    steps: npt.NDArray[np.intp] | None,
    first: int,
    width: int,
) -> FloatArray:
    """The window's mean from the ``overlap`` and ``weights`` of steps ``first`` on of
    rows ``width`` steps long (the other steps: none of the window)."""
    count = overlap.shape[0]
    if steps is None:
        sums = []
        for part in (overlap, weights):
            if first or part.shape[1] != width:
                full = np.zeros((count, width))
                full[:, first : first + part.shape[1]] = part
                part = full
            sums.append(np.add.reduce(part, axis=1))
        covered, weighted = sums
    else:
        covered, weighted = _row_sums(overlap, weights, steps, first, width)
    near, far = window_m
    enough = covered >= MIN_COVER * (far - near)
    out: FloatArray = np.where(enough, weighted / np.where(enough, covered, 1.0), np.nan)
    return out


def _row_sums(
    overlap: FloatArray,
    weights: FloatArray,
    steps: npt.NDArray[np.intp],
    first: int,
    width: int,
) -> tuple[FloatArray, FloatArray]:
    """Each row's sums of ``overlap`` and ``weights`` (steps ``first`` on, as
    :func:`_mean` takes them) over its own ``steps``: rows of one length together, both
    parts in one reduction (each row's sum is the one it has alone)."""
    count = overlap.shape[0]
    both = np.zeros((2, count, width))
    both[0, :, first : first + overlap.shape[1]] = overlap
    both[1, :, first : first + weights.shape[1]] = weights
    totals = np.empty((2, count))
    order = np.argsort(steps, kind="stable")
    for rows in np.split(order, np.flatnonzero(np.diff(steps[order])) + 1):
        n = int(steps[rows[0]])
        totals[:, rows] = np.add.reduce(np.ascontiguousarray(both[:, rows, :n]), axis=2)
    return totals[0], totals[1]


def joined(end: FloatArray, start: FloatArray) -> bool:
    """Do two records join: the next starts (``t, x, y, phi``) where the last ended?"""
    jump_m = math.hypot(start[1] - end[1], start[2] - end[2])
    return not (start[0] < end[0] or jump_m > MAX_GAP_M or abs(start[3] - end[3]) > MAX_GAP_RAD)


def joined_rows(end: FloatArray, start: FloatArray) -> npt.NDArray[np.bool_]:
    """:func:`joined` of K pairs of records at once, ``(K, 4)`` rows ``t, x, y, phi``."""
    jump_m = np.hypot(start[:, 1] - end[:, 1], start[:, 2] - end[:, 2])
    apart = (start[:, 0] < end[:, 0]) | (jump_m > MAX_GAP_M)
    apart |= np.abs(start[:, 3] - end[:, 3]) > MAX_GAP_RAD
    return ~apart


def measure_rotation(arrived: FloatArray | None, departed: FloatArray) -> float | None:
    """The rotation (radians, counter-clockwise positive, not wrapped) the robot made at
    the crossroad between segment ``arrived`` and segment ``departed``; None where it
    cannot be measured (see the module docstring)."""
    if arrived is None or arrived.shape[0] < 2 or departed.shape[0] < 2:
        return None
    if not joined(arrived[-1], departed[0]):
        return None
    before = odometry_heading_rad(arrived, ARRIVE_WINDOW_M, from_end=True)
    after = odometry_heading_rad(departed, DEPART_WINDOW_M, from_end=False)
    if before is None or after is None:
        return None
    return after - before


def trip_rotations(segments: Sequence[FloatArray]) -> tuple[float | None, ...]:
    """For each segment of a trip (in order), the rotation at the crossroad it began at:
    None for the first and wherever :func:`measure_rotation` cannot tell."""
    previous: FloatArray | None = None
    out: list[float | None] = []
    for samples in segments:
        out.append(measure_rotation(previous, samples))
        previous = samples
    return tuple(out)


@dataclass(frozen=True, eq=False)
class TurnGeometry:
    """The map's headings where each directed path leaves and reaches a crossroad,
    averaged over the measuring windows; ``names`` in the filter's state order."""

    names: tuple[str, ...]
    depart_rad: FloatArray
    """(N,) mean heading over :data:`DEPART_WINDOW_M` from the departure."""
    arrive_rad: FloatArray
    """(N,) mean heading over :data:`ARRIVE_WINDOW_M` back from the arrival."""

    @classmethod
    def build(cls, the_map: Map, names: Sequence[str]) -> TurnGeometry:
        """Raises KeyError for a name that is no directed path of ``the_map``."""
        paths = [the_map.directed_paths[n] for n in names]
        return cls(
            tuple(names),
            np.array([window_heading_rad(p, DEPART_WINDOW_M, from_end=False) for p in paths]),
            np.array([window_heading_rad(p, ARRIVE_WINDOW_M, from_end=True) for p in paths]),
        )

    def nominal_rad(self, src: IntArray, dst: IntArray) -> FloatArray:
        """The nominal rotation from arriving on ``src`` to leaving on ``dst`` (indices
        into ``names``, any matching shapes), wrapped to [-pi, pi)."""
        return wrap_angles_rad(self.depart_rad[dst] - self.arrive_rad[src])


@dataclass(frozen=True, slots=True)
class RotationLikelihood:
    """p(measured rotation | nominal rotation): a normal core on the wrapped difference,
    and a uniform floor (see the module docstring)."""

    spread_rad: float
    floor: float

    @classmethod
    def from_params(cls, params: LocalizationParams) -> RotationLikelihood:
        return cls(math.radians(params.turn_spread_deg), params.turn_floor)

    def log_likelihood(
        self, measured_rad: float | FloatArray, nominal_rad: FloatArray
    ) -> FloatArray:
        """``log p(measured | nominal)`` for each nominal rotation (a density per
        radian, on the circle; the two broadcast); the caller mixes it into the
        transition model."""
        z = wrap_angles_rad(np.asarray(measured_rad - nominal_rad, dtype=float)) / self.spread_rad
        core = -0.5 * z * z - math.log(self.spread_rad * math.sqrt(2 * math.pi))
        out: FloatArray = np.logaddexp(
            math.log1p(-self.floor) + core, math.log(self.floor / (2 * math.pi))
        )
        return out

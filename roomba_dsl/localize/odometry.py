"""Odometry: wheel encoder counts or wheel speeds ▶ poses ``[x, y, phi]`` (paper eq. 1-5).

Differential drive with wheel base ``L``; per sample the wheels travel ``ds_l``, ``ds_r``
(rim speed times the period ``T``)::

    w T = (ds_r - ds_l) / L        (1)      v T = (ds_r + ds_l) / 2      (2)
    x(k+1)   = x(k)   + v T cos(phi(k))                                 (3)
    y(k+1)   = y(k)   + v T sin(phi(k))                                 (4)
    phi(k+1) = phi(k) + w T                                             (5)

This is Euler integration with the wheel speeds held constant over a sample, as in the
paper; at 15 ms samples its error is far below the wheel slip. Everything here is a
pure function over numbers or arrays; the robot profile supplies ``L`` and the distance
per encoder count. The one implementation of eq. 3-5 is :func:`integrate_wheel_travel`;
the simulator's noise model drives it too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from roomba_dsl.localize.profile import OdometryParams

FloatArray = npt.NDArray[np.float64]

ENCODER_MODULUS = 65536
"""OI packets 43/44 are 16-bit counters that wrap; this module is the one that knows."""
_HALF = ENCODER_MODULUS // 2


@dataclass(frozen=True, slots=True)
class Pose:
    """A pose in the odometry frame: metres and radians (counter-clockwise from +x)."""

    x_m: float
    y_m: float
    phi_rad: float


def count_delta(now: int, previous: int) -> int:
    """Counts moved between two encoder readings, across the 16-bit wrap.

    ``((now - previous + 32768) mod 65536) - 32768``: right for signed (Create 2) and
    unsigned (Roomba 500) readings and for driving backwards, as long as less than half
    a turn of the counter (about 14.5 m) passes between the readings.
    """
    return ((now - previous + _HALF) % ENCODER_MODULUS) - _HALF


def count_deltas(counts: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """:func:`count_delta` between consecutive readings of a sequence (length n -> n - 1)."""
    values = np.asarray(counts, dtype=np.int64)
    return np.asarray(((np.diff(values) + _HALF) % ENCODER_MODULUS) - _HALF, dtype=np.int64)


def encoder_reading(total_counts: float) -> int:
    """What packet 43 or 44 reports for a wheel that has turned ``total_counts`` in all."""
    return math.floor(total_counts) % ENCODER_MODULUS


def integrate_wheel_travel(
    ds_left_m: npt.ArrayLike, ds_right_m: npt.ArrayLike, wheel_base_m: float, start: Pose
) -> FloatArray:
    """Poses after each sample's wheel travel, by eq. 1-5.

    Args:
        ds_left_m, ds_right_m: distance each wheel's rim travelled in each sample
            (same length n; forward positive).
        wheel_base_m: ``L``.
        start: the pose before the first sample.
    Returns:
        ``(n + 1, 3)`` array of ``x, y, phi``; row 0 is ``start``. ``phi`` is not
        wrapped, so it stays continuous (a loop ends near ``2 pi``, not 0).
    """
    left = np.asarray(ds_left_m, dtype=float).reshape(1, -1)
    right = np.asarray(ds_right_m, dtype=float).reshape(1, -1)
    x0, y0, phi0 = (np.array([v]) for v in (start.x_m, start.y_m, start.phi_rad))
    x, y, phi = integrate_wheel_travel_batch(left, right, wheel_base_m, x0, y0, phi0)
    return np.stack([x[0], y[0], phi[0]], axis=1)


def integrate_wheel_travel_batch(
    ds_left_m: FloatArray,
    ds_right_m: FloatArray,
    wheel_base_m: float,
    x0_m: FloatArray,
    y0_m: FloatArray,
    phi0_rad: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`integrate_wheel_travel` for K drives at once (Monte Carlo trials).

    Args:
        ds_left_m, ds_right_m: ``(K, n)`` wheel travel per sample, one drive per row.
        x0_m, y0_m, phi0_rad: ``(K,)`` the pose before each drive's first sample.
    Returns:
        ``x, y, phi``, each ``(K, n + 1)``. Every operation works along a row, so row k
        is bit for bit what the same drive gives alone (the single-drive form is this
        with K = 1).
    """
    left = np.asarray(ds_left_m, dtype=float)
    right = np.asarray(ds_right_m, dtype=float)
    k, n = left.shape
    # eq. 5: phi(k+1) = phi(k) + w T; eq. 1: w T = (ds_r - ds_l) / L
    phi = np.empty((k, n + 1))
    phi[:, 0] = 0.0
    np.add.accumulate(right - left, axis=1, out=phi[:, 1:])  # np.cumsum, without its wrapper
    phi *= 1.0 / wheel_base_m
    phi += np.asarray(phi0_rad, dtype=float)[:, None]
    # eq. 2-4: v T = (ds_r + ds_l) / 2 along the heading *before* the step (Euler).
    travel = right + left
    travel *= 0.5
    before = phi[:, :-1]
    moved = np.empty((k, n))
    out = []
    for trig, origin in ((np.cos, x0_m), (np.sin, y0_m)):
        trig(before, out=moved)
        moved *= travel
        coordinate = np.empty((k, n + 1))
        coordinate[:, 0] = 0.0
        np.add.accumulate(moved, axis=1, out=coordinate[:, 1:])
        coordinate += np.asarray(origin, dtype=float)[:, None]
        out.append(coordinate)
    return out[0], out[1], phi


def integrate_wheel_speeds(
    v_left_m_s: npt.ArrayLike,
    v_right_m_s: npt.ArrayLike,
    period_s: float | npt.ArrayLike,
    wheel_base_m: float,
    start: Pose,
) -> FloatArray:
    """Poses from wheel rim speeds held for ``period_s`` each (a scalar or one per sample).

    Returns ``(n + 1, 3)`` as :func:`integrate_wheel_travel`.
    """
    period = np.asarray(period_s, dtype=float)
    left = np.asarray(v_left_m_s, dtype=float) * period
    right = np.asarray(v_right_m_s, dtype=float) * period
    return integrate_wheel_travel(left, right, wheel_base_m, start)


def samples_from_counts(
    t_s: npt.ArrayLike,
    left_counts: npt.ArrayLike,
    right_counts: npt.ArrayLike,
    odometry: OdometryParams,
    start: Pose,
) -> FloatArray:
    """Odometry samples ``t, x, y, phi`` from raw encoder readings (packets 43 and 44).

    Args:
        t_s: time of each reading (n).
        left_counts, right_counts: the raw 16-bit readings (n), wrapping allowed.
        odometry: the robot profile's wheel base and distance per count.
        start: the pose at the first reading.
    Returns:
        ``(n, 4)``: row k is the pose at reading k; row 0 is ``start``.
    """
    per_count = odometry.distance_per_count_m
    left = count_deltas(left_counts) * per_count
    right = count_deltas(right_counts) * per_count
    poses = integrate_wheel_travel(left, right, odometry.wheel_base_m, start)
    times = np.asarray(t_s, dtype=float)
    return np.column_stack([times, poses])


@dataclass(frozen=True, slots=True)
class Odometer:
    """Incremental odometry for a controller loop: the last reading and the pose.

    ``Odometer.start(...)`` then ``odo = odo.step(left, right)`` at every sensor frame;
    each step is one application of eq. 1-5.
    """

    pose: Pose
    left_count: int
    right_count: int

    @classmethod
    def start(cls, pose: Pose, left_count: int, right_count: int) -> Odometer:
        return cls(pose, left_count, right_count)

    def step(self, left_count: int, right_count: int, odometry: OdometryParams) -> Odometer:
        """The odometer after a new encoder reading."""
        per_count = odometry.distance_per_count_m
        ds_l = count_delta(left_count, self.left_count) * per_count
        ds_r = count_delta(right_count, self.right_count) * per_count
        new = integrate_wheel_travel([ds_l], [ds_r], odometry.wheel_base_m, self.pose)[1]
        return Odometer(Pose(float(new[0]), float(new[1]), float(new[2])), left_count, right_count)

"""Shape matching: a measured segment ▶ cost J against every directed path ▶ log-likelihoods.

The paper's criterion (eq. 6) compares a measured segment with each stored path after
resampling both to N = 50 points by arc length::

    J = sum_i || z(i) - z_m(i) ||

made independent of where, and in which heading, the segment started (odometry drifts;
the robot leaves a crossroad a few degrees off the line): the measured points are
first aligned to each reference by the best-fit *proper* rotation and translation (the
2-D closed form on centred points; never a reflection, because a clockwise and a
counter-clockwise loop are mirror images) and a scale clipped to a narrow band
(default [0.95, 1.05]; length is the main clue, so a free scale would throw it away).
See shared/LOCALIZATION.md for the measured reasons.

Rotation is solved to minimise the squared residuals (closed form); J is then the
paper's sum of distances at that alignment.

Likelihood model (documented and fitted, see docs/localization.md)::

    log L(path) = logaddexp(-J / tau, -J_gate / tau)

a softmax with temperature ``tau`` floored at ``J_gate``: a segment that matches no
path (a slip, a bump) lowers no hypothesis below the floor, so one bad segment cannot
zero the truth. ``tau`` and ``J_gate`` come from the robot profile; the values shipped
were fitted by benchmarks/bench_localize_fit.py on labelled simulated runs.

The reference bank is built once per map. References that are the same shape up to a
rotation and translation (on a grid, every straight path of one length) give the same
J for every measurement, so the bank stores each distinct shape once and maps directed
paths to it; on a 100x100 grid that is a few hundred shapes for 40,000 paths.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import numpy.typing as npt

from roomba_dsl.map.model import Map

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]

DEDUPE_DECIMALS = 7
"""References equal to 0.1 µm after canonical placement share one bank entry."""
_TINY = 1e-18


def resample(xy: npt.ArrayLike, n: int) -> FloatArray:
    """``n`` points equally spaced by arc length along a polyline (ends kept).

    Args:
        xy: ``(k, 2)`` points, k >= 1; repeated points (a robot standing) are fine.
        n: number of output points, >= 2.
    Returns:
        ``(n, 2)``; a polyline of no length gives ``n`` copies of its point.
    """
    points = np.asarray(xy, dtype=float).reshape(-1, 2)
    arc = np.empty(points.shape[0])
    arc[0] = 0.0
    np.cumsum(np.hypot(np.diff(points[:, 0]), np.diff(points[:, 1])), out=arc[1:])
    total = float(arc[-1])
    if total <= 0.0:
        return np.repeat(points[:1], n, axis=0)
    # Repeated points give repeated arc values; np.interp then picks either copy of
    # what is the same point, so they need no removing.
    where = _fractions(n) * total
    out = np.empty((n, 2))
    out[:, 0] = np.interp(where, arc, points[:, 0])
    out[:, 1] = np.interp(where, arc, points[:, 1])
    return out


@lru_cache(maxsize=64)
def _fractions(n: int) -> FloatArray:
    fractions = np.linspace(0.0, 1.0, n)
    fractions.flags.writeable = False
    return fractions


def path_length(xy: npt.ArrayLike) -> float:
    """Arc length of a polyline in metres."""
    points = np.asarray(xy, dtype=float).reshape(-1, 2)
    return float(np.hypot(np.diff(points[:, 0]), np.diff(points[:, 1])).sum())


def canonical_shape(shape: FloatArray) -> FloatArray:
    """Centred and rotated so the first point lies on the -x axis (any fixed rule works:
    the alignment optimises over rotations, so J does not depend on the choice)."""
    centred: FloatArray = shape - shape.mean(axis=0)
    x0, y0 = centred[0]
    if math.hypot(x0, y0) < 1e-12:
        return centred
    angle = math.pi - math.atan2(y0, x0)
    c, s = math.cos(angle), math.sin(angle)
    rotated: FloatArray = centred @ np.array([[c, s], [-s, c]])
    return rotated


@dataclass(frozen=True, eq=False)
class ReferenceBank:
    """Every directed path of a map resampled, centred and stored for vectorised matching.

    Attributes:
        names: directed path names, in the map's order (the state order of the filter).
        shapes: ``(U, n, 2)`` distinct canonical reference shapes.
        flat: ``(U, 2n)`` the same, flattened ``x0, y0, x1, y1, ...``.
        shape_of: ``(M,)`` index into ``shapes`` for each directed path.
        lengths_m: ``(M,)`` reference lengths.
    """

    names: tuple[str, ...]
    shapes: FloatArray
    flat: FloatArray
    shape_of: IntArray
    lengths_m: FloatArray

    @property
    def points(self) -> int:
        return int(self.shapes.shape[1])

    @classmethod
    def build(cls, map_: Map, points: int) -> ReferenceBank:
        """Resample every directed path's reference geometry to ``points`` points."""
        names = tuple(map_.directed_paths)
        canon = np.stack(
            [canonical_shape(resample(map_.directed_paths[n].geometry, points)) for n in names]
        )
        return cls.from_shapes(
            names, canon, np.array([map_.directed_paths[n].length_m for n in names])
        )

    @classmethod
    def build_single(
        cls, geometry: npt.ArrayLike, points: int, name: str = "path"
    ) -> ReferenceBank:
        """A bank of one reference polyline (tests, one-off comparisons)."""
        canon = canonical_shape(resample(geometry, points))[None]
        return cls.from_shapes((name,), canon, np.array([path_length(geometry)]))

    @classmethod
    def from_shapes(
        cls, names: tuple[str, ...], canon: FloatArray, lengths_m: FloatArray
    ) -> ReferenceBank:
        """A bank from canonical shapes ``(M, n, 2)`` (:func:`canonical_shape`), deduplicated."""
        key = np.round(canon.reshape(len(names), -1), DEDUPE_DECIMALS)
        _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
        shapes = np.ascontiguousarray(canon[first])
        return cls(
            names=names,
            shapes=shapes,
            flat=shapes.reshape(shapes.shape[0], -1),
            shape_of=np.asarray(inverse, dtype=np.intp).reshape(-1),
            lengths_m=np.asarray(lengths_m, dtype=float),
        )


def match_costs(
    bank: ReferenceBank, xy: npt.ArrayLike, scale_min: float = 0.95, scale_max: float = 1.05
) -> FloatArray:
    """J (eq. 6) of a measured segment against every directed path of the bank.

    Args:
        xy: ``(k, 2)`` measured positions of the segment (any frame, k >= 1).
        scale_min, scale_max: the band the alignment's scale is clipped to.
    Returns:
        ``(M,)`` costs in metres, in ``bank.names`` order; ``inf`` for every path
        when ``xy`` has a non-finite value.
    """
    return shape_costs(bank, xy, scale_min, scale_max)[bank.shape_of]


def shape_costs(
    bank: ReferenceBank, xy: npt.ArrayLike, scale_min: float = 0.95, scale_max: float = 1.05
) -> FloatArray:
    """Like :func:`match_costs`, per distinct shape of the bank (``(U,)``; expand with
    ``bank.shape_of``): the filter works on these and expands only what it must."""
    points = np.asarray(xy, dtype=float).reshape(-1, 2)
    if not np.isfinite(points).all():
        return np.full(bank.shapes.shape[0], math.inf)
    z = resample(points, bank.points)
    zc = z - z.mean(axis=0)
    zx, zy = zc[:, 0], zc[:, 1]
    # Columns: the measured points, and the same rotated by +90 degrees, interleaved as
    # the bank's flat rows, so one matrix product gives both sums for every reference:
    # dot = sum(rx zx + ry zy), cross = sum(ry zx - rx zy) (rotation angle atan2(cross, dot)).
    basis = np.empty((zc.size, 2))
    basis[0::2, 0] = zx
    basis[1::2, 0] = zy
    basis[0::2, 1] = -zy
    basis[1::2, 1] = zx
    sums = bank.flat @ basis  # (U, 2): dot, cross
    norm = np.hypot(sums[:, 0], sums[:, 1])  # the best proper rotation's inner product
    energy = float(zc.ravel() @ zc.ravel())
    if energy > _TINY:
        # s R(theta) with s = clip(norm / energy) and (cos, sin) = sums / norm, as
        # coefficients of the two basis columns; norm == 0 (no best rotation) gives 0.
        coeff = (
            sums * (np.clip(norm / energy, scale_min, scale_max) / np.maximum(norm, _TINY))[:, None]
        )
    else:  # a segment of no extent: nothing to rotate or scale
        coeff = np.zeros_like(sums)
    residual = bank.flat - coeff @ basis.T  # (U, 2n)
    residual *= residual
    distances = np.sqrt(residual[:, 0::2] + residual[:, 1::2])
    costs: FloatArray = distances.sum(axis=1)
    return costs


def log_likelihoods(costs: FloatArray, tau_m: float, gate_m: float) -> FloatArray:
    """``log L = logaddexp(-J / tau, -J_gate / tau)`` per path (see the module docstring)."""
    return np.logaddexp(-costs / tau_m, -gate_m / tau_m)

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
docs/localization.md gives the measured reasons.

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
from collections.abc import Iterable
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
    points = np.asarray(xy, dtype=float).reshape(1, -1, 2)
    out: FloatArray = resample_batch(points, n)[0]
    return out


def resample_batch(xy: npt.ArrayLike, n: int) -> FloatArray:
    """:func:`resample` of K polylines of k points each, ``(K, k, 2)`` ▶ ``(K, n, 2)``."""
    points = np.asarray(xy, dtype=float)
    x, y = _resample_rows(
        np.ascontiguousarray(points[:, :, 0]), np.ascontiguousarray(points[:, :, 1]), n
    )
    return np.stack([x, y], axis=-1)


def _resample_rows(x: FloatArray, y: FloatArray, n: int) -> tuple[FloatArray, FloatArray]:
    """Resample K polylines given as ``(K, k)`` coordinates; returns ``(K, n)`` x and y.

    Linear interpolation at arc length ``f total`` (``f`` = 0, 1/(n-1), ..., 1) between
    the last point at or before it and the next, as ``np.interp`` does it (a point
    exactly hit is taken as it is, so repeated points need no removing). Row k's
    result does not depend on the other rows: the segment index is found by one
    search over all rows and then checked exactly against the row's own arc lengths.
    """
    rows, k = x.shape
    arc = np.empty((rows, k))
    arc[:, 0] = 0.0
    step = x[:, 1:] - x[:, :-1]
    step *= step
    rise = y[:, 1:] - y[:, :-1]
    rise *= rise
    step += rise
    np.sqrt(step, out=step)  # as np.hypot, several times faster (metres: no overflow)
    np.add.accumulate(step, axis=1, out=arc[:, 1:])  # np.cumsum, without its wrapper
    total = arc[:, -1]
    where = _fractions(n) * total[:, None]  # (rows, n)
    last = k - 1
    if rows == 1:  # np.interp: the same index, the same operations (tests compare)
        if total[0] <= 0.0:
            return np.full((1, n), x[0, 0]), np.full((1, n), y[0, 0])
        return (
            np.interp(where[0], arc[0], x[0])[None],
            np.interp(where[0], arc[0], y[0])[None],
        )
    # One search over all rows: shift row r by r * span (span > every row's length),
    # then correct the index with the row's own values (the shift may round).
    span = 2.0 * max(1.0, float(np.max(total)))
    shift = np.arange(rows, dtype=float)[:, None] * span
    base = np.arange(rows)[:, None] * k
    found = np.searchsorted((arc + shift).ravel(), (where + shift).ravel(), side="right")
    j = found.reshape(rows, n) - 1 - base
    np.minimum(np.maximum(j, 0, out=j), last, out=j)
    while True:  # the index of the last arc value <= where, exactly
        up = (j < last) & (arc.take(base + np.minimum(j + 1, last)) <= where)
        down = (j > 0) & (arc.take(base + j) > where)
        if not (up.any() or down.any()):
            break
        j += up
        j -= down
    at = base + j
    ahead = base + np.minimum(j + 1, last)
    a0 = arc.take(at)
    exact = (j == last) | (a0 == where)
    width = arc.take(ahead) - a0
    np.copyto(width, 1.0, where=exact)
    offset = where - a0
    out = []
    for coord in (x, y):
        v0 = coord.take(at)
        value = coord.take(ahead) - v0
        value /= width  # the slope
        value *= offset
        value += v0
        np.copyto(value, v0, where=exact)
        out.append(value)
    # A polyline of no length: its first point, n times.
    still = total <= 0.0
    if still.any():
        out[0][still] = x[still, :1]
        out[1][still] = y[still, :1]
    return out[0], out[1]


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
    out: FloatArray = canonical_shapes(np.asarray(shape, dtype=float)[None])[0]
    return out


def canonical_shapes(shapes: FloatArray) -> FloatArray:
    """:func:`canonical_shape` of ``(K, n, 2)`` shapes at once."""
    x = shapes[:, :, 0] - shapes[:, :, 0].mean(axis=1, keepdims=True)
    y = shapes[:, :, 1] - shapes[:, :, 1].mean(axis=1, keepdims=True)
    x0, y0 = x[:, 0], y[:, 0]
    angle = math.pi - np.arctan2(y0, x0)
    c, s = np.cos(angle), np.sin(angle)
    # A first point at the centre: no rotation defines it; keep the shape as it is.
    centre = np.hypot(x0, y0) < 1e-12
    c[centre], s[centre] = 1.0, 0.0
    # Row vectors times [[c, s], [-s, c]]: x' = c x - s y, y' = s x + c y.
    out = np.empty(shapes.shape)
    out[:, :, 0] = c[:, None] * x - s[:, None] * y
    out[:, :, 1] = s[:, None] * x + c[:, None] * y
    return out


@dataclass(frozen=True, eq=False)
class ReferenceBank:
    """Every directed path of a map resampled, centred and stored for vectorised matching.

    Attributes:
        names: directed path names, in the map's order (the state order of the filter).
        shapes: ``(U, n, 2)`` distinct canonical reference shapes.
        flat: ``(U, 2n)`` the same, flattened ``x0, y0, x1, y1, ...``.
        x, y: ``(U, n)`` the same, one coordinate each (what matching reads).
        shape_of: ``(M,)`` index into ``shapes`` for each directed path.
        lengths_m: ``(M,)`` reference lengths.
        shape_lengths_m: ``(U,)`` arc length of each resampled shape (what the scale
            of an alignment compares with a resampled segment's).
        sorted_lengths_m: ``(M,)`` the directed paths' resampled lengths, ascending
            (how many paths have a length in a band: two binary searches).
        by_length: ``(M,)`` the directed paths in order of resampled length
            (``sorted_lengths_m`` is theirs): the paths of a length band are a slice.
    """

    names: tuple[str, ...]
    shapes: FloatArray
    flat: FloatArray
    shape_of: IntArray
    lengths_m: FloatArray
    x: FloatArray
    y: FloatArray
    shape_lengths_m: FloatArray
    sorted_lengths_m: FloatArray
    by_length: IntArray

    @property
    def points(self) -> int:
        return int(self.shapes.shape[1])

    @classmethod
    def build(cls, the_map: Map, points: int) -> ReferenceBank:
        """Resample every directed path's reference geometry to ``points`` points."""
        names = tuple(the_map.directed_paths)
        paths = [the_map.directed_paths[n] for n in names]
        # In blocks: resampling all 160,000 paths of a 200x200 grid at once held a dozen
        # (M, n) temporaries, 0.7 GB; a block's rows come out the same (row by row).
        blocks = (
            _canonical_block([p.geometry for p in paths[at : at + BUILD_BLOCK]], points)
            for at in range(0, len(paths), BUILD_BLOCK)
        )
        shapes, inverse = _distinct(blocks, len(names), points)
        lengths = np.array([p.length_m for p in paths])
        return cls._from_distinct(names, shapes, inverse, lengths)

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
        shapes, inverse = _distinct([canon], len(names), canon.shape[1])
        return cls._from_distinct(names, shapes, inverse, lengths_m)

    @classmethod
    def _from_distinct(
        cls, names: tuple[str, ...], shapes: FloatArray, inverse: IntArray, lengths_m: FloatArray
    ) -> ReferenceBank:
        shape_lengths = polyline_lengths(shapes[:, :, 0], shapes[:, :, 1])
        order = np.argsort(shape_lengths[inverse], kind="stable")
        return cls(
            names=names,
            shapes=shapes,
            flat=shapes.reshape(shapes.shape[0], -1),
            shape_of=inverse,
            lengths_m=np.asarray(lengths_m, dtype=float),
            x=np.ascontiguousarray(shapes[:, :, 0]),
            y=np.ascontiguousarray(shapes[:, :, 1]),
            shape_lengths_m=shape_lengths,
            sorted_lengths_m=shape_lengths[inverse][order],
            by_length=order,
        )


BUILD_BLOCK = 4096
"""Directed paths resampled at a time by :meth:`ReferenceBank.build` (a few MB)."""


def _canonical_block(geometries: list[tuple[tuple[float, float], ...]], points: int) -> FloatArray:
    """Canonical resampled shapes ``(K, points, 2)`` of ``geometries``, in their order."""
    canon = np.empty((len(geometries), points, 2))
    # Batched by the number of geometry points (a grid has a handful of kinds).
    by_size: dict[int, list[int]] = {}
    for i, geometry in enumerate(geometries):
        by_size.setdefault(len(geometry), []).append(i)
    for members in by_size.values():
        stacked = np.array([geometries[i] for i in members], dtype=float)
        canon[members] = canonical_shapes(resample_batch(stacked, points))
    return canon


def _distinct(blocks: Iterable[FloatArray], count: int, points: int) -> tuple[FloatArray, IntArray]:
    """The distinct shapes of ``count`` canonical shapes given block by block, in order
    of first appearance, and the index among them of each shape.

    Rows equal once rounded share an entry (a dict of row bytes: np.unique(axis=0) sorts
    40,000 rows of 100 numbers, 20x slower); adding 0.0 makes -0.0 and 0.0 one key.
    """
    seen: dict[bytes, int] = {}
    kept: list[FloatArray] = []
    inverse = np.empty(count, dtype=np.intp)
    at = 0
    for block in blocks:
        key = np.round(block.reshape(block.shape[0], -1), DEDUPE_DECIMALS) + 0.0
        first: list[int] = []
        for i, row in enumerate(key):
            known = len(seen)
            entry = seen.setdefault(row.tobytes(), known)
            if entry == known:
                first.append(i)
            inverse[at + i] = entry
        kept.append(block[first])
        at += block.shape[0]
    shapes = np.concatenate(kept) if kept else np.empty((0, points, 2))
    return np.ascontiguousarray(shapes), inverse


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
    points = np.asarray(xy, dtype=float).reshape(1, -1, 2)
    costs: FloatArray = shape_costs_batch(bank, points, scale_min, scale_max)[0]
    return costs


def shape_costs_batch(
    bank: ReferenceBank, xy: npt.ArrayLike, scale_min: float = 0.95, scale_max: float = 1.05
) -> FloatArray:
    """:func:`shape_costs` of K segments of k points each at once: ``(K, k, 2)`` ▶ ``(K, U)``.

    Every operation works along a segment's row (or its row against each reference),
    so row k is bit for bit what the segment gives alone (:func:`shape_costs` is this
    with K = 1). A row with a non-finite value costs ``inf`` against every shape.
    """
    points = np.asarray(xy, dtype=float)
    resampled = Resampled.of(points[:, :, 0], points[:, :, 1], bank.points)
    return resampled_costs(bank, resampled, scale_min, scale_max)


@dataclass(frozen=True, eq=False)
class Resampled:
    """K segments resampled by arc length to a bank's point count, centred: what
    matching reads. Segments of different sample counts are resampled apart and
    joined (:meth:`concatenate`), then matched at once."""

    x: FloatArray
    """(K, n) centred x of the resampled points (0 for a non-finite segment)."""
    y: FloatArray
    finite: npt.NDArray[np.bool_]
    """(K,) whether the segment's samples were all finite."""

    @classmethod
    def of(cls, x: npt.ArrayLike, y: npt.ArrayLike, points: int) -> Resampled:
        """Resample ``(K, k)`` coordinates of K segments to ``points`` points each."""
        xs = np.ascontiguousarray(x, dtype=float)
        ys = np.ascontiguousarray(y, dtype=float)
        # A NaN or an infinity anywhere in a row makes its sum non-finite (as does a sum
        # past 1e308 m, which is no segment either).
        finite = np.isfinite(np.add.reduce(xs, axis=1) + np.add.reduce(ys, axis=1))
        if not finite.all():
            xs = np.where(finite[:, None], xs, 0.0)
            ys = np.where(finite[:, None], ys, 0.0)
        zx, zy = _resample_rows(xs, ys, points)
        zx -= np.add.reduce(zx, axis=1, keepdims=True) / points  # the mean, as np.mean has it
        zy -= np.add.reduce(zy, axis=1, keepdims=True) / points
        return cls(zx, zy, finite)

    @classmethod
    def concatenate(cls, parts: list[Resampled]) -> Resampled:
        """The segments of ``parts``, in order."""
        if len(parts) == 1:
            return parts[0]
        return cls(
            np.concatenate([p.x for p in parts]),
            np.concatenate([p.y for p in parts]),
            np.concatenate([p.finite for p in parts]),
        )

    def take(self, rows: IntArray) -> Resampled:
        """The segments ``rows``, in that order."""
        return Resampled(self.x[rows], self.y[rows], self.finite[rows])


def resampled_costs(
    bank: ReferenceBank, segments: Resampled, scale_min: float = 0.95, scale_max: float = 1.05
) -> FloatArray:
    """J of resampled segments against every distinct shape of the bank: ``(K, U)``."""
    zx, zy = segments.x, segments.y
    # The sums over the points of the inner and cross products of the centred points
    # with each reference give the best proper rotation, atan2(cross, dot).
    dot = np.einsum("kn,un->ku", zx, bank.x)
    dot += np.einsum("kn,un->ku", zy, bank.y)
    cross = np.einsum("kn,un->ku", zx, bank.y)
    cross -= np.einsum("kn,un->ku", zy, bank.x)
    norm = np.hypot(dot, cross)  # the best proper rotation's inner product
    energy = np.add.reduce(zx * zx + zy * zy, axis=-1)  # (K,)
    extent = energy > _TINY
    # s R(theta) with s = clip(norm / energy) and (cos, sin) = (dot, cross) / norm, as
    # c0 = s cos, c1 = s sin; norm == 0 (no best rotation) and a segment of no extent
    # (nothing to rotate or scale) give 0.
    safe = np.where(extent, energy, 1.0)[:, None]
    factor = np.minimum(np.maximum(norm / safe, scale_min), scale_max)  # the clipped scale
    factor /= np.maximum(norm, _TINY)
    factor *= extent[:, None]
    c0 = dot * factor
    c1 = cross * factor
    count, shapes = c0.shape
    costs: FloatArray
    if count >= shapes:  # many segments, few shapes: one shape against all segments at once
        costs = np.empty((count, shapes))
        work = (np.empty(zx.shape), np.empty(zx.shape), np.empty(zx.shape))
        for u in range(shapes):
            costs[:, u] = _residual_sums(
                bank.x[u], bank.y[u], c0[:, u : u + 1], c1[:, u : u + 1], zx, zy, work
            )
    else:  # one segment (or a few) against many shapes: all at once
        costs = _residual_sums(
            bank.x, bank.y, c0[:, :, None], c1[:, :, None], zx[:, None, :], zy[:, None, :]
        )
    if not segments.finite.all():
        costs[~segments.finite] = math.inf
    return costs


def _residual_sums(
    rx: FloatArray,
    ry: FloatArray,
    c0: FloatArray,
    c1: FloatArray,
    zx: FloatArray,
    zy: FloatArray,
    work: tuple[FloatArray, FloatArray, FloatArray] | None = None,
) -> FloatArray:
    """J: the sum over the points of ``|r - (c0 + i c1)(zx + i zy)|``, broadcast.

    The same operations in the same order whatever the broadcast shapes (and the sum
    runs along the points, the last axis), so both of its callers' layouts give the
    same numbers bit for bit. ``work``: three arrays of the broadcast shape to compute
    in (None: new ones).
    """
    # No work arrays: the first products allocate them (np.broadcast_shapes and three
    # np.empty cost a small dense step some 8 us).
    dx, dy, t = (None, None, None) if work is None else work
    dx = np.multiply(c0, zx, out=dx)
    t = np.multiply(c1, zy, out=t)
    dx -= t
    np.subtract(rx, dx, out=dx)
    dy = np.multiply(c0, zy, out=dy)
    np.multiply(c1, zx, out=t)
    dy += t
    np.subtract(ry, dy, out=dy)
    dx *= dx
    dy *= dy
    dx += dy
    np.sqrt(dx, out=dx)
    sums: FloatArray = np.add.reduce(dx, axis=-1)
    return sums


PAIR_BLOCK = 512
"""Pairs :func:`pair_costs` measures at a time: a block's (P, n) temporaries stay in the
cache (a few thousand pairs at once ran at half the speed, memory bound)."""


def pair_costs(
    bank: ReferenceBank,
    segments: Resampled,
    energy: FloatArray,
    rows: IntArray,
    shapes: IntArray,
    scale_min: float = 0.95,
    scale_max: float = 1.05,
) -> FloatArray:
    """J of segment ``rows[p]`` against bank shape ``shapes[p]``, for P chosen pairs.

    The alignment and cost of :func:`resampled_costs` (best proper rotation, clipped
    least-squares scale, sum of distances), on gathered ``(P, n)`` rows. Real
    arithmetic only, every sum along one pair's points: a pair's J is the same
    whatever the other pairs (numpy's complex loops may fuse a multiply and an add,
    differently in their vector body and their tail, so they are not used), so the
    pairs are measured :data:`PAIR_BLOCK` at a time. It may differ from
    :func:`resampled_costs`, which sums with einsum, in the last bits.

    Args:
        energy: ``(K,)`` each segment's :func:`segment_energies`.
        rows, shapes: ``(P,)`` segment row and bank shape of each pair.
    Returns:
        ``(P,)`` costs in metres (a non-finite segment's pairs are the caller's to
        discard: :class:`Resampled` zeroed its points).
    """
    count = rows.shape[0]
    if count <= PAIR_BLOCK:
        return _pair_block(bank, segments, energy, rows, shapes, scale_min, scale_max, None)
    out = np.empty(count)
    block = np.empty((PAIR_BLOCK, bank.points))
    work = (block, np.empty_like(block), np.empty_like(block))
    for at in range(0, count, PAIR_BLOCK):
        end = min(at + PAIR_BLOCK, count)
        buffers = tuple(w[: end - at] for w in work)
        out[at:end] = _pair_block(
            bank, segments, energy, rows[at:end], shapes[at:end], scale_min, scale_max, buffers
        )
    return out


def _pair_block(
    bank: ReferenceBank,
    segments: Resampled,
    energy: FloatArray,
    rows: IntArray,
    shapes: IntArray,
    scale_min: float,
    scale_max: float,
    work: tuple[FloatArray, ...] | None,
) -> FloatArray:
    """:func:`pair_costs` of one block of pairs (``work``: three ``(P, n)`` arrays)."""
    rx, ry = bank.x.take(shapes, axis=0), bank.y.take(shapes, axis=0)
    if segments.x.shape[0] == 1:  # one segment: broadcast it (real arithmetic: the same bits)
        zx, zy, pair_energy = segments.x, segments.y, energy
    else:
        zx, zy = segments.x.take(rows, axis=0), segments.y.take(rows, axis=0)
        pair_energy = energy[rows]
    if work is None:
        work = (np.empty(rx.shape), np.empty(rx.shape), np.empty(rx.shape))
    a, b, c = work
    # dot = sum(zx rx + zy ry), cross = sum(zx ry - zy rx), in the work arrays.
    np.multiply(zx, rx, out=a)
    np.multiply(zy, ry, out=b)
    a += b
    dot = np.add.reduce(a, axis=1)
    np.multiply(zx, ry, out=a)
    np.multiply(zy, rx, out=b)
    a -= b
    cross = np.add.reduce(a, axis=1)
    norm = np.sqrt(dot * dot + cross * cross)
    extent = pair_energy > _TINY
    # As in resampled_costs: the clipped scale over the norm; 0 without a best rotation
    # (norm 0) or for a segment of no extent.
    factor = np.minimum(np.maximum(norm / np.where(extent, pair_energy, 1.0), scale_min), scale_max)
    factor /= np.maximum(norm, _TINY)
    factor *= extent
    c0 = (dot * factor)[:, None]
    c1 = (cross * factor)[:, None]
    return _residual_sums(rx, ry, c0, c1, zx, zy, (a, b, c))


def segment_energies(segments: Resampled) -> FloatArray:
    """``(K,)`` the sum of squared distances of each segment's points from its centre."""
    energy: FloatArray = np.add.reduce(segments.x * segments.x + segments.y * segments.y, axis=1)
    return energy


def polyline_lengths(x: FloatArray, y: FloatArray) -> FloatArray:
    """``(K,)`` arc length of each of K polylines given as ``(K, n)`` coordinates."""
    dx = x[:, 1:] - x[:, :-1]
    dy = y[:, 1:] - y[:, :-1]
    dx *= dx
    dy *= dy
    dx += dy
    lengths: FloatArray = np.add.reduce(np.sqrt(dx, out=dx), axis=1)
    return lengths


def log_likelihoods(costs: FloatArray, tau_m: float, gate_m: float) -> FloatArray:
    """``log L = logaddexp(-J / tau, -J_gate / tau)`` per path (see the module docstring)."""
    return np.logaddexp(-costs / tau_m, -gate_m / tau_m)

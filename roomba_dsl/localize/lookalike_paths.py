"""Directed paths the filter cannot tell apart: no history of a few segments separates them.

Stage: beside the localisability check (:mod:`roomba_dsl.localize.localisability`),
on its :class:`~roomba_dsl.localize.localisability.LookalikeModel`. Input: the model,
the history depth and the confidence an arrival needs; output: the pairs of directed
paths that every history of ``depth + 1`` segments leaves alike, grouped, and whether
any history however long would tell them apart. Pure: no files, no printing.

**The question.** The robot arriving on ``p`` has seen ``p``'s shape and mark and,
before it, the turn made at ``p``'s start and the segments further back. A history
ending on ``p`` is drawn backwards as the check draws it: at each crossroad from a way
in that is not the reverse of the path after it (a U-turn only at a dead end). Each
way in gives one turn, so a history is a sequence of turns, and ``q`` can explain it
when ``q`` has a history of the same turns whose segments look the same. What ``q``
loses against ``p`` on such a history is the sum, over its segments, of the expected
log-likelihood ratios the filter uses: the shape's (the check's aligned cost, floored
as the filter floors it), the stripe reading's (the profile's mark sensing) and the
rotation's (the profile's turn spread, at the nominal rotations). ``q`` shadows ``p``
when on every history of ``p`` that loss stays below ``log(c / (1 - c))`` (``c`` the
confidence an arrival needs): the filter then keeps more than ``1 - c`` of ``p``'s
belief on ``q`` whatever the robot drove. Two paths are **alike** when each shadows
the other; alike paths that arrive at different crossroads are what the listing shows.

**Computing it.** The loss obeys a recursion over the depth::

    D_k(p, q) = c(p, q) + max over p's turns t of (rot_t(p, q) + D_k-1(pred_t p, pred_t q))

(infinite where ``q`` lacks one of ``p``'s turns), and every term is at least zero, so
each pair alike at depth ``k`` is alike at ``k - 1`` and its two paths' ways in are alike
pairwise. Paths of the same shape, mark and turns all the way back (a floor of one aisle
length has thousands) are one class with loss 0 and are never paired; the recursion runs
on pairs of those classes. The first round's candidates come from a hash join over each
class's own shape and its ways in's, each shape put in a bucket of log length one
"alike" wide (measured on the map's shapes), so alike shapes are in the same or a next
bucket; the rounds after take the children of the pairs left. A generated 100x100
grid's 39,608 paths, 0.9 million pairs alike over two segments, cost about 2.8 s of CPU,
the first round most of it (``benchmarks/bench_lookalike_paths.py``).

**For ever.** Rounds past the depth go on until nothing changes (the classes, their
pairs, the losses): the classes then are what no history however long tells apart, a
symmetry of the map. A fixed point not reached within :data:`PERMANENT_ROUNDS` is not
claimed.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from roomba_dsl.errors import Diagnostic, Severity, Span
from roomba_dsl.localize.localisability import DEPTH, LookalikeModel
from roomba_dsl.map.model import Turn

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
Int64Array = npt.NDArray[np.int64]

TURNS = (Turn.LEFT, Turn.STRAIGHT, Turn.RIGHT, Turn.BACK)
"""The slots of a path's ways in: one per turn (each branch gives one turn)."""
PERMANENT_ROUNDS = 64
"""Rounds past the depth to look for a fixed point (a symmetry no history breaks); an
even 100x100 grid reaches it in about 50."""
_UNCHANGED = 1e-9
"""A loss that grew less than this in a round did not grow."""


@dataclass(frozen=True, slots=True)
class LookalikeClass:
    """Directed paths linked by alike pairs, arriving at more than one crossroad."""

    paths: tuple[str, ...]
    """In the map's order."""
    destinations: tuple[str, ...]
    """The crossroad each of ``paths`` arrives at."""
    pairs: int
    """Alike pairs among ``paths`` arriving at different crossroads (every two of them
    when the paths are one shape; fewer where lengths differ by less than the noise)."""
    permanent: bool
    """No history however long tells these pairs apart: the map is symmetric here."""

    @property
    def crossroads(self) -> tuple[str, ...]:
        """Where the paths arrive, each once."""
        return tuple(dict.fromkeys(self.destinations))


@dataclass(frozen=True, slots=True)
class LookalikePaths:
    """The listing: classes of alike paths, and how far back the last pair stays alike."""

    depth: int
    classes: tuple[LookalikeClass, ...]
    """Largest first."""
    alike_by_segments: tuple[int, ...]
    """Alike pairs (unordered, arriving at different crossroads) over 1, 2, ...,
    ``depth + 1`` segments: how fast the map's history tells its places apart."""


@dataclass(frozen=True, slots=True)
class _Pairs:
    """Unordered pairs of classes ``a < b`` as sorted codes ``a * C + b``, with both losses."""

    codes: Int64Array
    forward: FloatArray
    """``D(a, b)``: what ``a``'s histories lose when taken for ``b``'s."""
    backward: FloatArray
    """``D(b, a)``."""

    def split(self, count: int) -> tuple[IntArray, IntArray]:
        a, b = np.divmod(self.codes, count)
        return a.astype(np.intp), b.astype(np.intp)


@dataclass(frozen=True, slots=True)
class _Round:
    """The paths no history of this many segments tells apart at all (the same shapes,
    marks and turns: one class, loss 0), and the pairs of those classes that are alike."""

    label: IntArray
    """(N,) each path's class."""
    first: IntArray
    """(C,) a path of each class."""
    pairs: _Pairs

    @property
    def count(self) -> int:
        return int(self.first.shape[0])


@dataclass(frozen=True, slots=True)
class _Ways:
    """Each path's ways in, one slot per turn, and what a turn there costs to mistake."""

    pred: IntArray
    """(N, 4) the path arriving where each one starts, per slot of :data:`TURNS` (-1: none)."""
    rotation: IntArray
    """(N, 4) the nominal rotation of that turn, as an index into ``rotation_cost``."""
    rotation_cost: FloatArray
    """(V, V) what a rotation measured at one nominal rotation loses against another
    (a grid has a few distinct ones)."""


def lookalike_paths(
    model: LookalikeModel, confidence: float, *, depth: int = DEPTH
) -> LookalikePaths:
    """The directed paths that every history of ``depth + 1`` segments leaves alike
    (module docstring), grouped into classes.

    Args:
        confidence: what an arrival needs (the pilot's threshold, e.g. 0.95).

    Raises:
        ValueError: ``depth`` below 1, or ``confidence`` not between 0.5 and 1.
    """
    if depth < 1 or not 0.5 < confidence < 1.0:
        raise ValueError(f"depth {depth} and confidence {confidence}: want >= 1 and 0.5-1")
    threshold = math.log(confidence / (1.0 - confidence))
    ways = _ways(model)
    node = _NodeCost(model)
    step = _first_round(model, ways, node, threshold)
    counts = [_count_apart(model, step)]
    for _ in range(1, depth):
        step = _next_round(ways, node, step, threshold)
        counts.append(_count_apart(model, step))
    groups = _groups(model, step)
    fixed = _fixed_point(model, ways, node, step, threshold)
    lasting = set() if fixed is None else set(_groups(model, fixed))
    classes = [
        LookalikeClass(
            paths=tuple(model.names[i] for i in members),
            destinations=tuple(model.crossroads[model.destination[i]] for i in members),
            pairs=pairs,
            permanent=(members, pairs) in lasting,
        )
        for members, pairs in groups
    ]
    classes.sort(key=lambda c: (-len(c.paths), c.paths))
    return LookalikePaths(depth, tuple(classes), tuple(counts))


class _NodeCost:
    """``c(p, q)``: the expected log-likelihood ``p``'s own segment loses when taken for
    ``q``'s: its shape's, and its stripe reading's where the map has marks."""

    def __init__(self, model: LookalikeModel) -> None:
        self.shape_of = model.shape_of
        self.shape = np.maximum(-model.shape_llr, 0.0)  # [drive of u, against v]
        self.marks = model.marks if model.marks.any() else None
        table = model.sensing.log_table  # [read, true]
        # [true m, taken for m']: the sum over reads k of p(k | m) (log p(k | m) - log p(k | m')).
        gain = table[:, :, None] - table[:, None, :]
        self.mark = np.einsum("km,kmn->mn", np.exp(table), gain)

    def of(self, p: IntArray, q: IntArray) -> FloatArray:
        """``c(p[i], q[i])``."""
        return self.both(p, q)[0]

    def both(self, p: IntArray, q: IntArray) -> tuple[FloatArray, FloatArray]:
        """``c(p[i], q[i])`` and ``c(q[i], p[i])``, from one look-up of the shapes."""
        u, v = self.shape_of[p], self.shape_of[q]
        size = self.shape.shape[0]
        flat = self.shape.reshape(-1)
        ahead, back = flat[u * size + v], flat[v * size + u]
        if self.marks is not None:
            m, k = self.marks[p], self.marks[q]
            ahead, back = ahead + self.mark[m, k], back + self.mark[k, m]
        return ahead, back


def _ways(model: LookalikeModel) -> _Ways:
    """The ways in of each path as the check's histories take them (no U-turn but at a
    dead end), and the rotations of those turns."""
    the_map, index = model.the_map, model.index
    pred = np.full((model.size, len(TURNS)), -1, dtype=np.intp)
    for i, name in enumerate(model.names):
        reverse = the_map.reverse_of(name)
        ways_in = the_map.arriving(the_map.directed_paths[name].origin)
        onward = [dp for dp in ways_in if dp.name != reverse] or ways_in
        for dp in onward:
            turn = the_map.turn(dp.name, name)
            assert turn is not None  # it arrives where ``name`` departs
            pred[i, TURNS.index(turn)] = index[dp.name]
    rotation = model.depart_rad[:, None] - model.arrive_rad[np.maximum(pred, 0)]
    rotation = np.round((rotation + math.pi) % (2 * math.pi) - math.pi, 9)
    values, which = np.unique(np.where(pred >= 0, rotation, 0.0), return_inverse=True)
    at = model.rotation.log_likelihood(values, values)  # measured at its own nominal
    cost = at[:, None] - model.rotation.log_likelihood(values[:, None], values[None, :])
    return _Ways(pred, which.reshape(pred.shape).astype(np.intp), cost)


def _buckets(model: LookalikeModel, node: _NodeCost, threshold: float) -> IntArray:
    """Each path's bucket of log length: alike shapes (cost below ``threshold`` both
    ways) lie in the same or a next bucket, the width being the widest alike pair's."""
    length = np.zeros(model.shape_llr.shape[0])
    lengths = np.array([model.the_map.directed_paths[n].length_m for n in model.names])
    length[model.shape_of] = lengths  # the bank merges shapes up to a rigid motion: one length
    log_length = np.log(np.maximum(length, 1e-6))
    alike = np.maximum(node.shape, node.shape.T) < threshold
    spread = np.abs(log_length[:, None] - log_length[None, :])
    width = float(np.max(np.where(alike, spread, 0.0))) * (1.0 + 1e-9) + 1e-12
    bucket = np.floor((log_length - log_length.min()) / width).astype(np.intp)
    out: IntArray = bucket[model.shape_of]
    return out


def _refine(ways: _Ways, label: IntArray) -> IntArray:
    """Each path's class one segment further back: the same class before, and in each
    slot the same way in's class (or none) with the same nominal rotation."""
    slots = np.where(ways.pred >= 0, label[np.maximum(ways.pred, 0)], -1)
    out = label.astype(np.int64)
    # One column at a time into a key of at most N * (column's values): stays in int64.
    for column in (*slots.T, *ways.rotation.T):
        values = column.astype(np.int64) + 1
        _, inverse = np.unique(out * (int(values.max()) + 1) + values, return_inverse=True)
        out = inverse.reshape(-1)
    refined: IntArray = out.astype(np.intp)
    return refined


def _first_round(model: LookalikeModel, ways: _Ways, node: _NodeCost, threshold: float) -> _Round:
    """The classes over two segments and their alike pairs: candidates from a hash join
    on the buckets of each class's own shape and its ways in's, then their losses."""
    _, own = np.unique(np.stack([model.shape_of, model.marks], axis=1), axis=0, return_inverse=True)
    label = _refine(ways, own.reshape(-1).astype(np.intp))
    _, first = np.unique(label, return_index=True)
    bucket = _buckets(model, node, threshold)
    pred = ways.pred[first]
    # Coordinates: the class's own bucket and each slot's way in's, from 2 up (0: no
    # way in there; a next bucket down stays above it).
    coords = np.concatenate([bucket[first][:, None], np.where(pred >= 0, bucket[pred], -2)], axis=1)
    coords = coords + 2
    base = int(coords.max()) + 2
    keys = _encode(coords, base)
    unique, head, group = np.unique(keys, return_index=True, return_inverse=True)
    present = coords[head] > 0
    owners, found = [], []
    for offsets in itertools.product((-1, 0, 1), repeat=coords.shape[1]):
        shift = np.array(offsets)
        valid = np.flatnonzero(np.all(present | (shift == 0), axis=1))
        probe = _encode(coords[head][valid] + shift, base)
        at = np.minimum(np.searchsorted(unique, probe), unique.shape[0] - 1)
        hit = (unique[at] == probe) & (at >= valid)  # each unordered pair of groups once
        owners.append(valid[hit])
        found.append(at[hit])
    group = group.reshape(-1)
    a, b = _expand(group, np.concatenate(owners), np.concatenate(found))
    keep = np.flatnonzero((group[a] != group[b]) | (a < b))  # a group with itself: once
    a, b = np.minimum(a[keep], b[keep]), np.maximum(a[keep], b[keep])
    keep, forward, backward = _first_losses(ways, node, first, a, b, threshold)
    codes = a[keep].astype(np.int64) * first.shape[0] + b[keep]
    order = np.argsort(codes)
    return _Round(label, first, _Pairs(codes[order], forward[order], backward[order]))


def _first_losses(
    ways: _Ways, node: _NodeCost, first: IntArray, a: IntArray, b: IntArray, threshold: float
) -> tuple[IntArray, FloatArray, FloatArray]:
    """:func:`_losses` over two segments, on columns of the classes' own shapes and
    their ways in's (the hash join's candidates are many: one gather each)."""
    paths = np.concatenate([first[:, None], ways.pred[first]], axis=1)
    shape = np.where(paths >= 0, node.shape_of[np.maximum(paths, 0)], -1)
    marks = (
        np.where(paths >= 0, node.marks[np.maximum(paths, 0)], 0)
        if node.marks is not None
        else None
    )
    rotation = ways.rotation[first]
    size = node.shape.shape[0]
    flat = node.shape.reshape(-1)
    keep = np.arange(a.shape[0])
    forward = np.zeros(a.shape[0])
    backward = np.zeros(a.shape[0])
    worst_f = np.zeros(a.shape[0])
    worst_b = np.zeros(a.shape[0])
    for column in range(shape.shape[1]):
        u, v = shape[a, column], shape[b, column]
        ok = (u >= 0) == (v >= 0)
        both = ok & (u >= 0)
        ahead = np.where(both, flat[u * size + v], 0.0)
        back = np.where(both, flat[v * size + u], 0.0)
        if marks is not None:
            m, k = marks[a, column], marks[b, column]
            ahead, back = ahead + node.mark[m, k], back + node.mark[k, m]
        if column == 0:
            forward, backward = ahead, back
        else:
            turn = ways.rotation_cost[rotation[a, column - 1], rotation[b, column - 1]]
            worst_f = np.maximum(worst_f, np.where(both, turn + ahead, 0.0))
            worst_b = np.maximum(worst_b, np.where(both, turn + back, 0.0))
        ok &= np.maximum(forward + worst_f, backward + worst_b) < threshold
        if not ok.all():  # drop the pairs already over, before the next gathers
            keep, a, b = keep[ok], a[ok], b[ok]
            forward, backward, worst_f, worst_b = (
                forward[ok],
                backward[ok],
                worst_f[ok],
                worst_b[ok],
            )
    return keep, forward + worst_f, backward + worst_b


def _encode(coords: IntArray, base: int) -> Int64Array:
    out = np.zeros(coords.shape[0], dtype=np.int64)
    for column in range(coords.shape[1]):
        out = out * base + coords[:, column]
    return out


def _expand(group: IntArray, left: IntArray, right: IntArray) -> tuple[IntArray, IntArray]:
    """Every pair of paths, one of group ``left[i]`` and one of group ``right[i]``."""
    order = np.argsort(group, kind="stable")
    sizes = np.bincount(group)
    starts = np.cumsum(sizes) - sizes
    if np.all(sizes == 1):  # a grid: every path's coordinates differ
        return order[left], order[right]
    count = sizes[left] * sizes[right]
    pair = np.repeat(np.arange(left.shape[0]), count)
    within = np.arange(pair.shape[0]) - np.repeat(np.cumsum(count) - count, count)
    width = sizes[right][pair]
    return order[starts[left][pair] + within // width], order[starts[right][pair] + within % width]


def _losses(
    ways: _Ways,
    node: _NodeCost,
    p: IntArray,
    q: IntArray,
    before: Callable[[IntArray, IntArray], tuple[FloatArray, FloatArray]],
    threshold: float,
) -> tuple[IntArray, FloatArray, FloatArray]:
    """Of the pairs ``(p[i], q[i])``, those whose ``D_k`` both ways is below
    ``threshold``: their indices and the two losses, from ``before(a, b)`` = the ways
    in's ``D_k-1`` both ways (inf: not alike). Every term is at least zero, so a pair is
    dropped at the first that puts it over."""
    keep = np.arange(p.shape[0])
    forward, backward = node.both(p, q)
    worst_f, worst_b = np.zeros(p.shape[0]), np.zeros(p.shape[0])
    for slot in range(len(TURNS)):
        ok = np.flatnonzero(np.maximum(forward + worst_f, backward + worst_b) < threshold)
        a, b = ways.pred[p[keep[ok]], slot], ways.pred[q[keep[ok]], slot]
        same = (a >= 0) == (b >= 0)
        ok, a, b = ok[same], a[same], b[same]
        keep, forward, backward = keep[ok], forward[ok], backward[ok]
        worst_f, worst_b = worst_f[ok], worst_b[ok]
        both = np.flatnonzero(a >= 0)
        rotation = ways.rotation[:, slot]
        turn = ways.rotation_cost[rotation[p[keep[both]]], rotation[q[keep[both]]]]
        ahead, back = before(a[both], b[both])
        worst_f[both] = np.maximum(worst_f[both], turn + ahead)
        worst_b[both] = np.maximum(worst_b[both], turn + back)
    forward, backward = forward + worst_f, backward + worst_b
    ok = np.flatnonzero(np.maximum(forward, backward) < threshold)
    return keep[ok], forward[ok], backward[ok]


def _next_round(ways: _Ways, node: _NodeCost, before: _Round, threshold: float) -> _Round:
    """The classes one segment further back, and their pairs still alike: the children
    of each alike pair, and of each class split in two or more."""
    label = _refine(ways, before.label)
    _, first = np.unique(label, return_index=True)
    parent = before.label[first]  # each new class's class before
    order = np.argsort(parent, kind="stable")
    sizes = np.bincount(parent, minlength=before.count)
    a, b = before.pairs.split(before.count)
    left, right = _expand(parent[order], a, b) if a.shape[0] else (a, b)
    split = np.flatnonzero(sizes > 1)
    inner_a, inner_b = _expand(parent[order], split, split) if split.shape[0] else (split, split)
    inner = inner_a < inner_b
    # Positions in ``order`` ▶ the new classes, smaller first.
    x = order[np.concatenate([left, inner_a[inner]])]
    y = order[np.concatenate([right, inner_b[inner]])]
    x, y = np.minimum(x, y), np.maximum(x, y)
    keep, forward, backward = _losses(ways, node, first[x], first[y], _lookup(before), threshold)
    codes = x[keep].astype(np.int64) * first.shape[0] + y[keep]
    at = np.argsort(codes)
    return _Round(label, first, _Pairs(codes[at], forward[at], backward[at]))


def _lookup(before: _Round) -> Callable[[IntArray, IntArray], tuple[FloatArray, FloatArray]]:
    """``D`` both ways of the paths ``(a, b)`` from the round before: 0 for one class,
    its pair's losses for an alike pair of classes, inf otherwise."""
    pairs, count = before.pairs, before.count
    codes = pairs.codes

    def look(a: IntArray, b: IntArray) -> tuple[FloatArray, FloatArray]:
        la, lb = before.label[a], before.label[b]
        wanted = np.minimum(la, lb).astype(np.int64) * count + np.maximum(la, lb)
        if codes.shape[0] == 0:
            none = np.where(la == lb, 0.0, np.inf)
            return none, none.copy()
        at = np.minimum(np.searchsorted(codes, wanted), codes.shape[0] - 1)
        found = codes[at] == wanted
        ahead = np.where(la < lb, pairs.forward[at], pairs.backward[at])
        back = np.where(la < lb, pairs.backward[at], pairs.forward[at])
        ahead = np.where(la == lb, 0.0, np.where(found, ahead, np.inf))
        back = np.where(la == lb, 0.0, np.where(found, back, np.inf))
        return ahead, back

    return look


class _Cells:
    """How many paths of each class arrive at each crossroad, to count pairs of paths
    at different crossroads from pairs of classes."""

    def __init__(self, model: LookalikeModel, step: _Round) -> None:
        self.width = len(model.crossroads)
        code = step.label.astype(np.int64) * self.width + model.destination
        self.cells, self.per = np.unique(code, return_counts=True)
        owner = self.cells // self.width
        self.start = np.searchsorted(owner, np.arange(step.count))
        self.spread = np.bincount(owner, minlength=step.count)
        size = np.bincount(step.label, minlength=step.count).astype(np.int64)
        self.size = size
        same = np.bincount(owner, weights=self.per.astype(float) ** 2, minlength=step.count)
        self.within = (size.astype(float) ** 2 - same) / 2  # per class, at different crossroads

    def between(self, a: IntArray, b: IntArray) -> int:
        """Pairs of paths at different crossroads, one of class ``a[i]``, one of ``b[i]``."""
        total = int(np.sum(self.size[a] * self.size[b]))
        spread = self.spread[a]
        lead = np.repeat(np.arange(a.shape[0]), spread)
        offset = np.arange(lead.shape[0]) - np.repeat(np.cumsum(spread) - spread, spread)
        mine = self.start[a][lead] + offset
        wanted = b[lead].astype(np.int64) * self.width + self.cells[mine] % self.width
        at = np.minimum(np.searchsorted(self.cells, wanted), self.cells.shape[0] - 1)
        shared = np.where(self.cells[at] == wanted, self.per[mine] * self.per[at], 0)
        return total - int(np.sum(shared))


def _count_apart(model: LookalikeModel, step: _Round) -> int:
    """Alike pairs of paths arriving at different crossroads: within each class, and
    between the classes of each alike pair."""
    cells = _Cells(model, step)
    a, b = step.pairs.split(step.count)
    return round(float(np.sum(cells.within))) + cells.between(a, b)


def _fixed_point(
    model: LookalikeModel, ways: _Ways, node: _NodeCost, step: _Round, threshold: float
) -> _Round | None:
    """The round from which no further one changes anything (the classes, their pairs
    and the pairs' losses): what no history however long tells apart; None when
    :data:`PERMANENT_ROUNDS` more rounds do not reach it."""
    for _ in range(PERMANENT_ROUNDS):
        after = _next_round(ways, node, step, threshold)
        if (
            after.count == step.count
            and np.array_equal(after.pairs.codes, step.pairs.codes)
            and np.all(after.pairs.forward - step.pairs.forward < _UNCHANGED)
            and np.all(after.pairs.backward - step.pairs.backward < _UNCHANGED)
        ):
            return after
        step = after
    return None


def _groups(model: LookalikeModel, step: _Round) -> list[tuple[tuple[int, ...], int]]:
    """The connected groups of alike paths arriving at more than one crossroad: each as
    its paths (in the map's order) and its alike pairs at different crossroads."""
    a, b = step.pairs.split(step.count)
    root = np.arange(step.count)
    while a.shape[0]:  # every class takes the least root of the pairs it is in
        low = np.minimum(root[a], root[b])
        np.minimum.at(root, a, low)
        np.minimum.at(root, b, low)
        root = root[root]
        if np.array_equal(root[a], root[b]):
            break
    cells = _Cells(model, step)
    of_path = root[step.label]
    # Only groups of two paths or more can hold a pair: one sort, then a slice each.
    order = np.argsort(of_path, kind="stable")
    roots, starts, sizes = np.unique(of_path[order], return_index=True, return_counts=True)
    by_root = np.argsort(root[a], kind="stable")
    pair_roots, pair_starts, pair_counts = np.unique(
        root[a][by_root], return_index=True, return_counts=True
    )
    class_order = np.argsort(root, kind="stable")
    class_roots, class_starts = np.unique(root[class_order], return_index=True)
    class_ends = np.append(class_starts[1:], step.count)
    out = []
    for k in np.flatnonzero(sizes > 1).tolist():
        group = int(roots[k])
        members = np.sort(order[starts[k] : starts[k] + sizes[k]])
        if np.unique(model.destination[members]).shape[0] < 2:
            continue
        at = int(np.searchsorted(pair_roots, group))
        inside = np.zeros(0, dtype=np.intp)
        if at < pair_roots.shape[0] and pair_roots[at] == group:
            inside = by_root[pair_starts[at] : pair_starts[at] + pair_counts[at]]
        c = int(np.searchsorted(class_roots, group))
        classes = class_order[class_starts[c] : class_ends[c]]
        pairs = round(float(np.sum(cells.within[classes]))) + cells.between(a[inside], b[inside])
        out.append((tuple(members.tolist()), pairs))
    return out


SHOWN_IN_MESSAGE = 6
"""Lookalike classes a warning names before it says how many more."""
SYMMETRY = "W503"
"""Places no history however long tells apart (with ``validate --lookalikes``)."""


def symmetry_warnings(listing: LookalikePaths, spans: Mapping[str, Span]) -> list[Diagnostic]:
    """A W503 for each set of crossroads that classes no history however long breaks
    up arrive at, at the first crossroad's key in the map (``spans`` by crossroad): the
    places, not each pair of paths, since one symmetry of the map makes several."""
    places: dict[tuple[str, ...], list[LookalikeClass]] = {}
    for found in listing.classes:
        if found.permanent:
            places.setdefault(tuple(sorted(found.crossroads)), []).append(found)
    out = []
    for crossroads, classes in places.items():
        ways = [" / ".join(c.paths) for c in classes]
        more = len(ways) - SHOWN_IN_MESSAGE
        arriving = "; ".join(ways[:SHOWN_IN_MESSAGE]) + (f"; and {more} more" if more > 0 else "")
        named = ", ".join(crossroads)
        message = (
            f"no history however long tells {named} apart (arriving on {arriving}): the map "
            "is the same around them, so a robot that lost track there cannot find which it is at"
        )
        hint = (
            f"lay a tape mark at one of {named} (`mark: N`), or make a path near one of them "
            "another length or bend"
        )
        span = spans.get(crossroads[0])
        out.append(Diagnostic(SYMMETRY, message, span, hint, Severity.WARNING))
    return out

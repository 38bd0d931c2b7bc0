"""Shortest paths on a graph of numbered nodes: A* (Dijkstra without a heuristic) and
landmark (ALT) lower bounds.

Stage: under :mod:`roomba_dsl.mission.route`, which numbers a map's directed paths and
asks here for routes. Input: adjacency lists ``adjacency[u] = ((v, weight), ...)``
with finite weights >= 0; output: node sequences and their cost. Pure, no map knowledge.

Why not networkx (which the planner used before): on the 39,608 directed paths of a
100x100 grid, building its graph took 1.4 s and each A* search about 30 ms of
dictionary look-ups and a weight callback per edge; lists of tuples and heapq do the
same search in a tenth of that (benchmarks/bench_compile.py).

:func:`astar` without a heuristic pops entries by (cost, push order) and keeps the
first of equal-cost arrivals, as networkx's ``astar_path`` does, so the routes on small
maps are the ones the planner always gave. With a heuristic, estimates within
:data:`TIE_BUCKET` of each other count as equal and the deeper entry goes first: on a
grid, the landmark bounds leave many routes of one estimate (they differ in float
noise only), and diving along one of them instead of widening across all takes a
third fewer steps (118,000 instead of 173,000 for 100 goals on the 100x100 grid). The
route found costs less than :data:`TIE_BUCKET` more than the cheapest.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Collection, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # numpy is imported by the landmarks: small maps and `fmt` start without it
    import numpy as np
    import numpy.typing as npt

TIE_BUCKET = 1e-11
"""Estimates this close are one for A*'s order (far below the tie-breaker weights)."""

Adjacency = Sequence[Sequence[tuple[int, float]]]
Heuristic = Sequence[float]
"""A lower bound of the cost from each node to the target (indexed by node)."""


def astar(
    adjacency: Adjacency,
    source: int,
    target: int | Collection[int],
    heuristic: Heuristic | None = None,
    blocked: Collection[int] = (),
    bounded_by: Sequence[int] | None = None,
) -> tuple[float, tuple[int, ...]] | None:
    """The cheapest path from ``source`` to ``target``, or None when there is none.

    Args:
        target: a node, or a collection of nodes of which any will do (the best).
        heuristic: a consistent lower bound of the cost from each node to the target
            (a list: looking it up is a third of a search's time when it is a call);
            None searches as Dijkstra.
        blocked: nodes no path may enter (the source may be one).
        bounded_by: the entry of ``heuristic`` for each node, when it is not the
            node's own (a directed path takes its arrival crossroad's bound).
    Returns:
        The cost and the nodes from ``source`` to the target reached.
    """
    # A collection target is reached through a sink node that each of its nodes feeds
    # at no cost, so the best of them is found (networkx's way, kept for its order).
    sink = len(adjacency)
    if isinstance(target, int):
        goal, feeds = target, frozenset[int]()
    else:
        goal, feeds = sink, frozenset(target)
    push, pop = heapq.heappush, heapq.heappop
    inf = math.inf
    order = itertools.count(1)
    entry_of: Sequence[int] = range(sink) if bounded_by is None else bounded_by
    queue: list[tuple[float, float, int, int]] = [(0.0, 0.0, 0, source)]
    scale = 1.0 / TIE_BUCKET
    # Per node reached, one list (one look-up per edge; a dictionary each was a third of
    # a search): the best cost pushed (-inf: blocked), its estimate, the node it came
    # from (-1: none), the push that carries them (an entry of an earlier push is
    # stale) and whether it is explored.
    state: dict[int, list[Any]] = {node: [-inf, 0.0, -1, -1, 0] for node in blocked}
    state[source] = [0.0, 0.0, -1, 0, 0]
    get = state.get
    while queue:
        _, _, pushed, node = pop(queue)
        here = state[node]
        if here[4] or here[3] != pushed:
            continue
        cost = here[0]
        if node == goal:
            return cost, _walk_back(node, state, sink)
        here[4] = 1
        edges = adjacency[node]
        if node in feeds:
            edges = (*edges, (sink, 0.0))
        for nxt, weight in edges:
            ncost = cost + weight
            there = get(nxt)
            if there is not None:
                if there[0] <= ncost:
                    continue  # as good a way is known (or the node is blocked)
                h = there[1]
                entry = next(order)
                there[0], there[2], there[3] = ncost, node, entry
            else:
                h = 0.0 if heuristic is None or nxt == sink else heuristic[entry_of[nxt]]
                if h == inf:
                    continue  # the bound says the target cannot be reached from there
                entry = next(order)
                state[nxt] = [ncost, h, node, entry, 0]
            if heuristic is None:
                push(queue, (ncost, 0.0, entry, nxt))
            else:
                push(queue, (math.floor((ncost + h) * scale), -ncost, entry, nxt))
    return None


def _walk_back(node: int, state: dict[int, list[Any]], sink: int) -> tuple[int, ...]:
    path = [] if node == sink else [node]
    parent = state[node][2]
    while parent >= 0:
        path.append(parent)
        parent = state[parent][2]
    path.reverse()
    return tuple(path)


def distances(adjacency: Adjacency, source: int) -> list[float]:
    """Dijkstra: the cost from ``source`` to every node (inf where it cannot reach)."""
    push, pop = heapq.heappush, heapq.heappop
    dist = [math.inf] * len(adjacency)
    dist[source] = 0.0
    queue = [(0.0, source)]
    while queue:
        cost, node = pop(queue)
        if cost > dist[node]:
            continue  # a stale entry
        for nxt, weight in adjacency[node]:
            ncost = cost + weight
            if ncost < dist[nxt]:
                dist[nxt] = ncost
                push(queue, (ncost, nxt))
    return dist


def reverse(adjacency: Adjacency) -> list[tuple[tuple[int, float], ...]]:
    """The adjacency lists with every edge turned round."""
    into: list[list[tuple[int, float]]] = [[] for _ in adjacency]
    for node, edges in enumerate(adjacency):
        for nxt, weight in edges:
            into[nxt].append((node, weight))
    return [tuple(edges) for edges in into]


class Landmarks:
    """ALT bounds: d(x, g) >= d(L, g) - d(L, x) and >= d(x, L) - d(g, L) for a landmark L.

    Differences of exact distances are consistent heuristics. The landmarks are picked
    farthest first: the first is ``first``, each next the node farthest from those
    picked (a grid's corners alone leave its middle loosely bounded).
    """

    def __init__(self, adjacency: Adjacency, count: int, first: int) -> None:
        import numpy as np

        backward = reverse(adjacency)
        ahead_rows: list[list[float]] = []
        back_rows: list[list[float]] = []
        nearest = [math.inf] * len(adjacency)
        mark = first
        for _ in range(min(count, len(adjacency))):
            ahead = distances(adjacency, mark)
            ahead_rows.append(ahead)
            back_rows.append(distances(backward, mark))
            nearest = list(map(min, nearest, ahead))  # both of the graph's length
            mark = _farthest(nearest)
            if nearest[mark] == 0.0:
                break  # every reachable node is a landmark already
        self._from: npt.NDArray[np.float64] = np.array(ahead_rows)
        self._to: npt.NDArray[np.float64] = np.array(back_rows)
        # Where every node reaches every landmark and back, no inf - inf can arise.
        self._finite = bool(np.isfinite(self._from).all() and np.isfinite(self._to).all())

    @property
    def count(self) -> int:
        return len(self._from)

    def bound_to(self, goal: int) -> Heuristic:
        """The lower bound of the cost from every node to ``goal`` (numpy: a search
        asks for thousands of them, and a list lookup is the cheapest)."""
        import numpy as np

        with np.errstate(invalid="ignore"):  # inf - inf: that landmark says nothing
            a = self._from[:, goal : goal + 1] - self._from  # d(L, g) - d(L, x)
            b = self._to - self._to[:, goal : goal + 1]  # d(x, L) - d(g, L)
        if self._finite:
            bound = np.maximum(a, b)
        else:
            inf = np.inf
            a, b = np.nan_to_num(a, nan=-inf, posinf=inf), np.nan_to_num(b, nan=-inf, posinf=inf)
            bound = np.fmax(a, b)
        table: list[float] = np.maximum(bound.max(axis=0), 0.0).tolist()
        return table


def _farthest(nearest: Sequence[float]) -> int:
    """The node with the largest finite distance (the first of a tie)."""
    best, best_node = -1.0, 0
    for node, d in enumerate(nearest):
        if best < d < math.inf:
            best, best_node = d, node
    return best_node

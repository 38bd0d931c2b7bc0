"""Route search on a map's directed-path graph.

Stage: under the planner (:mod:`roomba_dsl.mission.plan`) and the executor's
replanning. Input: a :class:`~roomba_dsl.map.model.Map`, the directed path a robot
arrives on and a :class:`~roomba_dsl.mission.model.Goal`; output: the steps of the best
route. Nothing outside this module sees a graph.

The search runs on the **directed-path graph** of a map: a node is a directed path
(the robot arriving on it), an edge ``p -> q`` is the turn at ``p``'s end crossroad
that leaves on ``q``, commanded with the action meant for that turn, and weighted by
the chosen :class:`~roomba_dsl.mission.model.Cost`. The arriving direction is part of
the state, so U-turns and loops come out right. Every turn and probability comes from
the :class:`~roomba_dsl.map.model.Map` (``Map.exit_shape``, ``Map.exits``). An edge
whose action can never give its turn (p = 0) is left out.

Weights, each with a tie-breaker 10^-6 times as heavy, so equal costs are decided by
the second criterion and remaining ties by the search order (nodes by name, edges in
branch order E, N, W, S), which is fixed: the same input always gives the same plan.

- reliability: ``-log p`` of the step, tie-breaker metres of the departing path;
- distance: metres of the departing path, tie-breaker ``-log p``;
- turns: 1 for an action other than ``forward``, tie-breaker metres.

The graph of a map is built once and kept (:func:`planning_graph`, keyed by the Map
object) because the executor replans often; its directed paths are numbered in name
order and the searches run on lists (:mod:`roomba_dsl.mission.search`). Searches are
A* with an admissible, consistent heuristic on maps of
:data:`LANDMARK_MIN_CROSSROADS` crossroads or more: landmark (ALT) bounds on a
crossroad graph whose edge weights are the cheapest step onto each directed path, so
routes are as short as Dijkstra's, found faster.

Public API: :func:`plan_route` (map, arrive_on, goal) ▶ steps of the best route from a
robot arriving on ``arrive_on`` to the goal (through its via points in order);
:func:`planning_graph` (map) ▶ the kept graph; :func:`route_cost` (steps, cost, map) ▶
what a route weighs.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import weakref
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

from roomba_dsl.errors import PlanError
from roomba_dsl.map.model import Action, ExitShape, Map
from roomba_dsl.mission.model import DEFAULT_COST, NO_AVOID, AvoidSet, Cost, Goal, Step
from roomba_dsl.mission.search import Heuristic, Landmarks, astar

TIE_BREAK = 1e-6
"""Weight of the second criterion relative to the first."""
LANDMARK_MIN_CROSSROADS = 30
"""Below this many crossroads a plain Dijkstra search is fast enough."""
LANDMARKS = 8
"""How many landmarks the A* heuristic uses (picked farthest first). On the 100x100
grid, 8 take 0.3 s to place and cut a search to a third of what 4 leave; 16 cut it
again by half but take twice as long to place."""
LEG_CACHE_SIZE = 100_000
"""Searches remembered per map (cleared when full)."""

_WEIGHT_AT = {Cost.RELIABILITY: 0, Cost.DISTANCE: 1, Cost.TURNS: 2}
"""Where each cost's weight is in :func:`edge_weights`."""


def edge_weights(action: Action, p: float, length_m: float) -> tuple[float, ...]:
    """The weight of one step under each cost (in ``_WEIGHT_AT`` order), tie-breakers in."""
    return tuple(base + per_m * length_m for base, per_m in _weight_terms(action, p))


def _weight_terms(action: Action, p: float) -> tuple[tuple[float, float], ...]:
    """Each cost's weight of a step as (base, per metre of the departing path):

    - reliability: ``-log p`` + 10^-6 x metres;
    - distance: 10^-6 x ``-log p`` + metres;
    - turns: 1 for an action other than ``forward`` + 10^-6 x metres.
    """
    log_cost = -math.log(p)
    turns = 0.0 if action is Action.FORWARD else 1.0
    return ((log_cost, TIE_BREAK), (TIE_BREAK * log_cost, 1.0), (turns, TIE_BREAK))


def route_cost(steps: Iterable[Step], cost: Cost, the_map: Map) -> float:
    """The weight of ``steps`` under ``cost`` as the search sees it (tie-breaker included)."""
    at = _WEIGHT_AT[cost]
    return sum(
        edge_weights(s.action, s.p, the_map.directed_path(s.depart_on).length_m)[at] for s in steps
    )


_Sink = tuple[str, str]


def _sink(crossroad: str) -> _Sink:
    # The target node "arrived at crossroad X", fed at no cost by X's arrival paths
    # for the one search that needs it, so that search finds the best of them.
    return ("at", crossroad)


@dataclass(frozen=True, slots=True)
class _Route:
    cost: float
    nodes: tuple[str, ...]
    """Directed paths from the start's arrival path to the last arrival path."""


@dataclass(frozen=True, slots=True)
class _TailEntry:
    cost: float
    """From the robot's arrival path through the rest of the goal."""
    then: str | None
    """The arrival at the tail's via point the leg ends on (None at the goal)."""
    steps: tuple[Step, ...]
    """The leg to ``then`` (or to the goal)."""


@dataclass(slots=True, eq=False)
class _Tail:
    """What is left of a goal from one of its via points on: a memo of the backward pass.

    ``via`` is the next crossroad to pass (None: only the goal is left), ``rest`` the
    tail after it, ``goal`` the goal as its steps carry it (the via points from here
    on). ``best[p]`` is, for a robot arriving on ``p`` with every via point before
    ``via`` passed, the cheapest way through ``via`` and on to the goal (None: there
    is none). Tails of one goal crossroad, avoid list and cost form a tree keyed by
    the via points in reverse (``before``), so the goal of a replan, a suffix of the
    via list, finds the tables the whole list filled; steps are made once and shared.
    """

    via: str | None
    rest: _Tail | None
    goal: Goal
    best: dict[str, _TailEntry | None] = field(default_factory=dict)
    before: dict[str, _Tail] = field(default_factory=dict)


_Leaving = tuple[tuple[int, float], ...]
"""The directed paths out of a crossroad, by number, with their lengths (branch order)."""
_Turns = tuple[tuple[Action, float], ...]
"""The action and p of each of those paths for one exit shape (p = 0: no edge)."""


class PlanningGraph:
    """The directed-path graph of one map, built once and searched many times.

    Get it with :func:`planning_graph`. It keeps what it needs of the map (names,
    lengths, arrival paths), not the map itself. Directed paths are numbered in name
    order. The edges from path ``u`` are ``zip(*self._out[u])``: the paths leaving its
    crossroad and the (action, p) its exit shape gives each; both are shared (a grid
    has a handful of shapes), so building the graph makes no object per edge. The
    weighted lists the searches run on are made once per cost.
    """

    def __init__(self, the_map: Map) -> None:
        self.map_name = the_map.name
        self._dest: dict[str, str] = {}
        self._origin: dict[str, str] = {}
        self._length: dict[str, float] = {}
        for name, dp in the_map.directed_paths.items():  # one pass over 40,000 of them
            self._dest[name] = dp.arrives.crossroad
            self._origin[name] = dp.departs.crossroad
            self._length[name] = dp.length_m
        self._arriving = {c: tuple(d.name for d in the_map.arriving(c)) for c in the_map.crossroads}
        self._positions = {name: c.position for name, c in the_map.crossroads.items()}
        self._names = tuple(sorted(self._dest))
        self._number = {name: i for i, name in enumerate(self._names)}
        self._out = self._build(the_map)
        self._adjacency: dict[int, list[tuple[tuple[int, float], ...]]] = {}
        self._heuristics: dict[Cost, _Landmarks | None] = {}
        self._blocked: dict[AvoidSet, frozenset[str]] = {}
        self._tails: dict[tuple[str, AvoidSet, Cost], _Tail] = {}
        self._legs: dict[tuple[str, str | _Sink, Cost, frozenset[str]], _Route | None] = {}

    # -- building ----------------------------------------------------------------------

    def _build(self, the_map: Map) -> list[tuple[_Leaving, _Turns]]:
        # Map.exits is the same at arrivals of one exit shape; ask it once per shape.
        shapes: dict[ExitShape, _Turns] = {}
        number, length = self._number, self._length
        leaving: dict[str, _Leaving] = {
            crossroad: tuple([(number[dp.name], length[dp.name]) for dp in departing])
            for crossroad, departing in the_map.departing_all().items()
        }
        out: list[tuple[_Leaving, _Turns]] = []
        for name in self._names:
            paths = leaving[self._dest[name]]
            key = the_map.exit_shape(name)
            turns = shapes.get(key)
            if turns is None:
                turns = shapes[key] = tuple(
                    (action, the_map.p_turn(name, action, self._names[to]))
                    for (to, _), turn in zip(paths, key.turns, strict=True)
                    for action in (Action.for_turn(turn),)
                )
            out.append((paths, turns))
        return out

    def _weighted(self, cost: Cost) -> list[tuple[tuple[int, float], ...]]:
        """The adjacency lists under one cost (made on its first search)."""
        at = _WEIGHT_AT[cost]
        found = self._adjacency.get(at)
        if found is None:
            # The weights' terms once per exit shape (shared turn tuples), then per edge
            # only the departing path's metres: the same sums as edge_weights.
            terms: dict[_Turns, tuple[tuple[float, float, bool], ...]] = {}
            found = self._adjacency[at] = []
            for paths, turns in self._out:
                shape = terms.get(turns)
                if shape is None:
                    shape = terms[turns] = tuple(
                        (*_weight_terms(action, p)[at], True) if p > 0.0 else (0.0, 0.0, False)
                        for action, p in turns
                    )
                found.append(
                    tuple(
                        [
                            (to, base + per_m * length_m)
                            for (to, length_m), (base, per_m, possible) in zip(
                                paths, shape, strict=True
                            )
                            if possible
                        ]
                    )
                )
        return found

    def _edge(self, a: str, b: str) -> tuple[Action, float]:
        """The action and p of the step from ``a`` onto ``b``."""
        paths, turns = self._out[self._number[a]]
        to = self._number[b]
        for (n, _), turn in zip(paths, turns, strict=True):
            if n == to:
                return turn
        raise ValueError(f"no step from {a} onto {b}")  # a route is made of edges

    def _landmarks(self, cost: Cost) -> _Landmarks | None:
        if cost not in self._heuristics:
            self._heuristics[cost] = (
                _Landmarks(self, cost) if len(self._positions) >= LANDMARK_MIN_CROSSROADS else None
            )
        return self._heuristics[cost]

    def blocked(self, avoid: AvoidSet) -> frozenset[str]:
        """The directed paths a route under ``avoid`` may not depart on."""
        if not avoid:
            return frozenset()
        found = self._blocked.get(avoid)
        if found is None:
            found = frozenset(avoid.directed_paths) | frozenset(
                name for c in avoid.crossroads for name in self._arriving.get(c, ())
            )
            self._blocked[avoid] = found
        return found

    # -- searching ---------------------------------------------------------------------

    def _search(
        self, source: str, target: str | _Sink, cost: Cost, blocked: frozenset[str]
    ) -> _Route | None:
        """A* from ``source`` to a directed path, or to any arrival at a crossroad.

        For a crossroad the target is its arrival paths (those not blocked): the search
        ends at the best of them.
        """
        number = self._number
        landmarks = self._landmarks(cost)
        crossroad = target[1] if isinstance(target, tuple) else self._dest[target]
        heuristic = landmarks.bound_to(crossroad) if landmarks is not None else None
        goal: int | list[int] = (
            [number[a] for a in self._arriving[crossroad] if a not in blocked]
            if isinstance(target, tuple)
            else number[target]
        )
        found = astar(
            self._weighted(cost),
            number[source],
            goal,
            heuristic,
            frozenset(number[b] for b in blocked),
            landmarks.crossroad_of if landmarks is not None else None,
        )
        if found is None:
            return None
        total, nodes = found
        return _Route(total, tuple(self._names[n] for n in nodes))

    def route(self, arrive_on: str, goal: Goal) -> tuple[Step, ...]:
        """The best route's steps from a robot arriving on ``arrive_on`` to ``goal``.

        Via points are passed in order (a crossroad counts when the robot arrives at
        it, including where it already is); the route is the best over all of them
        together, not leg by leg. Each step's ``goal`` has the via points still ahead.
        Steps have ``task`` -1. No steps when the robot is already at the goal.

        The dynamic programme runs backwards from the goal (see :class:`_Tail`), so
        its tables do not depend on where the robot is: a replan from anywhere on the
        way reuses them and searches only its first leg.

        Raises:
            PlanError: an unknown name, or no route (the goal cut off by ``avoid``).
        """
        self._check_names(arrive_on, goal)
        blocked = self.blocked(goal.avoid)
        chain = self._tail_chain(goal)
        self._fill(arrive_on, chain, blocked)
        if chain[0].best[arrive_on] is None:
            raise self._no_route(arrive_on, goal, blocked)
        steps: list[Step] = []
        here: str | None = arrive_on
        for tail in chain:
            assert here is not None
            entry = tail.best[here]
            assert entry is not None  # the first entry is, and each leads to the next
            steps.extend(entry.steps)
            here = entry.then
        return tuple(steps)

    def _tail_chain(self, goal: Goal) -> list[_Tail]:
        """The tails of ``goal``: from all its via points, ..., from its last, the goal."""
        key = (goal.crossroad, goal.avoid, goal.cost)
        tail = self._tails.get(key)
        if tail is None:
            tail = self._tails.setdefault(key, _Tail(None, None, dataclasses.replace(goal, via=())))
        chain = [tail]
        for k in range(len(goal.via) - 1, -1, -1):
            via = goal.via[k]
            nxt = tail.before.get(via)
            if nxt is None:
                ahead = dataclasses.replace(goal, via=goal.via[k:])
                nxt = tail.before.setdefault(via, _Tail(via, tail, ahead))
            chain.append(nxt)
            tail = nxt
        chain.reverse()
        return chain

    def _options(self, via: str, here: str, blocked: frozenset[str]) -> list[str]:
        """Arrivals at ``via`` that count as passing it, for a robot arriving on ``here``."""
        found = {a for a in self._arriving[via] if a not in blocked}
        if self._dest[here] == via:  # there already, even on an avoided path
            found.add(here)
        return sorted(found)

    def _fill(self, arrive_on: str, chain: list[_Tail], blocked: frozenset[str]) -> None:
        """Make ``chain[0].best[arrive_on]`` known, and every entry it depends on."""
        needs: list[set[str]] = [{arrive_on}]
        for tail in chain[:-1]:
            need = needs[-1]
            if need <= tail.best.keys():
                break  # known entries were computed after everything they depend on
            assert tail.via is not None
            needs.append({o for here in need for o in self._options(tail.via, here, blocked)})
        for tail, need in reversed(list(zip(chain, needs, strict=False))):
            for here in sorted(need - tail.best.keys()):
                tail.best[here] = self._best_from(here, tail, blocked)

    def _best_from(self, here: str, tail: _Tail, blocked: frozenset[str]) -> _TailEntry | None:
        cost = tail.goal.cost
        if tail.via is None:  # the goal
            crossroad = tail.goal.crossroad
            if self._dest[here] == crossroad:  # there already, even on an avoided path
                return _TailEntry(0.0, None, ())
            leg = self._leg(here, _sink(crossroad), cost, blocked)
            return None if leg is None else self._entry(leg.cost, leg.nodes, None, tail.goal)
        assert tail.rest is not None
        best: tuple[float, str, tuple[str, ...]] | None = None
        for option in self._options(tail.via, here, blocked):
            after = tail.rest.best[option]
            leg = _Route(0.0, (here,)) if option == here else self._leg(here, option, cost, blocked)
            if after is None or leg is None:
                continue
            total = leg.cost + after.cost
            if best is None or total < best[0]:
                best = (total, option, leg.nodes)
        if best is None:
            return None
        total, option, nodes = best
        return self._entry(total, nodes, option, tail.goal)

    def _entry(
        self, cost: float, nodes: tuple[str, ...], then: str | None, goal: Goal
    ) -> _TailEntry:
        steps = []
        for a, b in itertools.pairwise(nodes):
            action, p = self._edge(a, b)
            steps.append(Step(self._dest[a], a, action, b, p, -1, goal))
        return _TailEntry(cost, then, tuple(steps))

    def _leg(
        self, source: str, target: str | _Sink, cost: Cost, blocked: frozenset[str]
    ) -> _Route | None:
        """:meth:`_search`, remembered: a long via list asks the same legs again and again."""
        key = (source, target, cost, blocked)
        if key in self._legs:
            return self._legs[key]
        if len(self._legs) >= LEG_CACHE_SIZE:
            self._legs.clear()
        found = self._legs[key] = self._search(source, target, cost, blocked)
        return found

    def _no_route(self, arrive_on: str, goal: Goal, blocked: frozenset[str]) -> PlanError:
        """Why there is no route: the first via point no route reaches, else the goal."""
        reached = {arrive_on}
        for via in goal.via:
            reached = {
                option
                for here in reached
                for option in self._options(via, here, blocked)
                if option == here or self._leg(here, option, goal.cost, blocked) is not None
            }
            if not reached:
                return PlanError(f"no route from {arrive_on} through {via!r} under the avoid list")
        where = f" avoiding {', '.join(goal.avoid.names())}" if goal.avoid else ""
        return PlanError(
            f"no route from {self._dest[arrive_on]} (arriving on {arrive_on}) to "
            f"{goal.crossroad}{where}"
        )

    def _check_names(self, arrive_on: str, goal: Goal) -> None:
        if arrive_on not in self._dest:
            raise PlanError(f"map {self.map_name!r} has no directed path {arrive_on!r}")
        for name in (*goal.via, goal.crossroad):
            if name not in self._arriving:
                raise PlanError(f"map {self.map_name!r} has no crossroad {name!r}")

    def length_m(self, directed_path: str) -> float:
        return self._length[directed_path]


class _Landmarks:
    """ALT bounds on the crossroad graph whose edge x -> y weighs the cheapest step onto
    a directed path from x to y: a lower bound of every route in the directed-path
    graph (see :class:`roomba_dsl.mission.search.Landmarks`)."""

    def __init__(self, graph: PlanningGraph, cost: Cost) -> None:
        names = sorted(graph._positions)
        self._index = {name: i for i, name in enumerate(names)}
        cheapest = [math.inf] * len(graph._names)
        for edges in graph._weighted(cost):
            for to, w in edges:
                if w < cheapest[to]:
                    cheapest[to] = w
        steps: list[dict[int, float]] = [{} for _ in names]
        index, origin_of, dest_of = self._index, graph._origin, graph._dest
        for dp, w in zip(graph._names, cheapest, strict=True):
            origin, dest = index[origin_of[dp]], index[dest_of[dp]]
            if origin != dest and w < steps[origin].get(dest, math.inf):
                steps[origin][dest] = w
        (first,) = _pick_landmarks(graph._positions, 1)
        self._bounds = Landmarks(
            [tuple(edges.items()) for edges in steps], LANDMARKS, self._index[first]
        )
        # Each directed path is bounded by its arrival crossroad's bound.
        self._crossroad_of = [self._index[graph._dest[name]] for name in graph._names]

    def bound_to(self, goal: str) -> Heuristic:
        """A lower bound of the cost from a directed path (by number) to ``goal``."""
        return self._bounds.bound_to(self._index[goal])

    @property
    def crossroad_of(self) -> list[int]:
        """The bound of each directed path (by number) is its arrival crossroad's."""
        return self._crossroad_of


def _pick_landmarks(positions: dict[str, tuple[float, float]], count: int) -> list[str]:
    """Crossroads furthest out in ``count`` compass directions (deterministic)."""
    picked: list[str] = []
    for k in range(count):
        angle = 2 * math.pi * k / count
        ux, uy = math.cos(angle), math.sin(angle)
        best = max(sorted(positions), key=lambda n: positions[n][0] * ux + positions[n][1] * uy)
        if best not in picked:
            picked.append(best)
    return picked


# -- the cache ---------------------------------------------------------------------------

_GRAPHS: dict[int, tuple[weakref.ref[Map], PlanningGraph]] = {}


def planning_graph(the_map: Map) -> PlanningGraph:
    """The planning graph of ``the_map``, built on first use and kept while the map lives."""
    key = id(the_map)
    entry = _GRAPHS.get(key)
    if entry is not None and entry[0]() is the_map:
        return entry[1]
    graph = PlanningGraph(the_map)
    _GRAPHS[key] = (weakref.ref(the_map, lambda _ref: _GRAPHS.pop(key, None)), graph)
    return graph


# -- public entry point ----------------------------------------------------------------


def plan_route(
    the_map: Map,
    arrive_on: str,
    goal: Goal | str,
    *,
    via: Sequence[str] = (),
    avoid: AvoidSet = NO_AVOID,
    cost: Cost = DEFAULT_COST,
) -> tuple[Step, ...]:
    """The best route from a robot arriving on ``arrive_on`` to ``goal``.

    Args:
        goal: a :class:`Goal` (as carried by every ``go`` step: replanning from where
            the robot really is), or a crossroad name with ``via``, ``avoid``, ``cost``.
    Returns:
        The steps (``task`` -1), chained from ``arrive_on``; empty when the robot is
        already at the goal crossroad.
    Raises:
        PlanError: an unknown name, or no route.
    """
    if isinstance(goal, str):
        goal = Goal(goal, tuple(via), avoid, cost)
    return planning_graph(the_map).route(arrive_on, goal)

"""Policies: a ``go`` goal ▶ the best action on every directed path, by value iteration.

Stage: compile, beside the planner (:mod:`roomba_dsl.mission.plan` keeps the nominal
route that ``compile`` prints). Input: a Map and a :class:`~roomba_dsl.mission.model.Goal`;
output: a :class:`GoPolicy`. For every directed path the robot may be arriving on, and
every count of the goal's ``via`` crossroads already passed, it holds the expected cost
to the goal under the map's turn reliabilities (:class:`Objective`: crossroads, seconds,
metres or turns) and the action that minimises it. After a mis-turn the robot takes the
best action from where it really is, with no new search.

The model (:mod:`roomba_dsl.mission.turn_table`) is the simulator's: a state is the
directed path the robot arrives on; it may be commanded any action whose intended turn
has a branch there; it really leaves as :meth:`Map.exits` says. A ``via`` crossroad
counts when the robot arrives at it (where it starts included), consecutive equal ones
at once, as the planner counts them; the goal is reached on arriving at its crossroad
with every via passed.

``avoid``: each departure onto an avoided path (one the planner may not depart on)
costs more than any route, so the policy first makes the expected number of them as
small as it can, counting the ones a mis-turn makes as well as the ones it commands,
then minimises the objective. A way round needs no such departure but the rare
mis-turn, and commanding one costs nearly one, so where the planner finds a way round the
policy means to take it too (tests/test_mission_policy.py checks it on a grid); where the
goal lies behind an avoided path, the policy drives through once, by the best way
(commanding it rather than waiting for a mis-turn to slip in, which would cost as many
departures and more crossroads). Expected costs and crossroads are reported without the penalty.

Solver: modified policy iteration (a Bellman backup, then cheap sweeps of the greedy
policy's evaluation) over the states that can reach the goal with probability 1 (found
first, so a map or an ``avoid`` that cuts the goal off gives an infinite value there,
not a loop); it stops when a Bellman backup changes no value by more than
:data:`TOLERANCE` (relative), which bounds the error by that times the expected number
of crossroads. Vectorised over numpy arrays: about 0.2-0.5 s a goal on a 100x100 grid
(39,608 directed paths; benchmarks/bench_policy.py). Pure: values in, values out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np
import numpy.typing as npt

from roomba_dsl.map.model import Action, Map
from roomba_dsl.mission.model import AvoidSet, Cost, Goal
from roomba_dsl.mission.turn_table import (
    ACTIONS,
    BoolArray,
    FloatArray,
    IntArray,
    TurnTable,
    turn_table,
)

TOLERANCE = 1e-9
"""A solve stops when a Bellman backup moves no value by more than this, relative."""
SWEEPS = 30
"""Evaluation sweeps of the greedy policy between two Bellman backups."""
CHECK_EVERY = 8
"""A policy's evaluation checks for convergence every this many sweeps."""
MAX_BACKUPS = 20_000
"""Backups before the solver gives up on sweeps and runs plain value iteration."""
MAX_ITERATIONS = 1_000_000
"""No solve runs longer than this many sweeps (it has converged long before)."""
TURN_TIE = 1e-3
"""Under :attr:`Objective.TURNS` each crossroad also costs this, so that of two
policies with as many turns the one with fewer crossroads wins (and none loops)."""
AVOID_PENALTY = 1e6
"""Cost, in units of the largest step cost, of departing onto an avoided path."""


class Objective(Enum):
    """What a policy minimises in expectation."""

    CROSSROADS = "crossroads"
    """Crossroads driven (one per action taken)."""
    TIME = "time"
    """Seconds: each path at the follow speed, each spot rotation (the turn at the
    crossroad and the tape's corners) at the turn speed, as the simulator times them."""
    DISTANCE = "distance"
    """Metres of the directed paths really driven."""
    TURNS = "turns"
    """Actions other than ``forward`` (ties: fewer crossroads)."""


def objective_for(cost: Cost) -> Objective:
    """The objective a mission's ``optimize`` word asks of a policy: the most reliable
    route is the one with the fewest crossroads once mis-turns are paid for."""
    return {
        Cost.RELIABILITY: Objective.CROSSROADS,
        Cost.DISTANCE: Objective.DISTANCE,
        Cost.TURNS: Objective.TURNS,
    }[cost]


@dataclass(frozen=True, slots=True)
class Timing:
    """What :attr:`Objective.TIME` needs of the robot (its profile has them)."""

    follow_speed_m_s: float
    turn_speed_m_s: float
    """Wheel speed of a spot rotation."""
    wheel_base_m: float

    def spin_s(self, angle_rad: FloatArray) -> FloatArray:
        """Seconds a spot rotation of ``angle_rad`` takes (each wheel rolls half the base
        times the angle)."""
        return np.asarray(angle_rad * (0.5 * self.wheel_base_m / self.turn_speed_m_s))


@dataclass(frozen=True, eq=False)
class GoPolicy:
    """The best action on every directed path toward one goal, and what it costs.

    Stages: stage ``k`` has passed the first ``k`` of the goal's via crossroads; stage
    ``len(via) + 1`` is done. Arrays are ``(stages + 1, S)`` (``S + 1`` with the sink
    for values) and indexed by the stage the robot is in *before* counting the
    crossroad it arrives at (:meth:`stage_after` counts it).
    """

    goal: Goal
    objective: Objective
    table: TurnTable
    advance: IntArray
    """(stages + 1, S) the stage after arriving on ``s`` in stage ``k``."""
    choice: npt.NDArray[np.int8]
    """(stages + 1, S) index into :data:`ACTIONS` of the best action; -1 when done or
    when the goal cannot be reached from there."""
    cost: FloatArray
    """(stages + 1, S + 1) expected objective cost to the goal; inf when unreachable."""
    crossroads: FloatArray
    """(stages + 1, S + 1) expected crossroads to the goal under this policy."""
    value: FloatArray
    """(stages + 1, S + 1) what the policy minimises: ``cost`` plus the avoid penalties."""
    step: FloatArray
    """(A, S) the cost of one step it minimises (penalties in; inf: not allowed)."""

    @property
    def done_stage(self) -> int:
        return len(self.goal.via) + 1

    def _state(self, arrive_on: str) -> int:
        try:
            return self.table.index[arrive_on]
        except KeyError:
            raise KeyError(f"no directed path {arrive_on!r}") from None

    def stage_after(self, stage: int, arrive_on: str) -> int:
        """The stage once the crossroad ``arrive_on`` reaches has been counted."""
        return int(self.advance[stage, self._state(arrive_on)])

    def is_done(self, stage: int) -> bool:
        return stage >= self.done_stage

    def action(self, arrive_on: str, stage: int = 0) -> Action | None:
        """The best action arriving on ``arrive_on`` in ``stage``; None when the goal is
        reached there, or cannot be reached from there."""
        a = int(self.choice[stage, self._state(arrive_on)])
        return None if a < 0 else ACTIONS[a]

    def expected_cost(self, arrive_on: str, stage: int = 0) -> float:
        """Expected objective cost from ``arrive_on`` in ``stage`` (inf: unreachable)."""
        return float(self.cost[stage, self._state(arrive_on)])

    def q_values(self, stage: int = 0) -> FloatArray:
        """(A, S) the expected cost (as :attr:`value`) of taking each action arriving on
        each directed path in ``stage``, then following the policy; inf where the action
        is not allowed or may lead where the goal cannot be reached. The policy's action
        is the least of its column."""
        table = self.table
        after = self.value[stage][table.succ]  # (K, S): the stage is counted in value
        possible = table.prob > 0
        with np.errstate(invalid="ignore"):
            terms = np.where(possible, table.prob * after[None], 0.0)
        reach = np.where((possible & ~np.isfinite(after)[None]).any(axis=1), np.inf, 0.0)
        out: FloatArray = self.step + terms.sum(axis=1) + reach
        return out

    def expected_crossroads(self, arrive_on: str, stage: int = 0) -> float:
        """Expected crossroads from ``arrive_on`` in ``stage`` under this policy."""
        return float(self.crossroads[stage, self._state(arrive_on)])

    def nominal_route(self, arrive_on: str) -> tuple[str, ...]:
        """The directed paths the policy means to drive when every turn goes as meant
        (from ``arrive_on``, which is not included); empty when already there.

        Raises:
            ValueError: the goal cannot be reached from ``arrive_on``.
        """
        table = self.table
        s = self._state(arrive_on)
        stage = int(self.advance[0, s])
        route: list[str] = []
        limit = table.size * self.done_stage + 1
        while not self.is_done(stage):
            a = int(self.choice[stage, s])
            if a < 0 or len(route) > limit:
                raise ValueError(f"{self.goal.crossroad} cannot be reached from {arrive_on}")
            s = int(table.succ[table.intended[a, s], s])
            route.append(table.names[s])
            stage = int(self.advance[stage, s])
        return tuple(route)


def blocked_paths(the_map: Map, avoid: AvoidSet) -> frozenset[str]:
    """The directed paths a route under ``avoid`` may not depart on: the avoided ones and
    every path arriving at an avoided crossroad (the planner's rule)."""
    arriving = (dp.name for c in avoid.crossroads for dp in the_map.arriving(c))
    return frozenset(avoid.directed_paths) | frozenset(arriving)


def solve_goal(
    the_map: Map,
    goal: Goal,
    objective: Objective | None = None,
    *,
    timing: Timing | None = None,
) -> GoPolicy:
    """The policy toward ``goal`` that minimises the expected ``objective``.

    Args:
        objective: default :func:`objective_for` the goal's cost.
        timing: the robot's speeds; needed for :attr:`Objective.TIME`.
    Raises:
        KeyError: the goal or a via names no crossroad of the map.
        ValueError: :attr:`Objective.TIME` without ``timing``.
    """
    objective = objective or objective_for(goal.cost)
    table = turn_table(the_map)
    targets = (*goal.via, goal.crossroad)
    for name in targets:
        if name not in table.crossroad_index:
            raise KeyError(f"map {the_map.name!r} has no crossroad {name!r}")
    advance = _advance_table(table, targets)
    step = _step_cost(table, objective, timing)
    blocked = np.zeros(table.size + 1, dtype=bool)
    blocked[[table.index[n] for n in blocked_paths(the_map, goal.avoid)]] = True
    penalised = step + _avoid_penalty(table, blocked, float(np.max(step[table.allowed])))
    stages = len(targets)
    out = GoPolicy(
        goal,
        objective,
        table,
        advance,
        choice=np.full((stages + 1, table.size), -1, dtype=np.int8),
        cost=np.zeros((stages + 1, table.size + 1)),
        crossroads=np.zeros((stages + 1, table.size + 1)),
        value=np.zeros((stages + 1, table.size + 1)),
        step=penalised,
    )
    for k in range(stages - 1, -1, -1):
        _solve_stage(out, k, step, avoiding=bool(blocked.any()))
    for array in (out.advance, out.choice, out.cost, out.crossroads, out.value, out.step):
        array.flags.writeable = False  # a policy is a value: nobody changes it after this
    return out


def _solve_stage(out: GoPolicy, k: int, step: FloatArray, *, avoiding: bool) -> None:
    """Fill stage ``k`` of ``out``'s arrays (the later stages are filled already).

    Arriving where stage ``k`` advances, the robot is in a later stage: those states
    take its values. The rest are solved, or infinite where no policy gets through.
    ``step`` is the objective's step cost (``out.step`` has the penalties in).
    """
    table, advance = out.table, out.advance
    fixed = advance[k] > k
    rows = np.flatnonzero(fixed)
    for array in (out.cost, out.crossroads, out.value, out.choice):
        array[k, rows] = array[advance[k, rows], rows]
    ok, alive = _almost_sure(table, fixed & np.isfinite(out.value[k, :-1]), ~fixed)
    states = np.flatnonzero(alive)
    values, best = _solve(table, np.where(ok, out.step, np.inf), fixed, out.value[k], states)
    out.value[k, states] = values[states]
    out.choice[k, states] = best[states]
    # Without penalties the values are the objective's; under CROSSROADS, the crossroads.
    out.cost[k, states] = (
        _evaluate(table, step, fixed, out.cost[k], states, best) if avoiding else values
    )[states]
    if out.objective is Objective.CROSSROADS and not avoiding:
        out.crossroads[k, states] = values[states]
    else:
        once = np.where(table.allowed, 1.0, np.inf)
        counted = _evaluate(table, once, fixed, out.crossroads[k], states, best)
        out.crossroads[k, states] = counted[states]
    lost = np.flatnonzero(~fixed & ~alive)
    for array in (out.cost, out.crossroads, out.value):
        array[k, lost] = np.inf


def _advance_table(table: TurnTable, targets: tuple[str, ...]) -> IntArray:
    """(stages + 1, S): the stage after arriving on ``s`` in stage ``k``."""
    stages = len(targets)
    advance = np.empty((stages + 1, table.size), dtype=np.intp)
    wanted = [table.crossroad_index[name] for name in targets]
    for k in range(stages + 1):
        row = np.full(table.size, k, dtype=np.intp)
        going = np.ones(table.size, dtype=bool)
        for j in range(k, stages):
            going &= table.destination == wanted[j]
            row[going] = j + 1
        advance[k] = row
    return advance


def _step_cost(table: TurnTable, objective: Objective, timing: Timing | None) -> FloatArray:
    """(A, S) the expected cost of one step (inf where the action is not allowed)."""
    prob, succ = table.prob, table.succ
    if objective is Objective.CROSSROADS:
        step = np.ones(table.allowed.shape)
    elif objective is Objective.DISTANCE:
        step = np.einsum("aks,ks->as", prob, table.length_m[succ])
    elif objective is Objective.TURNS:
        step = np.full(table.allowed.shape, 1.0 + TURN_TIE)
        step[ACTIONS.index(Action.FORWARD)] = TURN_TIE
    else:
        if timing is None:
            raise ValueError("optimizing time needs the robot's timing (its profile)")
        per_outcome = (
            timing.spin_s(table.spin_rad)
            + table.length_m[succ] / timing.follow_speed_m_s
            + timing.spin_s(table.corner_rad[succ])
        )
        step = np.einsum("aks,ks->as", prob, per_outcome)
    out: FloatArray = np.where(table.allowed, step, np.inf)
    return out


def _avoid_penalty(table: TurnTable, blocked: BoolArray, unit: float) -> FloatArray:
    """(A, S) the expected avoid penalty of each action (0 without an avoid set)."""
    if not blocked.any():
        return np.zeros(table.allowed.shape)
    entered: FloatArray = np.einsum("aks,ks->as", table.prob, blocked[table.succ].astype(float))
    return (unit * AVOID_PENALTY) * entered


def _can_reach(table: TurnTable, edge_ok: BoolArray, target: BoolArray) -> BoolArray:
    """States with a path of ``edge_ok`` edges (flat ``k * S + s``) to ``target``."""
    size = table.size
    reach = np.zeros(size + 1, dtype=bool)
    reach[:size] = target
    usable = edge_ok.ravel()[table.pred_order]
    sources = table.pred_order % size
    frontier = np.flatnonzero(target)
    while frontier.size:
        starts, ends = table.pred_ptr[frontier], table.pred_ptr[frontier + 1]
        lengths = ends - starts
        total = int(lengths.sum())
        if total == 0:
            break
        offsets = np.repeat(starts - np.cumsum(lengths) + lengths, lengths)
        entries = offsets + np.arange(total)
        found = sources[entries[usable[entries]]]
        found = np.unique(found[~reach[found]])
        reach[found] = True
        frontier = found
    return reach[:size]


def _almost_sure(
    table: TurnTable, target: BoolArray, candidates: BoolArray
) -> tuple[BoolArray, BoolArray]:
    """The states among ``candidates`` that some policy takes to ``target`` with
    probability 1, and the actions such a policy may use there.

    The classic fixed point: keep only actions whose every possible outcome stays in
    the set (or reaches the target), keep only states that can still reach the target
    with those, until nothing changes.
    """
    alive = candidates.copy()
    possible = table.prob > 0
    while True:
        good = np.zeros(table.size + 1, dtype=bool)
        good[:-1] = alive | target
        stays = (~possible | good[table.succ][None]).all(axis=1)
        ok = table.allowed & stays & alive[None]
        edge_ok: BoolArray = np.asarray((ok[:, None, :] & possible).any(axis=0))
        still = _can_reach(table, edge_ok, target) & candidates
        if np.array_equal(still, alive):
            return ok, alive
        alive = still


@dataclass(frozen=True, eq=False)
class _Local:
    """The states being solved renumbered ``0 .. F - 1`` (then every other state, then
    the sink), so that each sweep writes one contiguous block of values."""

    states: IntArray
    """(F,) the global index of local state ``i``."""
    order: IntArray
    """(S + 1,) the global index of each local index."""
    succ: IntArray
    """(K, F) the successors' local indices."""
    value: FloatArray
    """(S + 1,) the values in local order: the fixed states' entries, 0 elsewhere."""

    @classmethod
    def of(cls, table: TurnTable, fixed: BoolArray, entry: FloatArray, states: IntArray) -> _Local:
        size = table.size
        states = states[np.argsort(table.rank[states], kind="stable")]
        rest = np.setdiff1d(np.arange(size + 1), states, assume_unique=True)
        order = np.concatenate([states, rest])
        position = np.empty(size + 1, dtype=np.intp)
        position[order] = np.arange(size + 1)
        start = np.where(np.append(fixed, False), entry, 0.0)
        start[~np.isfinite(start)] = 0.0  # only reached by actions that cost inf
        return cls(states, order, position[table.succ[:, states]], start[order])

    def global_values(self) -> FloatArray:
        out = np.empty_like(self.value)
        out[self.order] = self.value
        return out


def _sweep(
    local: _Local, chosen_p: FloatArray, chosen_c: FloatArray, *, measure: bool = False
) -> float:
    """One Jacobi sweep of a fixed policy; with ``measure``, returns the largest change
    (else 0: the sweeps between two backups need none)."""
    count = local.states.size
    gathered = np.take(local.value, local.succ)
    np.multiply(gathered, chosen_p, out=gathered)
    change = 0.0
    if measure:
        before = local.value[:count].copy()
    target = local.value[:count]
    np.add(chosen_c, gathered[0], out=target)
    for k in range(1, gathered.shape[0]):
        np.add(target, gathered[k], out=target)
    if measure:
        change = float(np.max(np.abs(target - before)))
    return change


def _converged(change: float, local: _Local) -> bool:
    scale = float(np.max(np.abs(local.value[: local.states.size])))
    return change <= TOLERANCE * max(1.0, scale)


def _solve(
    table: TurnTable, step: FloatArray, fixed: BoolArray, entry: FloatArray, states: IntArray
) -> tuple[FloatArray, IntArray]:
    """Modified policy iteration over ``states``.

    Args:
        step: (A, S) expected step cost, inf for actions not to use.
        fixed: states whose value is ``entry`` (reached a target, or a later stage).
        entry: (S + 1,) the values of the fixed states.
    Returns:
        The values (S + 1,) and the best action of each state (S,), -1 off ``states``.
    """
    local = _Local.of(table, fixed, entry, states)
    states = local.states  # in the solver's order: ``best`` follows it
    prob = table.prob[:, :, states]
    cost = step[:, states]
    columns = np.arange(states.size)
    best = np.zeros(states.size, dtype=np.intp)
    sweeps = SWEEPS
    for backup in range(MAX_ITERATIONS):
        if states.size == 0:
            break
        gathered = np.take(local.value, local.succ)
        q = cost.copy()
        for k in range(gathered.shape[0]):
            q += prob[:, k, :] * gathered[k]
        best = np.argmin(q, axis=0)
        new = q[best, columns]
        change = float(np.max(np.abs(new - local.value[: states.size])))
        local.value[: states.size] = new
        if _converged(change, local):
            break
        if backup == MAX_BACKUPS:
            sweeps = 0  # plain value iteration from here: it always converges
        chosen_p = np.ascontiguousarray(prob[best, :, columns].T)
        chosen_c = cost[best, columns]
        for _ in range(sweeps):
            _sweep(local, chosen_p, chosen_c)
    chosen = np.full(table.size, -1, dtype=np.intp)
    chosen[states] = best
    return local.global_values(), chosen


def _evaluate(
    table: TurnTable,
    step: FloatArray,
    fixed: BoolArray,
    entry: FloatArray,
    states: IntArray,
    best: IntArray,
) -> FloatArray:
    """The expected ``step`` cost of following ``best`` (S,) on ``states`` (Jacobi sweeps)."""
    local = _Local.of(table, fixed, entry, states)
    states = local.states
    actions = best[states]
    chosen_p = np.ascontiguousarray(table.prob[actions, :, states].T)
    chosen_c = step[actions, states]
    for sweep in range(MAX_ITERATIONS):
        if states.size == 0:
            break
        measure = sweep % CHECK_EVERY == CHECK_EVERY - 1
        change = _sweep(local, chosen_p, chosen_c, measure=measure)
        if measure and _converged(change, local):
            break
    return local.global_values()


# -- the distribution of crossroads ------------------------------------------------------


def crossroads_distribution(
    policies: Sequence[GoPolicy], start: str, *, until: float = 0.9999, max_steps: int = 100_000
) -> FloatArray:
    """p(the legs are all done after exactly n crossroads), n = 0, 1, ...

    The robot arrives on ``start`` and follows ``policies`` one after the other (each
    from where the one before ended), its position known at every crossroad (the
    optimum a filter can approach). Stops once the probability done reaches ``until``
    or after ``max_steps``; mass that can never finish (an unreachable goal) is missing
    from the sum, and so is at most ``TRUNCATION * (1 - until)`` dropped to keep the
    work small (every entry is then at most that below the exact one).

    A leg ends arriving at its goal, on one of the few paths into that crossroad, so
    each leg's distribution is computed once from each path the leg before may end on
    (over the states that hold mass) and the legs are chained by convolution.

    Raises:
        ValueError: no policies, or they are of different maps.
    """
    if not policies:
        raise ValueError("no policies")
    table = policies[0].table
    if any(p.table is not table for p in policies):
        raise ValueError("the policies are of different maps")
    slack = TRUNCATION * max(0.0, 1.0 - until) / (2 * len(policies))
    running = _Running(np.array([table.index[start]]), 0, np.ones((1, 1)))
    for policy in policies:
        kernels = _leg_kernels(policy, running.states, running.pmf.sum(axis=1), slack, max_steps)
        running = running.through(kernels).trimmed(slack, max_steps)
    total = np.zeros(max_steps + 1)
    body = running.pmf.sum(axis=0)[: max(0, max_steps + 1 - running.offset)]
    total[running.offset : running.offset + body.size] = body
    done = np.flatnonzero(np.cumsum(total) >= until)
    return total[: done[0] + 1] if done.size else total


TRUNCATION = 1e-3
"""Share of the mass a distribution leaves out (``1 - until``) that it may also drop:
each leg half at the far end of its own distribution, half at the two ends of the sum."""


@dataclass(frozen=True, slots=True)
class _Running:
    """The legs so far: p(done after ``offset + n`` crossroads, arriving on ``states[i]``)
    is ``pmf[i, n]``."""

    states: IntArray
    offset: int
    pmf: FloatArray

    def through(self, kernels: dict[int, dict[int, FloatArray]]) -> _Running:
        """Then the next leg, from each state by its kernel (see :func:`_leg_kernels`)."""
        ends: dict[int, FloatArray] = {}
        for row, s in zip(self.pmf, self.states.tolist(), strict=True):
            for end, kernel in kernels.get(s, {}).items():
                part = np.convolve(row, kernel)
                have = ends.get(end)
                if have is None:
                    ends[end] = part
                else:
                    longer, shorter = (have, part) if have.size >= part.size else (part, have)
                    longer[: shorter.size] += shorter
                    ends[end] = longer
        width = max((a.size for a in ends.values()), default=1)
        pmf = np.zeros((len(ends), width))
        for i, a in enumerate(ends.values()):
            pmf[i, : a.size] = a
        return _Running(np.array(list(ends), dtype=np.intp), self.offset, pmf)

    def trimmed(self, slack: float, max_steps: int) -> _Running:
        """Without the columns past ``max_steps`` and at most ``slack`` of mass at the two
        ends (half each), so that the next convolutions stay short."""
        by_n = self.pmf[:, : max(0, max_steps + 1 - self.offset)].sum(axis=0)
        if by_n.size == 0:
            return _Running(self.states, self.offset, self.pmf[:, :0])
        low = int(np.searchsorted(np.cumsum(by_n), 0.5 * slack, side="right"))
        high = by_n.size - int(np.searchsorted(np.cumsum(by_n[::-1]), 0.5 * slack, side="right"))
        low = min(low, high)
        return _Running(self.states, self.offset + low, self.pmf[:, low:high])


def _leg_kernels(
    policy: GoPolicy, entries: IntArray, weights: FloatArray, slack: float, max_steps: int
) -> dict[int, dict[int, FloatArray]]:
    """For each ``s`` of ``entries`` and each path the leg may end on, p(it does, after
    exactly n crossroads | it starts arriving on ``s``).

    The entries' mass (``weights``, what the legs before leave there) moves together,
    over the (entry, stage, state) keys that hold some; the leg stops when what is left
    is within ``slack``, so an entry that holds little is followed less far.
    """
    kernels: dict[int, dict[int, FloatArray]] = {}
    table, stages = policy.table, policy.done_stage
    width = table.size + 1
    block = stages * width
    probs = _chosen_moves(policy)
    stage0 = policy.advance[0, entries]
    going = stage0 < stages
    for s in entries[~going].tolist():
        kernels[s] = {s: np.ones(1)}  # it starts at the goal: done at once
    starts = entries[going]
    keys = np.arange(starts.size) * block + stage0[going] * width + starts
    mass = weights[going].astype(float)
    exits: list[tuple[IntArray, IntArray, FloatArray]] = []  # (step, entry, end), mass
    # Pruning may drop, at each crossroad, its share of half the slack: the mass still in
    # the leg over its expected crossroads (the policy's), whose sum over crossroads
    # that mass cannot exceed.
    expected = float(np.dot(mass, policy.crossroads[stage0[going], starts]))
    share = 0.5 * slack / expected if 0.0 < expected < np.inf else 0.0
    step, dropped, allowed = 0, 0.0, 0.0
    while mass.size and step < max_steps and dropped + float(mass.sum()) > slack:
        step += 1
        keys, mass, ended = _leg_step(policy, probs, keys, mass, starts.size)
        exits.append((np.full(ended[0].size, step), ended[0], ended[1]))
        allowed += share * (1.0 - PRUNE_MARGIN) * float(mass.sum())
        if step % PRUNE_EVERY == 0:
            keep, lost = _prune(mass, allowed - dropped)
            dropped += lost
            keys, mass = keys[keep], mass[keep]
        if keys.size * DENSE_SHARE > starts.size * block:
            dense = np.zeros(starts.size * block)
            dense[keys] = mass
            _dense_tail(policy, probs, dense, step, max_steps, slack - dropped, exits)
            break
    kernels.update(_store_exits(policy, starts, weights[going], exits))
    return kernels


def _dense_tail(
    policy: GoPolicy,
    probs: FloatArray,
    mass: FloatArray,
    step: int,
    max_steps: int,
    slack: float,
    exits: list[tuple[IntArray, IntArray, FloatArray]],
) -> None:
    """The rest of a leg whose ``mass`` (entries * stages * (S + 1),) has spread over
    much of the map: every state moves at each crossroad, by fixed keys."""
    table, stages = policy.table, policy.done_stage
    width = table.size + 1
    entries = mass.size // (stages * width)
    size = table.size
    targets = np.concatenate([table.succ[:, :size], np.full((table.succ.shape[0], 1), size)], 1)
    after = np.stack([policy.advance[k][np.minimum(targets, size - 1)] for k in range(stages)])
    local = (after * width + targets[None]).transpose(0, 2, 1)  # (stages, W, K)
    spread = (stages + 1) * width
    chances = probs.transpose(0, 2, 1)  # (stages, W, K)
    live = chances > 0  # only the outcomes that happen: a quarter of the slots are empty
    stage_of, state_of, _ = np.nonzero(live)
    source = stage_of * width + state_of
    offsets = np.arange(entries)[:, None]
    sources = (offsets * (stages * width) + source[None]).ravel()
    keys = (offsets * spread + local[live][None]).ravel()
    chance = np.tile(chances[live], entries)
    while step < max_steps and float(mass.sum()) > slack:
        step += 1
        weights = chance * mass[sources]
        summed = np.bincount(keys, weights=weights, minlength=entries * spread)
        flat = summed.astype(float, copy=False).reshape(entries, stages + 1, width)
        done = flat[:, stages]
        ended = np.flatnonzero(done)
        exits.append((np.full(ended.size, step, dtype=np.intp), ended, done.ravel()[ended]))
        mass = np.ascontiguousarray(flat[:, :stages]).ravel()


PRUNE_EVERY = 4
"""A leg's kernel drops its smallest masses every this many crossroads (a sort)."""
PRUNE_MARGIN = 1e-6
"""What the policy's expected crossroads may be short of the exact ones (its
tolerance, with room), taken off what pruning may drop."""


def _prune(mass: FloatArray, allowance: float) -> tuple[BoolArray, float]:
    """Which entries of ``mass`` to keep, dropping the smallest while their sum stays
    within ``allowance`` (the far tail of a leg spreads thin over the map), and what
    that drops."""
    if allowance <= 0.0:
        return np.ones(mass.size, dtype=bool), 0.0
    order = np.argsort(mass)
    running = np.cumsum(mass[order])
    cut = int(np.searchsorted(running, allowance, side="right"))
    keep = np.ones(mass.size, dtype=bool)
    keep[order[:cut]] = False
    return keep, float(running[cut - 1]) if cut else 0.0


def _leg_step(
    policy: GoPolicy, probs: FloatArray, keys: IntArray, mass: FloatArray, entries: int
) -> tuple[IntArray, FloatArray, tuple[IntArray, FloatArray]]:
    """One crossroad of the (entry, stage, state) ``keys``' ``mass``: the keys and mass
    still in the leg, and the (entry * (S + 1) + end, mass) that finished it."""
    table, stages = policy.table, policy.done_stage
    size, width = table.size, table.size + 1
    block = stages * width
    entry, rest = np.divmod(keys, block)
    stage, s = np.divmod(rest, width)
    weights = probs[stage, :, s] * mass[:, None]
    moved = weights > 0
    succ_all = table.succ[:, s].T
    after = policy.advance[stage[:, None], np.minimum(succ_all, size - 1)][moved]
    succ, weights = succ_all[moved], weights[moved]
    entry = np.broadcast_to(entry[:, None], moved.shape)[moved]
    ended = after >= stages
    going = ~ended
    new = entry[going] * block + after[going] * width + succ[going]
    if new.size * DENSE_SHARE > entries * block:
        flat = np.bincount(new, weights=weights[going], minlength=entries * block)
        keys = np.flatnonzero(flat)
        summed = flat[keys]
    else:
        keys, where = np.unique(new, return_inverse=True)
        summed = np.bincount(where.ravel(), weights=weights[going], minlength=keys.size)
    return (
        keys,
        summed.astype(float, copy=False),
        (entry[ended] * width + succ[ended], weights[ended]),
    )


DENSE_SHARE = 8
"""A step whose moves are more than 1 / DENSE_SHARE of the leg's keys sums them over
every key (a bincount), fewer over the distinct ones (a sort)."""


def _store_exits(
    policy: GoPolicy,
    starts: IntArray,
    weights: FloatArray,
    exits: list[tuple[IntArray, IntArray, FloatArray]],
) -> dict[int, dict[int, FloatArray]]:
    """The leg's exits, (step, entry * (S + 1) + end, mass) per crossroad, as one kernel
    per entry (its mass divided by the entry's weight): end -> p(done after n, there)."""
    width = policy.table.size + 1
    kernels: dict[int, dict[int, FloatArray]] = {s: {} for s in starts.tolist()}
    if not exits:
        return kernels
    steps = np.concatenate([e[0] for e in exits])
    where = np.concatenate([e[1] for e in exits])
    mass = np.concatenate([e[2] for e in exits])
    length = int(steps.max(initial=0)) + 1
    found, index = np.unique(where, return_inverse=True)
    for i, key in enumerate(found.tolist()):
        entry, end = divmod(key, width)
        chosen = index.ravel() == i
        pmf = np.bincount(steps[chosen], weights=mass[chosen], minlength=length)
        kernels[int(starts[entry])][end] = np.trim_zeros(pmf, "b") / weights[entry]
    return kernels


def _chosen_moves(policy: GoPolicy) -> FloatArray:
    """(stages, K, S + 1): p(outcome k) under the policy's action; 0 where none."""
    table = policy.table
    out = np.zeros((policy.done_stage, table.succ.shape[0], table.size + 1))
    for stage in range(policy.done_stage):
        a = policy.choice[stage].astype(np.intp)
        acting = np.flatnonzero(a >= 0)
        out[stage][:, acting] = table.prob[a[acting], :, acting].T
    return out


def give_up_budget(pmf: FloatArray, quantile: float = 0.999) -> int | None:
    """The fewest crossroads within which the legs are done with probability
    ``quantile``; None when ``pmf`` (see :func:`crossroads_distribution`) never gets there."""
    cdf = np.cumsum(pmf)
    reached = np.flatnonzero(cdf >= quantile - 1e-12)
    return int(reached[0]) if reached.size else None


ROUNDING = 1e-10
"""What two sums of the same probabilities in other orders may differ by (far more
than the float error of a cumulative sum of 100,000 terms)."""


def settled_budget(pmf: FloatArray, until: float, quantile: float = 0.999) -> int | None:
    """:func:`give_up_budget` of the distribution to ``quantile``, read off ``pmf``, the
    same policies' distribution to ``until`` >= ``quantile``, where it is certain; None
    where the two truncations might disagree on it (then compute that one).

    Each distribution's cumulative sum is at most ``TRUNCATION * (1 - until)`` below the
    exact one and never above it (:func:`crossroads_distribution`); so the distribution
    to ``quantile`` crosses it at the first ``n`` where ``pmf``'s sum clears it by that
    bound, unless ``pmf``'s sum one crossroad earlier, plus its own bound, reaches it.
    """
    if until < quantile:
        return None
    cdf = np.cumsum(pmf)
    threshold = quantile - 1e-12  # as give_up_budget reads it
    loose = TRUNCATION * (1.0 - quantile) + ROUNDING
    tight = TRUNCATION * (1.0 - until) + ROUNDING
    reached = np.flatnonzero(cdf - loose >= threshold)
    if not reached.size:
        return None
    n = int(reached[0])
    if n > 0 and cdf[n - 1] + tight >= threshold:
        return None
    return n


def p_done_within(pmf: FloatArray, crossroads: int) -> float:
    """p(the legs are done within ``crossroads`` crossroads)."""
    return float(np.sum(pmf[: max(0, crossroads) + 1]))

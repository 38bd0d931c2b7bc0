"""Planning: checked tasks ▶ :class:`~roomba_dsl.mission.model.Plan` (stage 3 of 3).

Input: the map, the checked tasks and where the robot starts; output: the Plan (steps,
events, warnings), with every problem reported as diagnostics in one pass. Each ``go``
is routed by :mod:`roomba_dsl.mission.route` (the search, and its graph kept per map);
``follow`` and ``drive`` are chained here turn by turn through the Map.

Public API, for the compiler and the executor:

- :func:`build_plan` (map, tasks, start ...) ▶ the Plan of a whole task list;
- :func:`build_plan_checked` (map, checked mission) ▶ the same for the checker's output;
- :func:`continue_plan` (map, plan, arrive_on, task) ▶ the Plan of the rest of a
  mission from where the robot really is (after localizing, after a mis-turn).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from roomba_dsl.errors import Diagnostic, MissionError, PlanError, Severity, Span
from roomba_dsl.map.model import Action, Map
from roomba_dsl.mission.ast import mission_name
from roomba_dsl.mission.check import CheckedMission
from roomba_dsl.mission.model import (
    DEFAULT_COST,
    Cost,
    DriveTask,
    EventKind,
    FollowTask,
    Goal,
    GoTask,
    LocalizeTask,
    Plan,
    PlanEvent,
    Step,
    StopTask,
    Task,
    WaitTask,
    success_odds,
)
from roomba_dsl.mission.route import planning_graph, route_cost

MAX_STEPS = 1_000_000
"""A plan longer than this is refused (a `repeat` that multiplies too far)."""


@dataclass(frozen=True, slots=True)
class _At:
    """The robot is at a known crossroad, arriving on an unknown path."""

    crossroad: str


@dataclass(frozen=True, slots=True)
class _Arriving:
    path: str


@dataclass(frozen=True, slots=True)
class _Lost:
    """Nobody knows where the robot is (before localizing, after a raw drive)."""

    localizing: bool
    silent: bool = False
    """Lost because a statement had an error (already reported): say nothing more."""


_State = _At | _Arriving | _Lost


def build_plan(
    the_map: Map,
    tasks: Sequence[Task],
    *,
    start: str | None,
    assume_start: bool = False,
    cost: Cost = DEFAULT_COST,
    warnings: Iterable[Diagnostic] = (),
    first_task: int = 0,
) -> Plan:
    """Plan ``tasks[first_task:]`` for a robot arriving on ``start``.

    Args:
        start: the directed path the robot arrives on; None when it is not known: a
            plan that begins with a :class:`LocalizeTask` is then ``localize_first``
            (no steps yet), and with ``assume_start`` the best approach to the first
            ``go``'s origin or ``follow``'s first path is taken (warning W402).
        warnings: diagnostics of earlier stages, kept in the plan.
        first_task: plan from this task on (step and event indices stay absolute).
    Raises:
        MissionError: every problem found (E301-E307), each with its statement's span.
    """
    return _build(
        the_map,
        tasks,
        start=start,
        assume_start=assume_start,
        cost=cost,
        warnings=warnings,
        first_task=first_task,
        unknown_before={},
    )


def build_plan_checked(the_map: Map, checked: CheckedMission) -> Plan:
    """The plan of a checked mission (its errors are the caller's to report too).

    Raises:
        MissionError: the planner's problems (E301-E307, and warnings are kept).
    """
    return _build(
        the_map,
        checked.tasks,
        start=checked.start,
        assume_start=checked.start is None
        and not checked.start_unknown
        and 0 not in checked.unknown_before,
        cost=checked.cost,
        warnings=checked.warnings,
        first_task=0,
        unknown_before=checked.unknown_before,
    )


def _build(
    the_map: Map,
    tasks: Sequence[Task],
    *,
    start: str | None,
    assume_start: bool,
    cost: Cost,
    warnings: Iterable[Diagnostic],
    first_task: int,
    unknown_before: Mapping[int, str | None],
) -> Plan:
    planner = _Planner(the_map, tasks, warnings)
    planner.unknown_before = unknown_before
    state: _State
    if start is not None:
        state = _Arriving(start)
    elif first_task < len(tasks) and isinstance(tasks[first_task], LocalizeTask):
        state = _Lost(localizing=True)
    elif assume_start:
        chosen = planner.choose_start(first_task)
        state = _Arriving(chosen) if chosen is not None else _Lost(localizing=False)
        start = chosen
    else:
        state = _Lost(localizing=False, silent=0 in unknown_before)
    localize_first = start is None and isinstance(state, _Lost) and state.localizing
    planner.produce = start is not None
    planner.run(state, first_task)
    if planner.errors:
        raise MissionError(planner.errors)
    length = sum(planner.graph.length_m(s.depart_on) for s in planner.steps)
    p_success, log10_p_success = success_odds(s.p for s in planner.steps)
    return Plan(
        map_name=the_map.name,
        start=start,
        tasks=tuple(tasks),
        steps=tuple(planner.steps),
        events=tuple(planner.events),
        cost=cost,
        start_assumed=assume_start and start is not None,
        localize_first=localize_first,
        warnings=tuple(planner.warnings),
        length_m=length,
        p_success=p_success,
        log10_p_success=log10_p_success,
    )


def continue_plan(
    the_map: Map, plan: Plan, arrive_on: str, *, task: int, goal: Goal | None = None
) -> Plan:
    """The rest of ``plan`` from task ``task`` on, for a robot really arriving on ``arrive_on``.

    For the executor: after localizing (``task=1`` of a ``localize_first`` plan), or
    after a mis-turn during task ``task`` (pass the step's ``goal`` to keep its
    remaining via points). The first task's origin check is dropped: the robot is
    where it is. Indices in the result refer to ``plan.tasks``.

    Raises:
        PlanError: the rest cannot be planned from there (no route, a follow that does
            not start where the robot is ...); the message says why.
    """
    tasks = list(plan.tasks)
    while task < len(tasks) and isinstance(tasks[task], LocalizeTask):
        task += 1
    if task < len(tasks):
        first = tasks[task]
        if isinstance(first, GoTask):
            tasks[task] = GoTask(None, goal or first.goal, first.span)
    try:
        return build_plan(the_map, tasks, start=arrive_on, cost=plan.cost, first_task=task)
    except MissionError as exc:
        raise PlanError(exc.diagnostics[0].message) from exc


class _Planner:
    """Runs the tasks over the robot's state, collecting steps, events and problems."""

    def __init__(self, the_map: Map, tasks: Sequence[Task], warnings: Iterable[Diagnostic]) -> None:
        self.map = the_map
        self.tasks = tasks
        self.graph = planning_graph(the_map)
        self.steps: list[Step] = []
        self.events: list[PlanEvent] = []
        self.errors: list[Diagnostic] = []
        self.warnings: list[Diagnostic] = list(warnings)
        self._seen: set[tuple[str, Span]] = set()
        self._routes: dict[tuple[str, Goal], tuple[Step, ...] | PlanError] = {}
        self.unknown_before: Mapping[int, str | None] = {}
        self.produce = True
        """False while the start is unknown: check what can be checked, emit no steps."""

    def _report(self, code: str, message: str, span: Span, hint: str | None = None) -> None:
        # A statement inside a repeat runs many times; say each problem once.
        if (code, span) in self._seen:
            return
        self._seen.add((code, span))
        diag = Diagnostic(code, message, span, hint)
        if code.startswith("W"):
            self.warnings.append(dataclasses.replace(diag, severity=Severity.WARNING))
        else:
            self.errors.append(diag)

    def _where(self, path: str) -> str:
        return f"{self._called(self.map.directed_path(path).destination)}, arriving on {path},"

    def _called(self, crossroad: str) -> str:
        """``ST (store)``: the crossroad with the station names a mission may use for it."""
        names = sorted(n for n, c in self.map.stations.items() if c == crossroad)
        return f"{crossroad} ({', '.join(names)})" if names else crossroad

    def _route(self, arrive_on: str, goal: Goal) -> tuple[Step, ...] | PlanError:
        key = (arrive_on, goal)
        found = self._routes.get(key)
        if found is None:
            try:
                found = self.graph.route(arrive_on, goal)
            except PlanError as exc:
                found = exc
            self._routes[key] = found
        return found

    def choose_start(self, first_task: int) -> str | None:
        """The best arrival path for a mission without `start` (None: cannot choose)."""
        for task in self.tasks[first_task:]:
            if isinstance(task, GoTask) and task.origin is not None:
                best: tuple[float, str] | None = None
                for arrival in self.map.arriving(task.origin):
                    route = self._route(arrival.name, task.goal)
                    if isinstance(route, PlanError):
                        continue
                    score = route_cost(route, task.goal.cost, self.map)
                    if best is None or score < best[0]:
                        best = (score, arrival.name)
                chosen = best[1] if best else self.map.arriving(task.origin)[0].name
                self._report(
                    "W402",
                    f"no `start`: taking the robot to arrive at {task.origin} on {chosen}, "
                    "the best approach for this route",
                    task.span,
                    f"write `start on {mission_name(chosen)}` "
                    "(or where the robot really is) to say so",
                )
                return chosen
            if isinstance(task, FollowTask):
                first = task.paths[0]
                origin = self.map.directed_path(first).origin
                best_p: tuple[float, str] | None = None
                for arrival in self.map.arriving(origin):
                    turn = self.map.turn(arrival.name, first)
                    assert turn is not None
                    p = self.map.p_turn(arrival.name, Action.for_turn(turn), first)
                    if best_p is None or p > best_p[0]:
                        best_p = (p, arrival.name)
                assert best_p is not None  # `first` leaves `origin`: something arrives
                self._report(
                    "W402",
                    f"no `start`: taking the robot to arrive at {origin} on {best_p[1]}, "
                    f"the likeliest approach to {first}",
                    task.span,
                    f"write `start on {mission_name(best_p[1])}` "
                    "(or where the robot really is) to say so",
                )
                return best_p[1]
            if isinstance(task, (GoTask, DriveTask)):
                self._report(
                    "E306",
                    "the mission does not say where the robot starts",
                    task.span,
                    "add `start on <directed path>` (the path the robot is driving) or "
                    "`start unknown` before this line",
                )
                return None
        return None

    def run(self, state: _State, first_task: int) -> None:
        for index in range(first_task, len(self.tasks)):
            task = self.tasks[index]
            if index in self.unknown_before:
                at = self.unknown_before[index]
                state = _At(at) if at is not None else _Lost(localizing=False, silent=True)
            if len(self.steps) > MAX_STEPS:
                self._report(
                    "E307",
                    f"the plan has more than {MAX_STEPS:,} steps",
                    task.span,
                    "fewer repeats, or split the mission",
                )
                return
            match task:
                case LocalizeTask():
                    self.events.append(PlanEvent(EventKind.LOCALIZE, len(self.steps), index))
                    state = _Lost(localizing=True)
                case WaitTask(seconds=seconds):
                    self.events.append(PlanEvent(EventKind.WAIT, len(self.steps), index, seconds))
                case StopTask():
                    self.events.append(PlanEvent(EventKind.STOP, len(self.steps), index))
                    return
                case GoTask():
                    state = self._go(index, task, state)
                case FollowTask():
                    state = self._follow(index, task, state)
                case DriveTask():
                    state = self._drive(index, task, state)

    def _lost(self, task: Task, state: _Lost, what: str) -> None:
        if state.silent:
            return
        if state.localizing:
            self._report(
                "E305",
                f"the robot's position is unknown here (`start unknown`); a {what} needs it",
                task.span,
                "put a `go to <crossroad>` first: it is planned once the robot has localized",
            )
        else:
            self._report(
                "E305",
                f"the robot's position is unknown here; a {what} needs it",
                task.span,
                "`drive` leaves the robot where its actions took it; plan with `go to` or "
                "`follow` only after a known position",
            )

    def _go(self, index: int, task: GoTask, state: _State) -> _State:
        goal = task.goal
        here: str | None = None
        if isinstance(state, _Arriving):
            here = self.map.directed_path(state.path).destination
        elif isinstance(state, _At):
            here = state.crossroad
        if task.origin is not None:
            if isinstance(state, _Lost):
                self._lost(task, state, f"`go {task.origin} -> ...`")
                return _At(goal.crossroad)
            if here != task.origin:
                where = (
                    self._where(state.path)
                    if isinstance(state, _Arriving)
                    else f"{self._called(str(here))},"
                )
                self._report(
                    "E301",
                    f"here the robot is at {where} not at {self._called(task.origin)}",
                    task.span,
                    f"write `go to {mission_name(goal.crossroad)}` "
                    "to go from wherever the robot is",
                )
                return _At(goal.crossroad)
        if isinstance(state, _At):
            self._reachable_from(state.crossroad, task)
            return _At(goal.crossroad)
        if not isinstance(state, _Arriving) or not self.produce:
            return _At(goal.crossroad)
        route = self._route(state.path, goal)
        if isinstance(route, PlanError):
            self._report("E302", str(route), task.span, self._cut_off_hint(goal))
            return _At(goal.crossroad)
        if not route and not goal.via:
            self._report(
                "W404",
                f"the robot is already at {goal.crossroad}; this `go` does nothing",
                task.span,
            )
        # Made directly: dataclasses.replace, per step of 100 long legs, was a tenth of
        # a compile on a large map.
        self.steps.extend(
            Step(s.crossroad, s.arrive_on, s.action, s.depart_on, s.p, index, s.goal) for s in route
        )
        return _Arriving(route[-1].depart_on) if route else state

    def _reachable_from(self, crossroad: str, task: GoTask) -> None:
        """E302 when no arrival at ``crossroad`` has a route to the goal."""
        failure: PlanError | None = None
        for arrival in self.map.arriving(crossroad):
            route = self._route(arrival.name, task.goal)
            if not isinstance(route, PlanError):
                return
            failure = route
        if failure is not None:
            goal = task.goal
            where = f" avoiding {', '.join(goal.avoid.names())}" if goal.avoid else ""
            self._report(
                "E302",
                f"no route from {crossroad} to {goal.crossroad}{where}",
                task.span,
                self._cut_off_hint(goal),
            )

    def _cut_off_hint(self, goal: Goal) -> str | None:
        if not goal.avoid:
            return None
        return f"`avoid {', '.join(goal.avoid.names())}` cuts it off; avoid less"

    def _follow(self, index: int, task: FollowTask, state: _State) -> _State:
        first = self.map.directed_path(task.paths[0])
        if isinstance(state, _Lost):
            self._lost(task, state, "`follow`")
            return _Lost(localizing=state.localizing, silent=True)
        here = (
            self.map.directed_path(state.path).destination
            if isinstance(state, _Arriving)
            else state.crossroad
        )
        if first.origin != here:
            where = (
                self._where(state.path)
                if isinstance(state, _Arriving)
                else f"{self._called(here)},"
            )
            self._report(
                "E303",
                f"{first.name} starts at {first.origin}, but here the robot is at {where[:-1]}",
                task.span,
                f"directed paths leaving {here}: "
                + ", ".join(d.name for d in self.map.departing(here)),
            )
            return _Arriving(task.paths[-1])
        if isinstance(state, _Arriving) and self.produce:
            previous = state.path
            for path in task.paths:
                turn = self.map.turn(previous, path)
                assert turn is not None  # the checker made the chain connect
                action = Action.for_turn(turn)
                p = self.map.p_turn(previous, action, path)
                crossroad = self.map.directed_path(previous).destination
                self.steps.append(Step(crossroad, previous, action, path, p, index))
                previous = path
        return _Arriving(task.paths[-1])

    def _drive(self, index: int, task: DriveTask, state: _State) -> _State:
        if isinstance(state, _Lost):
            self._lost(task, state, "`drive`")
            return state
        if isinstance(state, _At):
            return _Lost(localizing=False)
        current = state.path
        for action in task.actions:
            dep = self.map.depart_for(current, action.intended_turn)
            if dep is None:
                crossroad = self.map.directed_path(current).destination
                branches = ", ".join(
                    Action.for_turn(t).word
                    for d in self.map.departing(crossroad)
                    if (t := self.map.turn(current, d.name)) is not None
                )
                self._report(
                    "E304",
                    f"at {crossroad}, arriving on {current}, there is no branch to take "
                    f"`{action.word}`",
                    task.span,
                    f"possible here: {branches}",
                )
                return _Lost(localizing=False)
            if self.produce:
                p = self.map.p_turn(current, action, dep.name)
                crossroad = self.map.directed_path(current).destination
                self.steps.append(Step(crossroad, current, action, dep.name, p, index))
            current = dep.name
        return _Arriving(current)

"""The plan model: what a compiled mission is, for the CLI and for the executor.

A mission compiles in two layers, both kept in the :class:`Plan`:

- **tasks** (:data:`Task`): the checked mission as data, ``repeat`` unrolled, names
  resolved (stations to their crossroads, paths to directed paths). A :class:`GoTask`
  carries its :class:`Goal` (crossroad, via points, :class:`AvoidSet`, :class:`Cost`),
  so the route can be searched again from wherever the robot really is.
- **steps** (:class:`Step`): the decision at every crossroad of the open-loop route:
  the crossroad, the directed path the robot arrives on, the action, the directed path
  it should depart on, and ``p`` = ``Map.p_turn(arrive_on, action, depart_on)``. Each
  step names the task it serves (``task``, an index into ``Plan.tasks``) and, for a
  ``go``, the goal still ahead of it (``goal``: the via points not yet reached). The
  non-driving tasks (``wait``, ``stop``, localizing after ``start unknown``) appear as
  :class:`PlanEvent` s placed before a step index; :meth:`Plan.timeline` merges both.

Robot state between statements is the directed path it is arriving on. Steps chain:
``steps[i].depart_on == steps[i + 1].arrive_on``.

For the executor (closed loop): run :meth:`Plan.timeline`; at crossroad ``k`` compare
the believed arrival path with ``steps[k].arrive_on``; when they differ (a mis-turn),
call :func:`roomba_dsl.mission.route.plan_route` with ``steps[k].goal`` from the real
arrival path, or :func:`roomba_dsl.mission.plan.continue_plan` to replan the rest of
the mission from task ``steps[k].task``. A plan with ``localize_first`` has no steps:
localize, then call ``continue_plan(map, plan, arrive_on, task=1)``.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Iterable
from dataclasses import dataclass, field
from enum import Enum

from roomba_dsl.errors import Diagnostic, Span
from roomba_dsl.map.model import Action


class Cost(Enum):
    """What a route search minimises (each with a tie-breaker, see docs/missions.md)."""

    RELIABILITY = "reliability"
    """-log p of each step (Table 1 through ``Map.exits``): the route most likely to be
    driven without a mis-turn; the default. Ties go to the shorter route."""
    DISTANCE = "distance"
    """Metres of each departing directed path. Ties go to the more reliable route."""
    TURNS = "turns"
    """One per action that is not ``forward``. Ties go to the shorter route."""


DEFAULT_COST = Cost.RELIABILITY
"""A Roomba mis-turns 25-30% of the time (Table 1): the likeliest route is the best one."""


@dataclass(frozen=True, slots=True)
class AvoidSet:
    """What a route must not use: directed paths, and crossroads it must not enter.

    A path ``b`` in a mission becomes both ``b1`` and ``b2``. A route may leave an
    avoided crossroad it starts at, but never arrives at one.
    """

    directed_paths: frozenset[str] = frozenset()
    crossroads: frozenset[str] = frozenset()

    def __bool__(self) -> bool:
        return bool(self.directed_paths or self.crossroads)

    def names(self) -> tuple[str, ...]:
        """Every avoided name, sorted (crossroads first)."""
        return tuple(sorted(self.crossroads)) + tuple(sorted(self.directed_paths))


NO_AVOID = AvoidSet()


@dataclass(frozen=True, slots=True)
class Goal:
    """Where a ``go`` is heading: enough to search the route again from anywhere.

    ``via`` are the crossroads still to pass through, in order, before ``crossroad``.
    """

    crossroad: str
    via: tuple[str, ...] = ()
    avoid: AvoidSet = NO_AVOID
    cost: Cost = DEFAULT_COST

    def to_json(self) -> dict[str, object]:
        return {
            "crossroad": self.crossroad,
            "via": list(self.via),
            "avoid": list(self.avoid.names()),
            "cost": self.cost.value,
        }


@dataclass(frozen=True, slots=True)
class Step:
    """The decision at one crossroad: arriving on ``arrive_on``, do ``action``.

    ``p`` is the probability that ``action`` really takes the robot onto ``depart_on``
    (``Map.p_turn``). ``task`` indexes ``Plan.tasks``; ``goal`` is the goal still ahead
    (None for ``follow`` and ``drive`` steps).
    """

    crossroad: str
    arrive_on: str
    action: Action
    depart_on: str
    p: float
    task: int = -1
    goal: Goal | None = None

    def to_json(self) -> dict[str, object]:
        out: dict[str, object] = {
            "crossroad": self.crossroad,
            "arrive_on": self.arrive_on,
            "action": self.action.word,
            "code": self.action.code,
            "depart_on": self.depart_on,
            "p": self.p,
            "task": self.task,
        }
        if self.goal is not None:
            out["goal"] = self.goal.to_json()
        return out


# -- tasks: the checked mission ------------------------------------------------------


@dataclass(frozen=True, slots=True)
class LocalizeTask:
    """``start unknown``: drive on with a localization policy until the belief is sure."""

    span: Span


@dataclass(frozen=True, slots=True)
class GoTask:
    """``go A -> C ...`` (``origin`` A: the robot must be at A) or ``go to C ...``."""

    origin: str | None
    goal: Goal
    span: Span


@dataclass(frozen=True, slots=True)
class FollowTask:
    """``follow d1 c1``: drive exactly these directed paths (they chain)."""

    paths: tuple[str, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class DriveTask:
    """``drive forward left``: these actions at the next crossroads."""

    actions: tuple[Action, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class WaitTask:
    """``wait 5 s``: stand still for ``seconds``."""

    seconds: float
    span: Span


@dataclass(frozen=True, slots=True)
class StopTask:
    """``stop``: the mission ends; the robot stops."""

    span: Span


Task = LocalizeTask | GoTask | FollowTask | DriveTask | WaitTask | StopTask
DRIVING_TASKS = (GoTask, FollowTask, DriveTask)


class EventKind(Enum):
    """A non-driving thing the robot does between steps."""

    LOCALIZE = "localize"
    """Find out where the robot is (``start unknown``) before the next step."""
    WAIT = "wait"
    """Stand still for ``PlanEvent.seconds``."""
    STOP = "stop"
    """Stop; the mission is over."""


@dataclass(frozen=True, slots=True)
class PlanEvent:
    """A non-driving task, done before step ``before_step`` (``len(steps)``: at the end)."""

    kind: EventKind
    before_step: int
    task: int
    seconds: float | None = None

    def to_json(self) -> dict[str, object]:
        return {
            "kind": self.kind.value,
            "before_step": self.before_step,
            "task": self.task,
            "seconds": self.seconds,
        }


def success_odds(ps: Iterable[float]) -> tuple[float, float]:
    """The product of ``ps`` and its base-10 logarithm, summed step by step.

    The product is 0 where it is below the smallest normal float (a subnormal such as
    5e-324 is rounding noise, not a probability); the logarithm is exact to float
    precision however long the route, and -inf when some p is 0.
    """
    ps = tuple(ps)
    if any(p == 0.0 for p in ps):
        return 0.0, -math.inf
    product = math.prod(ps)
    return (product if product >= sys.float_info.min else 0.0), math.fsum(map(math.log10, ps))


def odds_text(p: float, log10_p: float) -> str:
    """A probability for people: ``0.178``, ``1e-14``, or ``10^-3200`` below floats."""
    if p > 0.0 or log10_p == -math.inf:
        return f"{p:.3g}"
    return f"10^{log10_p:.0f}"


@dataclass(frozen=True, slots=True)
class Plan:
    """A compiled mission: its tasks, the open-loop route as steps, and totals.

    ``start`` is the directed path the robot arrives on at the first step (None with
    ``localize_first``); ``start_assumed`` says the mission had no ``start`` and the
    compiler chose the best approach to the first ``go``'s origin or ``follow``'s path.
    ``length_m`` sums the departing paths; ``p_success`` is the product of the steps'
    ``p``: the chance to drive the whole route open loop without a mis-turn. A long
    route's product is below the smallest float (10^-3200 for 7,500 steps): then
    ``p_success`` is 0 and ``log10_p_success`` still says how small it is (see
    :func:`success_odds`).
    """

    map_name: str
    start: str | None
    tasks: tuple[Task, ...]
    steps: tuple[Step, ...]
    events: tuple[PlanEvent, ...] = ()
    cost: Cost = DEFAULT_COST
    start_assumed: bool = False
    localize_first: bool = False
    warnings: tuple[Diagnostic, ...] = field(default=())
    length_m: float = 0.0
    p_success: float = 1.0
    log10_p_success: float = 0.0
    """-inf when a step cannot happen (p = 0)."""

    @property
    def p_success_text(self) -> str:
        """``p_success`` for people (:func:`odds_text`)."""
        return odds_text(self.p_success, self.log10_p_success)

    @property
    def actions(self) -> tuple[Action, ...]:
        """The action of every step: the paper's action-code row is ``a.code`` of each."""
        return tuple(s.action for s in self.steps)

    @property
    def end(self) -> str | None:
        """The directed path the robot arrives on when the plan is done."""
        if self.steps:
            return self.steps[-1].depart_on
        return self.start

    def timeline(self) -> tuple[Step | PlanEvent, ...]:
        """Steps and events in the order the robot does them."""
        out: list[Step | PlanEvent] = []
        events = sorted(self.events, key=lambda e: (e.before_step, e.task))
        i = 0
        for k, step in enumerate(self.steps):
            while i < len(events) and events[i].before_step <= k:
                out.append(events[i])
                i += 1
            out.append(step)
        out.extend(events[i:])
        return tuple(out)

    def to_json(self) -> dict[str, object]:
        """The JSON form; ``steps``, ``length_m``, ``p_success`` and ``log10_p_success``
        are fixed keys.

        With ``localize_first`` the route is not known yet: ``length_m``, ``p_success``
        and ``log10_p_success`` are null; ``log10_p_success`` is null too when a step
        cannot happen (its logarithm is -infinity, which JSON has no word for).
        """
        unknown = self.localize_first
        return {
            "map": self.map_name,
            "start": self.start,
            "start_assumed": self.start_assumed,
            "localize_first": self.localize_first,
            "cost": self.cost.value,
            "steps": [s.to_json() for s in self.steps],
            "events": [e.to_json() for e in self.events],
            "actions": [a.code for a in self.actions],
            "length_m": None if unknown else round(self.length_m, 6),
            "p_success": None if unknown else self.p_success,
            "log10_p_success": None
            if unknown or self.log10_p_success == -math.inf
            else round(self.log10_p_success, 6),
            "warnings": [w.to_json() for w in self.warnings],
        }

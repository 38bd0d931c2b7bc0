"""The pilot: the executor's decision at each crossroad, as a pure step function.

Input per crossroad: what the Bayes filter believes (the most likely directed path and
its probability, the most likely crossroad and its probability). Output: the action to
take there, or that the mission is over, plus the events that explain the decision.
The same function decides for the simulator, the virtual Roomba and the real robot;
the drivers (:mod:`roomba_dsl.execute.executor`, :mod:`roomba_dsl.execute.montecarlo`)
reach it through one crossroad step (:mod:`roomba_dsl.execute.step`) and only move
data between it, the filter and the robot. Each kind of leg has its handler.

Policy (closed loop), at each crossroad:

1. A ``go`` leg is done when the belief that the robot stands at its goal crossroad is
   at least ``arrive_confidence`` (0.95: declaring arrival wrongly is the failure a
   user cannot see; the crossroad belief sums the paths arriving there, so it is the
   sharper question), after its ``via`` crossroads (same test).
2. A ``go`` leg with its goal's policy (every leg :func:`~roomba_dsl.execute.legs.
   legs_from_plan` builds) acts through it: with the most likely path at p >=
   ``confidence`` (0.8), the policy's action there (after a mis-turn, the best next
   action at once, no search); less sure, it localizes (below). Measured against the
   action of least expected crossroads under the belief (``sum_p b(p) Q(p, a)`` over the
   eight likeliest paths; dry-run, 400 trials, ``start unknown``, go to W1 on
   maps/warehouse.yaml): 100 % success and 7.9 crossroads against 98.25 % and 11.3 (and
   98.5 %, 10.3-10.6 when used only once the eight hold 90-99 % of the belief); on the
   paper map's localize-then-go, 3.71 against 3.61 crossroads, both 100 %. Between
   lookalike places the averaged action drives into spurs and loops; ``forward`` makes
   the next segment and turn informative.
3. A ``go`` leg without a policy follows its plan while the belief is on it, replans
   the shortest route when another path is confidently the most likely, and otherwise
   localizes: ``forward`` (straight on is the most reliable action), or where the
   believed crossroad has no straight branch, the most reliable action that has one.
4. Give up (outcome ``gave_up``, with the goal, the best belief and what would have
   helped) after more crossroads than the budget: from a known start with only ``go``
   legs, the first crossroad plus the policies' ``budget_quantile`` (99.9th percentile)
   of crossroads with the position known plus ``slack`` (6); otherwise ``max_factor``
   (3) times the planned crossroads plus ``slack``, plus ``localize_budget`` (20) for
   ``start unknown``.

Open loop (``open_loop=True``, the paper's Sec. 5): take the compiled actions in order,
never check, never replan.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from enum import Enum
from typing import NamedTuple, TypeAlias, TypedDict, Unpack

from roomba_dsl.execute.acting import LegPolicy, policy_budget
from roomba_dsl.execute.events import PilotEvent, PilotEventKind
from roomba_dsl.map.model import Action, Map
from roomba_dsl.mission.model import Goal, Step
from roomba_dsl.mission.policy import GoPolicy


class LegKind(Enum):
    """What one part of a compiled mission asks for."""

    __hash__ = object.__hash__  # the pilot dispatches on it at every crossroad (as Turn)

    GO = "go"
    """Reach a goal crossroad (through `via` crossroads), replanning when needed."""
    FOLLOW = "follow"
    """Drive exactly these directed paths; knocked off the chain, get back onto it."""
    DRIVE = "drive"
    """Raw actions, taken as given (tests and experiments)."""
    WAIT = "wait"
    """Stand still for a while."""
    STOP = "stop"
    """End the mission here."""


@dataclass(frozen=True, slots=True)
class Leg:
    """One part of a mission, as the executor pursues it.

    ``steps`` is the compiled plan for the leg from where the robot was expected to be
    when the leg begins; the pilot replans toward ``goal`` from the belief when that is
    wrong. A FOLLOW leg's steps are its chain; knocked off it, the robot is routed
    back to the start of the next chain path still to drive (see :func:`_follow`).
    """

    kind: LegKind
    steps: tuple[Step, ...] = ()
    goal: Goal | None = None
    actions: tuple[Action, ...] = ()
    seconds: float = 0.0
    end_path: str | None = None
    """DRIVE legs: the directed path the compiled actions end on (to score the truth)."""
    policy: LegPolicy | None = None
    """GO legs: the goal's policy; the pilot acts through it (without: it replans)."""


Replanner = Callable[[str, Goal], "tuple[Step, ...] | None"]
"""``replan(arrive_on, goal) -> steps`` (None: the goal cannot be reached from there)."""


class Outcome(Enum):
    """How a mission run ended."""

    __hash__ = object.__hash__  # members are singletons: hashed by identity (as Turn)

    SUCCESS = "success"
    """Every leg done."""
    GAVE_UP = "gave_up"
    """More crossroads than the budget allows."""
    UNREACHABLE = "unreachable"
    """The belief puts the robot where the goal cannot be reached from."""
    ROBOT_FAULT = "robot_fault"
    """The robot stopped on a sensor fault, a lost line or a wheel drop."""
    LINK_LOST = "link_lost"
    """The link to the robot went away."""
    INTERRUPTED = "interrupted"
    """Stopped by the user."""


@dataclass(frozen=True, slots=True)
class PilotConfig:
    """The executor's tunables (documented in the module docstring)."""

    confidence: float = 0.8
    arrive_confidence: float = 0.95
    max_factor: float = 3.0
    slack: int = 6
    budget_quantile: float = 0.999
    localize_budget: int = 20
    open_loop: bool = False
    localize_action: Action = Action.FORWARD


class Belief(NamedTuple):
    """What the filter says at a crossroad, reduced to what the pilot decides on.

    A NamedTuple, as :class:`PilotState` is and for the same reason: the lock-step
    Monte Carlo makes one for every trial at every crossroad, in half the time a frozen
    dataclass takes (0.5 against 1.0 µs).
    """

    path: str
    p_path: float
    crossroad: str
    p_crossroad: float


class PilotState(NamedTuple):
    """Where the pilot is in the mission.

    A NamedTuple, not a frozen dataclass (immutable all the same): the pilot makes two
    or three new states at every crossroad, and ``_replace`` builds one in a quarter of
    the time ``dataclasses.replace`` takes (measured 2.0 against 7.6 µs), which made the
    lock-step Monte Carlo about 10 % faster in one process; :func:`_update` builds one
    in half the time of ``_replace``.
    """

    leg: int = 0
    queue: tuple[Step, ...] = ()
    via_done: int = 0
    crossroads: int = 0
    budget: int = 0
    replans: int = 0
    localize_steps: int = 0
    leg_started: bool = False
    drive_index: int = 0
    expect: str | None = None
    """The directed path the last planned action should have put the robot on."""
    on_chain: bool = True
    """FOLLOW legs: ``expect`` is a path of the chain (not of a detour back to it)."""
    missed: str | None = None
    """FOLLOW legs, on a detour: the chain path the robot must get onto next."""


class _Changes(TypedDict, total=False):
    """Fields of a :class:`PilotState` to change (:func:`_update`), as it types them."""

    leg: int
    queue: tuple[Step, ...]
    via_done: int
    crossroads: int
    budget: int
    replans: int
    localize_steps: int
    leg_started: bool
    drive_index: int
    expect: str | None
    on_chain: bool
    missed: str | None


_FIELD_INDEX = {name: i for i, name in enumerate(PilotState._fields)}


def _update(state: PilotState, **changes: Unpack[_Changes]) -> PilotState:
    """``state._replace(**changes)``, in half the time: ``_replace`` looks every field
    up in the changes, this only the changed ones (two or three states a crossroad, at
    every crossroad of every trial)."""
    values: list[object] = list(state)
    for name, value in changes.items():
        values[_FIELD_INDEX[name]] = value
    return PilotState._make(values)


@dataclass(frozen=True, slots=True)
class Decision:
    """The pilot's answer at a crossroad: an action, or the end with an outcome."""

    action: Action | None
    outcome: Outcome | None = None
    waits_s: tuple[float, ...] = ()
    """Waits (seconds) to stand still before the action (a `wait` between legs)."""
    events: tuple[PilotEvent, ...] = ()
    leg_ends: tuple[int, ...] = ()
    """Legs that ended at this crossroad (for scoring against the truth)."""


def initial_state(
    legs: tuple[Leg, ...],
    config: PilotConfig,
    *,
    start_known: bool = True,
    start: str | None = None,
) -> PilotState:
    """The pilot before the first crossroad, with its crossroad budget.

    From a known ``start`` with every driving leg a `go` with its policy, the budget is
    the first crossroad plus the policies' ``budget_quantile`` of crossroads
    (:func:`~roomba_dsl.execute.acting.policy_budget`) plus ``slack``. Otherwise it is
    ``max_factor`` times the planned crossroads (the first crossroad, where the mission
    starts, included) plus ``slack``, plus ``localize_budget`` when the start is unknown.
    """
    policies = _go_policies(legs)
    from_policies = (
        policy_budget(policies, start, config.budget_quantile) if start and policies else None
    )
    if from_policies is not None:
        return PilotState(budget=1 + from_policies + config.slack)
    planned = 1 + sum(len(leg.steps) + len(leg.actions) for leg in legs)
    budget = int(config.max_factor * planned) + config.slack
    return PilotState(budget=budget + (0 if start_known else config.localize_budget))


def _go_policies(legs: tuple[Leg, ...]) -> list[GoPolicy]:
    """The policies of the `go` legs; empty unless every leg that drives has one (a
    `follow` or `drive` has none)."""
    policies: list[GoPolicy] = []
    for leg in legs:
        if leg.goal is not None and leg.policy is not None:
            policies.append(leg.policy.policy)
        elif leg.steps or leg.actions or leg.goal is not None:
            return []
    return policies


@dataclass(frozen=True, slots=True)
class Pilot:
    """The pilot of one mission: its legs and what it decides with (the map, the
    replanner, the tunables), the same at every crossroad of every trial."""

    legs: tuple[Leg, ...]
    the_map: Map
    replan: Replanner
    config: PilotConfig

    def start(self, start: str | None) -> PilotState:
        """The state before the first crossroad (:func:`initial_state`), arriving on
        ``start`` (None: unknown)."""
        return initial_state(self.legs, self.config, start_known=start is not None, start=start)

    def decide(self, state: PilotState, belief: Belief) -> tuple[PilotState, Decision]:
        """:func:`decide` at the crossroad just reached."""
        return decide(state, self.legs, belief, self.the_map, self.replan, self.config)


class _Crossroad:
    """One call of :func:`decide`: what it decides on, and what it has noted so far
    (events, waits, legs ended) while it passes over legs that end here."""

    __slots__ = ("belief", "config", "events", "leg_ends", "replan", "the_map", "waits")

    def __init__(
        self, belief: Belief, the_map: Map, replan: Replanner, config: PilotConfig
    ) -> None:
        self.belief = belief
        self.the_map = the_map
        self.replan = replan
        self.config = config
        self.events: list[PilotEvent] = []
        self.waits: list[float] = []
        self.leg_ends: list[int] = []

    def note(self, kind: PilotEventKind, **detail: object) -> None:
        self.events.append(PilotEvent(kind, detail))

    def decision(self, what: Action | Outcome) -> Decision:
        """The one place a Decision is made: the action or the end, with the notes."""
        if not (self.events or self.waits or self.leg_ends) and what in _PLAIN:
            return _PLAIN[what]  # most crossroads: an action and nothing to note
        waits, events, ends = tuple(self.waits), tuple(self.events), tuple(self.leg_ends)
        if isinstance(what, Action):
            return Decision(what, None, waits, events, ends)
        return Decision(None, what, waits, events, ends)


_PLAIN: dict[Action | Outcome, Decision] = {action: Decision(action) for action in Action}
"""The decision to take an action with nothing else to note, one per action (a
Decision is a value, so every crossroad that decides just that shares it)."""


_Next: TypeAlias = tuple[PilotState, Action | Outcome | None]
"""A leg handler's answer: the new state and the action to take, the outcome the
mission ends with, or None when the leg is done (the pilot goes on with the next)."""


def decide(
    state: PilotState,
    legs: tuple[Leg, ...],
    belief: Belief,
    the_map: Map,
    replan: Replanner,
    config: PilotConfig,
) -> tuple[PilotState, Decision]:
    """Decide what to do at the crossroad just reached.

    Legs that end here (a `wait`, a goal reached) are passed over until one asks for an
    action or the mission ends; each leg kind has its handler (:data:`_CLOSED_LOOP`).

    Args:
        state: the pilot's state before this crossroad.
        legs: the mission.
        belief: the filter's answer at this crossroad (ignored in open loop).
        replan: ``replan(arrive_on, goal) -> steps``, or None when unreachable.
    Returns:
        The new state and the decision.
    """
    here = _Crossroad(belief, the_map, replan, config)
    state = _update(state, crossroads=state.crossroads + 1)
    if state.crossroads > state.budget:
        leg = legs[state.leg] if state.leg < len(legs) else None
        here.note(
            PilotEventKind.GAVE_UP,
            crossroads=state.crossroads - 1,
            budget=state.budget,
            **give_up_reason(leg, belief, config),
        )
        return state, here.decision(Outcome.GAVE_UP)
    handlers = _OPEN_LOOP if config.open_loop else _CLOSED_LOOP
    while state.leg < len(legs):
        leg = legs[state.leg]
        if not state.leg_started:
            state = _update(
                state, queue=leg.steps, via_done=0, drive_index=0, leg_started=True, on_chain=True
            )
        state, what = handlers[leg.kind](state, leg, here)
        if what is not None:
            return state, here.decision(what)
        here.leg_ends.append(state.leg)
        state = _update(state, leg=state.leg + 1, leg_started=False)
    return state, here.decision(Outcome.SUCCESS)


def give_up_reason(leg: Leg | None, belief: Belief, config: PilotConfig) -> dict[str, object]:
    """What a `gave_up` names: the goal, the best belief then, and what would have helped."""
    goal = leg.goal.crossroad if leg is not None and leg.goal is not None else None
    if belief.p_path < config.confidence:
        helped = (
            "the belief never settled: places that look alike need telling apart "
            "(distinct marks on the floor, or a profile calibrated on this floor)"
        )
    else:
        helped = (
            "the robot knew where it was but kept mis-turning: more reliable turns "
            "(calibrate the map's turn reliabilities) or a larger budget"
        )
    return {
        "goal": goal,
        "believed": belief.path,
        "p": round(belief.p_path, 4),
        "at": belief.crossroad,
        "p_at": round(belief.p_crossroad, 4),
        "would_help": helped,
    }


def gave_up_text(detail: dict[str, object]) -> str:
    """One line for a `gave_up` event: the RunResult's detail and the CLI's text."""
    goal = detail.get("goal")
    toward = f" toward {goal}" if goal else ""
    return (
        f"gave up{toward} after {detail.get('crossroads')} crossroads (budget "
        f"{detail.get('budget')}); best belief {detail.get('believed')} p={detail.get('p')} "
        f"at {detail.get('at')} p={detail.get('p_at')}; would have helped: "
        f"{detail.get('would_help')}"
    )


def _stop(state: PilotState, leg: Leg, here: _Crossroad) -> _Next:
    here.leg_ends.append(state.leg)  # the stop leg ends here, and the mission with it
    return state, Outcome.SUCCESS


def _wait(state: PilotState, leg: Leg, here: _Crossroad) -> _Next:
    here.waits.append(leg.seconds)
    return state, None


def _drive(state: PilotState, leg: Leg, here: _Crossroad) -> _Next:
    if state.drive_index >= len(leg.actions):
        return state, None
    action = leg.actions[state.drive_index]
    here.note(PilotEventKind.DRIVE, action=action.word)
    return _update(state, drive_index=state.drive_index + 1, expect=None), action


def _open_loop(state: PilotState, leg: Leg, here: _Crossroad) -> _Next:
    """A `go` or `follow` leg in open loop: the compiled steps in order, unchecked."""
    if not state.queue:
        return state, None
    step, rest = state.queue[0], state.queue[1:]
    return _update(state, queue=rest), step.action


def _go(state: PilotState, leg: Leg, here: _Crossroad) -> _Next:
    """A `go` leg: arrived, on the plan, elsewhere (replan), or unsure (localize)."""
    assert leg.goal is not None
    goal, belief = leg.goal, here.belief
    state = _count_via(state, goal, belief, here.config)
    if state.via_done >= len(goal.via) and _at(belief, goal.crossroad, here.config):
        here.note(PilotEventKind.ARRIVED, goal=goal.crossroad, p=round(belief.p_crossroad, 4))
        return state, None
    if leg.policy is not None:
        return _go_by_policy(state, leg.policy, goal, here)
    if state.queue and state.queue[0].arrive_on == belief.path:
        return _take(state, state.queue)
    if belief.p_path >= here.config.confidence:
        return _replan_go(state, goal, here)
    return _localize(state, here)


def _go_by_policy(state: PilotState, policy: LegPolicy, goal: Goal, here: _Crossroad) -> _Next:
    """A `go` leg through its policy: the believed path's action when confident, else
    localize."""
    belief = here.belief
    if belief.p_path < here.config.confidence:
        # Unsure: localize (see the module docstring for why not the policy's actions).
        return _localize(state, here)
    reachable, action, departs_on = policy.move(belief.path, state.via_done)
    if not reachable:
        here.note(PilotEventKind.UNREACHABLE, **{"from": belief.path, "goal": goal.crossroad})
        return state, Outcome.UNREACHABLE
    if action is None:  # at the goal by the path belief; the crossroad belief is not sure yet
        return _localize(state, here)
    if state.expect is not None and state.expect != belief.path:
        here.note(
            PilotEventKind.REPLAN,
            expected=state.expect,
            believed=belief.path,
            p=round(belief.p_path, 4),
            action=action.word,
        )
        return _update(state, expect=departs_on, replans=state.replans + 1), action
    return _update(state, expect=departs_on), action


def _replan_go(state: PilotState, goal: Goal, here: _Crossroad) -> _Next:
    """Confidently elsewhere (or with no plan yet): a route from the belief to the goal."""
    belief = here.belief
    steps = here.replan(belief.path, replace(goal, via=goal.via[state.via_done :]))
    if steps is None:
        here.note(PilotEventKind.UNREACHABLE, **{"from": belief.path, "goal": goal.crossroad})
        return state, Outcome.UNREACHABLE
    expected = state.queue[0].arrive_on if state.queue else state.expect
    # With a plan that disagrees, this is a replan; without one (after localizing, or a
    # leg with no steps yet) it is the first plan.
    here.note(
        PilotEventKind.REPLAN if expected else PilotEventKind.PLAN,
        expected=expected,
        believed=belief.path,
        p=round(belief.p_path, 4),
        steps=len(steps),
    )
    if expected:
        state = _update(state, replans=state.replans + 1)
    if not steps:
        # Already at the goal by the path belief, though the crossroad belief is not
        # yet confident: go on localizing.
        return _localize(state, here)
    return _take(state, steps)


def _take(state: PilotState, steps: tuple[Step, ...]) -> tuple[PilotState, Action]:
    """The first of ``steps``; the rest become the queue."""
    step = steps[0]
    return _update(state, queue=steps[1:], expect=step.depart_on), step.action


def _follow(state: PilotState, leg: Leg, here: _Crossroad) -> _Next:
    """One crossroad of a ``follow`` leg.

    On the chain: take its next step. Off it (a mis-turn): the next chain path still to
    drive is the target (the last one again if the mis-turn came at the end); go to
    the crossroad it starts at by the best route, then turn onto it.
    """
    queue, belief = state.queue, here.belief
    if queue and queue[0].arrive_on == belief.path:
        step = queue[0]
        return _update(state, queue=queue[1:], expect=step.depart_on, on_chain=True), step.action
    if not queue and state.on_chain and belief.path == state.expect:
        return state, None
    # Off the chain. The chain path to get onto: the one just missed (the last chain
    # path again when the chain was driven but the belief says the robot is elsewhere).
    if state.on_chain and state.expect is not None:
        target: str | None = state.expect
    else:
        target = state.missed or leg.end_path
    assert target is not None
    if belief.p_path < here.config.confidence:
        localizing, action = _localize(state, here)
        # Keep the chain and the path to rejoin it: localizing does not give them up.
        return _update(localizing, queue=queue, missed=target, on_chain=False), action
    return _rejoin(state, target, here)


def _rejoin(state: PilotState, target: str, here: _Crossroad) -> _Next:
    """Confidently off the chain: turn onto ``target`` if it starts here, else head for
    the crossroad it starts at (``target`` is then the path missed, off the chain)."""
    belief, the_map = here.belief, here.the_map
    origin = the_map.directed_paths[target].origin
    replans = state.replans + 1
    if the_map.directed_paths[belief.path].destination == origin:
        turn = the_map.turn(belief.path, target)
        assert turn is not None
        _note_replan(here, state, steps=1)
        # The queue still starts with the step after ``target``: re-driving it rejoins it.
        state = _update(state, expect=target, on_chain=True, missed=None, replans=replans)
        return state, Action.for_turn(turn)
    detour = here.replan(belief.path, Goal(origin))
    if not detour:
        localizing, action = _localize(state, here)
        return _update(localizing, missed=target, on_chain=False), action
    _note_replan(here, state, steps=len(detour) + 1)
    expect = detour[0].depart_on
    state = _update(state, expect=expect, on_chain=False, missed=target, replans=replans)
    return state, detour[0].action


def _note_replan(here: _Crossroad, state: PilotState, *, steps: int) -> None:
    belief = here.belief
    here.note(
        PilotEventKind.REPLAN,
        expected=state.expect,
        believed=belief.path,
        p=round(belief.p_path, 4),
        steps=steps,
    )


def _localize(state: PilotState, here: _Crossroad) -> tuple[PilotState, Action]:
    belief = here.belief
    action = _localize_action(here.the_map, belief.path, here.config)
    here.note(
        PilotEventKind.LOCALIZE, believed=belief.path, p=round(belief.p_path, 4), action=action.word
    )
    # The plan no longer applies from an unknown place; replan once confident.
    return _update(state, queue=(), expect=None, localize_steps=state.localize_steps + 1), action


_Handler = Callable[[PilotState, Leg, _Crossroad], _Next]

_CLOSED_LOOP: dict[LegKind, _Handler] = {
    LegKind.GO: _go,
    LegKind.FOLLOW: _follow,
    LegKind.DRIVE: _drive,
    LegKind.WAIT: _wait,
    LegKind.STOP: _stop,
}
"""What each leg kind does at a crossroad, closed loop."""
_OPEN_LOOP: dict[LegKind, _Handler] = {
    **_CLOSED_LOOP,
    LegKind.GO: _open_loop,
    LegKind.FOLLOW: _open_loop,
}
"""Open loop (the paper's Sec. 5): `go` and `follow` take their compiled steps blind."""


def _localize_action(the_map: Map, believed: str, config: PilotConfig) -> Action:
    """The localizing action, or, where the believed crossroad has no branch for it
    (straight on at a T met from its stem, a bend, a dead end), the most reliable
    action that has one: driving into a missing branch only loses the line."""
    preferred = (config.localize_action, Action.FORWARD, Action.RIGHT, Action.LEFT, Action.BACK)
    table = the_map.reliability_at(the_map.directed_paths[believed].destination)
    options = [a for a in preferred if the_map.depart_for(believed, a.intended_turn) is not None]
    if not options:
        return config.localize_action
    if options[0] is config.localize_action:
        return options[0]
    return max(options, key=lambda a: table[a][a.intended_turn])


def _count_via(state: PilotState, goal: Goal, belief: Belief, config: PilotConfig) -> PilotState:
    if state.via_done < len(goal.via) and _at(belief, goal.via[state.via_done], config):
        return _update(state, via_done=state.via_done + 1)
    return state


def _at(belief: Belief, crossroad: str | None, config: PilotConfig) -> bool:
    return (
        crossroad is not None
        and belief.crossroad == crossroad
        and belief.p_crossroad >= config.arrive_confidence
    )

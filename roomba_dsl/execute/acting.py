"""A `go` leg's policy as the pilot uses it: the action for the believed path, and
the give-up budget from the policies' distribution of crossroads.

The policy (:mod:`roomba_dsl.mission.policy`) gives the best action for each directed
path the robot may be arriving on, solved once per goal when the legs are built.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple, TypeAlias

from roomba_dsl.map.model import Action
from roomba_dsl.mission.policy import (
    GoPolicy,
    crossroads_distribution,
    give_up_budget,
    settled_budget,
)
from roomba_dsl.mission.turn_table import ACTIONS, FloatArray


class Move(NamedTuple):
    """What a `go` leg's policy does arriving on a directed path at a stage."""

    reachable: bool
    """The goal can be reached from there."""
    action: Action | None
    """The policy's action (None: at the goal by the path, or unreachable)."""
    departs_on: str | None
    """The directed path the action means to put the robot on."""


@dataclass(frozen=True, eq=False)
class LegPolicy:
    """A `go` leg's policy, read at the stage the pilot has counted (via crossroads
    passed; past the last, the policy's done stage)."""

    policy: GoPolicy
    _moves: dict[tuple[str, int], Move] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )
    """:meth:`move`'s answers so far: the pilot asks at every crossroad of every trial,
    from the few paths the trials drive, and numpy lookups cost microseconds each."""

    def move(self, arrive_on: str, stage: int) -> Move:
        """The policy's :class:`Move` arriving on ``arrive_on`` in ``stage``."""
        key = (arrive_on, stage)
        found = self._moves.get(key)
        if found is None:
            found = self._moves[key] = self._read(arrive_on, min(stage, self.policy.done_stage))
        return found

    def _read(self, arrive_on: str, stage: int) -> Move:
        policy, table = self.policy, self.policy.table
        reachable = math.isfinite(policy.expected_cost(arrive_on, stage))
        s = table.index[arrive_on]  # expected_cost has checked the name
        a = int(policy.choice[stage, s])
        if a < 0:
            return Move(reachable, None, None)
        # The outcome the action intends is the branch of its turn (as Map.depart_for).
        departs = int(table.succ[table.intended[a, s], s])
        return Move(reachable, ACTIONS[a], table.names[departs])


def policy_budget(policies: Sequence[GoPolicy], start: str, quantile: float) -> int | None:
    """The crossroads within which ``policies``, one after the other, finish with
    probability ``quantile`` from ``start``, the position known (their distribution)."""
    key = (tuple(policies), start, quantile)
    if key not in _BUDGETS:
        pmf = crossroads_distribution(key[0], start, until=quantile)
        _remember(key, give_up_budget(pmf, quantile))
    return _BUDGETS[key]


def note_distribution(
    policies: Sequence[GoPolicy], start: str, pmf: FloatArray, until: float, quantile: float
) -> None:
    """Tell :func:`policy_budget` the distribution ``pmf`` of ``policies`` from ``start``
    to ``until`` (a caller that needs it to more mass, as the outlook does): where it
    settles the budget (:func:`settled_budget`), no second distribution is computed."""
    budget = settled_budget(pmf, until, quantile)
    if budget is not None:
        _remember((tuple(policies), start, quantile), budget)


_BudgetKey: TypeAlias = tuple[tuple[GoPolicy, ...], str, float]
_BUDGETS: dict[_BudgetKey, int | None] = {}
"""Budgets by their policies (the objects), start and quantile: every trial of a
dry-run starts the same mission from the same place, and on a large map the
distribution takes seconds."""
_KEPT_BUDGETS = 64


def _remember(key: _BudgetKey, budget: int | None) -> None:
    if len(_BUDGETS) >= _KEPT_BUDGETS:  # the oldest goes: it holds its policies' arrays
        del _BUDGETS[next(iter(_BUDGETS))]
    _BUDGETS[key] = budget

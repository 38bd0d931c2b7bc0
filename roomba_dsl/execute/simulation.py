"""A compiled mission set up for the topological simulator, once for all its trials.

What a dry-run trial needs, whichever driver runs it: the legs, the replanner and the
pilot's tunables; the filter; the robot's profile, its noise and the map's turn model.
The drivers are above it: one trial (:class:`roomba_dsl.execute.dryrun.DryRun`, the
executor on a TopologicalRobot) and many in lock step
(:mod:`roomba_dsl.execute.montecarlo`, over processes in :mod:`roomba_dsl.execute.pool`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Self

import numpy as np

from roomba_dsl.execute.legs import check_open_loop, legs_from_plan, make_replanner
from roomba_dsl.execute.pilot import Leg, Pilot, PilotConfig, PilotState, Replanner
from roomba_dsl.localize.bayes import Localizer
from roomba_dsl.localize.profile import RobotProfile
from roomba_dsl.map.model import Map
from roomba_dsl.mission.model import Plan
from roomba_dsl.sim.noise import NoiseModel
from roomba_dsl.sim.topological import TurnModel


@dataclass(frozen=True)
class Simulation:
    """Everything a dry-run of one mission needs, built once for all its trials."""

    plan: Plan
    the_map: Map
    legs: tuple[Leg, ...]
    localizer: Localizer
    replan: Replanner
    profile: RobotProfile
    noise: NoiseModel
    config: PilotConfig
    perfect_turns: bool = False
    """The robot always takes the commanded turn (odometry still drifts)."""
    turns: TurnModel | None = None
    """The map's turn model, shared by every trial (built by :meth:`prepare`)."""
    start_state: PilotState | None = None
    """The pilot's state before the first crossroad, its give-up budget included (built
    by :meth:`prepare`: on a large map the budget, the policies' distribution of
    crossroads, takes seconds, and worker processes forked after it share it)."""

    @classmethod
    def prepare(
        cls,
        plan: Plan,
        the_map: Map,
        profile: RobotProfile,
        *,
        open_loop: bool = False,
        noise: NoiseModel | None = None,
        config: PilotConfig | None = None,
        perfect_turns: bool = False,
    ) -> Self:
        """Build the legs, the replanner, the filter and the turn model of ``plan``.

        Raises:
            UsageError: open loop with ``start unknown``.
        """
        config = config or PilotConfig()
        if open_loop or config.open_loop:
            check_open_loop(plan)
        if open_loop != config.open_loop:
            config = replace(config, open_loop=open_loop)
        legs = legs_from_plan(plan, the_map)
        replan = make_replanner(the_map)
        return cls(
            plan=plan,
            the_map=the_map,
            legs=legs,
            localizer=Localizer.build(the_map, profile),
            replan=replan,
            profile=profile,
            noise=noise or NoiseModel(),
            config=config,
            perfect_turns=perfect_turns,
            turns=TurnModel(the_map),
            start_state=Pilot(legs, the_map, replan, config).start(plan.start),
        )

    @property
    def pilot(self) -> Pilot:
        """What the pilot decides with (the same for every trial)."""
        return Pilot(self.legs, self.the_map, self.replan, self.config)

    def first_state(self) -> PilotState:
        """The pilot's state before the first crossroad (:attr:`start_state` once
        prepared)."""
        return self.start_state or self.pilot.start(self.plan.start)

    def true_start(self, rng: np.random.Generator) -> str:
        """Where the simulated robot really starts: the plan's start, or (``start
        unknown``) a directed path drawn uniformly."""
        if self.plan.start is not None:
            return self.plan.start
        names = sorted(self.the_map.directed_paths)
        return names[int(rng.integers(len(names)))]

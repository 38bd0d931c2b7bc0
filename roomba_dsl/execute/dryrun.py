"""Dry-runs: a compiled mission on the topological simulator, once or many times.

One trial is the executor's closed loop (:func:`roomba_dsl.execute.executor.execute`)
on a seeded TopologicalRobot. Many trials run in lock step
(:mod:`roomba_dsl.execute.montecarlo`: the same crossroad step, with the noise and the
filter batched across trials; :mod:`roomba_dsl.execute.pool` hands them out), and trial
``i`` of ``trials(N, S)`` is ``trial(S + i)``. What both need is built once by
:meth:`Simulation.prepare`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from roomba_dsl.contract import Robot
from roomba_dsl.errors import UsageError
from roomba_dsl.execute.executor import execute
from roomba_dsl.execute.legs import make_replanner
from roomba_dsl.execute.montecarlo import DEFAULT_SLOTS
from roomba_dsl.execute.pool import auto_workers, run_trials
from roomba_dsl.execute.result import CrossroadReport, RunResult
from roomba_dsl.execute.simulation import Simulation
from roomba_dsl.execute.stats import Summary, summarize
from roomba_dsl.execute.triplog import TripLogWriter
from roomba_dsl.sim.topological import TopologicalRobot

__all__ = ["DryRun", "make_replanner"]
"""``make_replanner`` lives in :mod:`roomba_dsl.execute.legs`; it is named here too
for the callers that build a run's parts from this module."""


@dataclass(frozen=True)
class DryRun(Simulation):
    """A mission set up for the simulator (:class:`Simulation`) and the two ways to run
    it: one trial, or many in lock step."""

    def trial(
        self,
        seed: int,
        *,
        log: TripLogWriter | None = None,
        on_crossroad: Callable[[CrossroadReport], None] | None = None,
        keep_reports: bool = True,
        keep_samples: bool = False,
    ) -> RunResult:
        """One seeded trial; the same seed gives the same trial."""
        rng = np.random.default_rng(seed)
        start = self.true_start(rng)
        robot = TopologicalRobot(
            self.the_map,
            start,
            rng,
            self.profile,
            self.noise,
            perfect_turns=self.perfect_turns,
            turns=self.turns,
        )
        result = self.run_on(
            robot,
            log=log,
            on_crossroad=on_crossroad,
            keep_reports=keep_reports,
            keep_samples=keep_samples,
        )
        return replace(result, drift_m=robot.drift_m)

    def run_on(
        self,
        robot: Robot,
        *,
        log: TripLogWriter | None = None,
        on_crossroad: Callable[[CrossroadReport], None] | None = None,
        keep_reports: bool = True,
        keep_samples: bool = False,
    ) -> RunResult:
        """The mission once on ``robot`` (a simulator of another kind, placed by its
        caller at :meth:`true_start`), with the filter and pilot of every trial."""
        return execute(
            self.legs,
            self.the_map,
            robot,
            self.localizer,
            self.replan,
            start=self.plan.start,
            config=self.config,
            log=log,
            on_crossroad=on_crossroad,
            keep_reports=keep_reports,
            keep_samples=keep_samples,
        )

    def trials(
        self,
        count: int,
        seed: int,
        progress: Callable[[int, int], None] | None = None,
        *,
        workers: int | None = None,
        slots: int = DEFAULT_SLOTS,
    ) -> tuple[Summary, bool]:
        """``count`` trials seeded ``seed, seed + 1, ...``, in lock step; trial ``i`` is
        ``trial(seed + i)``. Stops early on Ctrl-C.

        Args:
            progress: called with (trials finished, count) as trials finish.
            workers: processes to split the trials over (None: :func:`auto_workers`,
                two for runs of many planned crossroads where two CPUs are free to
                use, else one). The results do not depend on it.
            slots: trials in flight at once per process
                (:func:`roomba_dsl.execute.pool.run_lockstep`).
        Returns:
            The summary of the trials run, and whether all ``count`` ran. A first
            Ctrl-C starts no more trials and finishes those in flight, so the summary
            covers seeds ``seed`` to ``seed + n - 1``; a second stops at once (the
            trials finished before the first unfinished one).
        Raises:
            UsageError: ``count`` < 1.
            KeyboardInterrupt: stopped before any trial finished.
        """
        if count < 1:
            raise UsageError(f"--trials {count}: need at least one trial")
        if workers is None:
            workers = auto_workers(count, len(self.plan.steps) + 1)
        results, complete = run_trials(
            self, range(seed, seed + count), workers=workers, slots=slots, progress=progress
        )
        if not results:
            raise KeyboardInterrupt
        return summarize(results), complete

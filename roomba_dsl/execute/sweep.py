"""A sweep: the Monte Carlo trials of several missions, one summary each.

Every mission gets the same seeds (trial ``i`` of each is seed ``S + i``), so each
summary is the one its own ``dry-run MISSION --trials N --seed S`` gives. Here the
missions run one after another on this machine (:meth:`DryRun.trials`, over the local
worker pool); :mod:`roomba_dsl.execute.cluster` runs them all at once over a Dask
cluster and returns the same :class:`MissionSummary` list.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from roomba_dsl.execute.dryrun import DryRun
from roomba_dsl.execute.stats import Summary

Progress = Callable[[int, int], None]
"""Called with (trials finished, trials) over the whole sweep."""


@dataclass(frozen=True, slots=True)
class MissionSummary:
    """One mission's part of a sweep."""

    mission: str
    """The mission file, as the user named it."""
    summary: Summary
    complete: bool
    """All the trials asked for ran (False after a Ctrl-C)."""


def sweep_here(
    missions: Sequence[tuple[str, DryRun]],
    count: int,
    seed: int,
    progress: Progress | None = None,
) -> list[MissionSummary]:
    """``count`` trials from ``seed`` of each ``(name, run)``, in this order, here.

    Returns:
        A summary per mission that ran, in order. After a Ctrl-C (see
        :meth:`DryRun.trials`) the last is partial and no later mission starts.
    Raises:
        KeyboardInterrupt: stopped before the first mission finished any trial.
    """
    total = count * len(missions)
    done: list[MissionSummary] = []
    for name, run in missions:
        before = len(done) * count

        def step(finished: int, _count: int, before: int = before) -> None:
            if progress is not None:
                progress(before + finished, total)

        try:
            summary, complete = run.trials(count, seed, step)
        except KeyboardInterrupt:
            if not done:
                raise
            break
        done.append(MissionSummary(name, summary, complete))
        if not complete:
            break
    return done

"""Monte Carlo dry-runs in lock step: many seeded trials of one mission at once.

The sequential driver (:func:`roomba_dsl.execute.executor.execute` on a
TopologicalRobot) pays a few dozen numpy calls per crossroad on arrays of a dozen
numbers; that, not the arithmetic, is what a crossroad costs. Here the trials still
running advance together, one crossroad per step:

1. **drive**: the trials are grouped by the directed path they are driving; each draws
   its noise from its own generator (:func:`roomba_dsl.sim.noise.draw_noise`), then
   :func:`roomba_dsl.sim.noise.drive_courses` drives the whole group at once;
2. **filter**: each group's segments are resampled at once (:class:`Resampled`), all
   trials' are matched at once (:meth:`Localizer.measure_resampled`), then
   :meth:`Localizer.advance_batch` predicts every trial with its own action and
   corrects it;
3. **decide**: per trial, :func:`roomba_dsl.execute.pilot.decide`, the one decision
   function every driver uses;
4. **turn**: per trial, :meth:`TurnModel.draw` from its own generator.

Trial ``i`` draws from ``np.random.default_rng(seeds[i])`` in the order the
TopologicalRobot does (start, then per crossroad the segment's noise and the turn), and
every batched operation works along a trial's row, giving bit for bit what the trial
gives alone; so trial ``i`` has the same :class:`RunResult` as ``DryRun.trial(seeds[i])``
(tests/test_montecarlo.py checks it). The trials run in a rolling pool of ``slots``:
when one ends, its slot takes the next seed, so the batch stays full until the last
trials. Results keep no per-crossroad reports, as the sequential Monte Carlo did not.

:func:`run_trials` can also split the seeds into blocks over worker processes (forked,
so the prepared DryRun is inherited, not pickled); the blocks are merged in seed
order, so the results do not depend on how many workers ran them.

A Ctrl-C stops the run and returns the trials finished so far, up to the first one
that did not finish (seeds in an unbroken run, as the summary reports them).
"""

from __future__ import annotations

import math
import multiprocessing
import os
import signal
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, wait
from typing import TYPE_CHECKING

import numpy as np

from roomba_dsl.execute.executor import RunResult, _reached
from roomba_dsl.execute.pilot import Belief, PilotState, decide, initial_state
from roomba_dsl.localize.odometry import Pose
from roomba_dsl.localize.shape import Resampled
from roomba_dsl.map.model import Action
from roomba_dsl.sim.noise import NoiseDraws, Tracks, course_for, draw_noise, drive_courses
from roomba_dsl.sim.topological import TurnModel, odometry_drift_m

if TYPE_CHECKING:
    from roomba_dsl.execute.dryrun import DryRun

DEFAULT_SLOTS = 2048
"""Trials in flight at once: enough that each step's numpy calls are shared by many
trials, and that the last steps, when few trials are left, are few (10,000 trials of
the Table 3 drive: 1,024 slots about 10 % slower than 2,048; 4,096 no faster)."""
MAX_AUTO_WORKERS = 2
"""Worker processes when the caller leaves it to :func:`auto_workers`: the issue's
target machine has two cores, and a Monte Carlo run should leave a bigger one usable."""
MIN_TRIALS_PER_WORKER = 1000
"""Below this a worker costs more (the fork, the results sent back) than it saves."""
BLOCKS_PER_WORKER = 2
"""Blocks of seeds per worker: progress is reported per block, but a block's last steps
run with few trials in flight (measured, 10,000 trials on two workers: 2 blocks each
5.2-6.4 s, 4 blocks 6.9-7.1 s)."""


class _Trial:
    """One running trial's own state (mutable: the driver's inner loop updates it in
    place at every crossroad; nothing outside this module sees it)."""

    __slots__ = (
        "believed",
        "driving",
        "index",
        "last_action",
        "reached",
        "rng",
        "start",
        "state",
        "true_paths",
    )

    def __init__(self, index: int, rng: np.random.Generator, start: str, state: PilotState) -> None:
        self.index = index
        self.rng = rng
        self.start = start
        self.state = state
        self.driving = start
        self.last_action: Action | None = None
        self.true_paths: list[str] = []
        self.believed: list[str] = []
        self.reached: list[bool] = []


def auto_workers(trials: int) -> int:
    """How many worker processes :func:`run_trials` should use for ``trials`` trials:
    one (in-process) unless every worker gets at least :data:`MIN_TRIALS_PER_WORKER`,
    the platform can fork, and the process may use more than one CPU."""
    if "fork" not in multiprocessing.get_all_start_methods():
        return 1
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not on every platform
        cpus = os.cpu_count() or 1
    return max(1, min(MAX_AUTO_WORKERS, cpus, trials // MIN_TRIALS_PER_WORKER))


def run_trials(
    dry: DryRun,
    seeds: Sequence[int],
    *,
    workers: int = 1,
    slots: int = DEFAULT_SLOTS,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[list[RunResult], bool]:
    """:func:`run_lockstep` in this process (``workers`` 1), or over ``workers`` forked
    processes, each running blocks of consecutive seeds in lock step.

    The results are the same either way (each trial depends only on its seed). With
    workers, ``progress`` is called as blocks finish, and a Ctrl-C keeps the blocks
    finished before the first unfinished one (workers ignore it; the blocks they
    were running are dropped).
    """
    seeds = list(seeds)
    if workers <= 1 or len(seeds) < 2 or "fork" not in multiprocessing.get_all_start_methods():
        return run_lockstep(dry, seeds, slots=slots, progress=progress)
    size = max(1, math.ceil(len(seeds) / (workers * BLOCKS_PER_WORKER)))
    blocks = [seeds[i : i + size] for i in range(0, len(seeds), size)]
    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("fork"),
        initializer=_start_worker,
        initargs=(dry, slots),
    )
    outputs: dict[int, tuple[list[RunResult], bool]] = {}
    complete = True
    try:
        futures: dict[Future[tuple[list[RunResult], bool]], int] = {
            pool.submit(_run_block, block): b for b, block in enumerate(blocks)
        }
        pending = set(futures)
        done = 0
        while pending:
            finished, pending = wait(pending, return_when="FIRST_COMPLETED")
            for future in finished:
                outputs[futures[future]] = future.result()
                done += len(outputs[futures[future]][0])
            if progress:
                progress(done, len(seeds))
    except KeyboardInterrupt:
        complete = False
    finally:
        pool.shutdown(wait=complete, cancel_futures=True)
    results: list[RunResult] = []
    for b in range(len(blocks)):
        if b not in outputs:
            return results, False
        block_results, block_complete = outputs[b]
        results.extend(block_results)
        if not block_complete:
            return results, False
    return results, complete


_WORKER: list[tuple[DryRun, int]] = []
"""In a worker process only: the DryRun it inherited and its slot count."""


def _start_worker(dry: DryRun, slots: int) -> None:
    # Ctrl-C is the parent's to handle: it drops the blocks still running.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORKER.append((dry, slots))


def _run_block(seeds: list[int]) -> tuple[list[RunResult], bool]:
    dry, slots = _WORKER[0]
    return run_lockstep(dry, seeds, slots=slots)


def run_lockstep(
    dry: DryRun,
    seeds: Sequence[int],
    *,
    slots: int = DEFAULT_SLOTS,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[list[RunResult], bool]:
    """Run one trial of ``dry`` per seed, in lock step.

    Args:
        seeds: one per trial; trial ``i`` is ``dry.trial(seeds[i])``.
        slots: trials in flight at once.
        progress: called with (trials finished, trials) after each step that
            finished some.
    Returns:
        The results in seed order, and whether all ran: after a Ctrl-C, the results
        of the trials finished before the first unfinished one.
    """
    total = len(seeds)
    results: list[RunResult | None] = [None] * total
    try:
        _run(dry, seeds, results, max(1, min(slots, total)), progress)
    except KeyboardInterrupt:
        finished: list[RunResult] = []
        for result in results:
            if result is None:
                break
            finished.append(result)
        return finished, False
    return [r for r in results if r is not None], True


def _run(
    dry: DryRun,
    seeds: Sequence[int],
    results: list[RunResult | None],
    slots: int,
    progress: Callable[[int, int], None] | None,
) -> None:
    the_map, legs, localizer, config = dry.the_map, dry.legs, dry.localizer, dry.config
    profile, noise, replan = dry.profile, dry.noise, dry.replan
    turns = dry.turns or TurnModel(the_map)
    names, crossroads = localizer.names, localizer.crossroads
    paths = the_map.directed_paths
    points = localizer.bank.points
    total = len(seeds)
    first_belief = localizer.initial(dry.plan.start)
    pilot_start = initial_state(legs, config, start_known=dry.plan.start is not None)

    live: list[_Trial | None] = [None] * slots
    beliefs = np.empty((slots, localizer.size))
    # The odometry track of each slot (see noise.Track): pose, clock, heading, residuals.
    x, y, phi, clock = (np.zeros(slots) for _ in range(4))
    heading = np.full(slots, np.nan)
    left_res, right_res = np.zeros(slots), np.zeros(slots)
    queue = iter(range(total))
    done = 0

    def admit(slot: int) -> None:
        index = next(queue, None)
        if index is None:
            live[slot] = None
            return
        rng = np.random.default_rng(seeds[index])
        live[slot] = _Trial(index, rng, dry.true_start(rng), pilot_start)
        beliefs[slot] = first_belief
        x[slot] = y[slot] = phi[slot] = clock[slot] = 0.0
        heading[slot] = np.nan
        left_res[slot] = right_res[slot] = 0.0

    for slot in range(slots):
        admit(slot)
    while True:
        groups: dict[str, list[int]] = {}
        for slot, trial in enumerate(live):
            if trial is not None:
                groups.setdefault(trial.driving, []).append(slot)
        if not groups:
            return
        order: list[int] = []
        parts: list[Resampled] = []
        for path, members in groups.items():
            course = course_for(paths[path].geometry, profile, noise)
            draws = NoiseDraws.empty(course, len(members))
            for row, slot in enumerate(members):
                draw_noise(draws, row, course, live[slot].rng, noise)  # type: ignore[union-attr]
            at = np.array(members)
            tracks = Tracks(
                x[at], y[at], phi[at], clock[at], heading[at], left_res[at], right_res[at]
            )
            drives = drive_courses(course, tracks, draws, profile, noise)
            moved = drives.tracks
            x[at], y[at], phi[at], clock[at] = moved.x_m, moved.y_m, moved.phi_rad, moved.t_s
            heading[at], left_res[at], right_res[at] = (
                moved.heading_rad,
                moved.left_residual,
                moved.right_residual,
            )
            parts.append(Resampled.of(drives.x_m, drives.y_m, points))
            order.extend(members)
        rows = np.array(order)
        actions = [live[slot].last_action for slot in order]  # type: ignore[union-attr]
        measured = localizer.measure_resampled(Resampled.concatenate(parts))
        estimates = localizer.advance_batch(beliefs[rows], actions, measured)
        beliefs[rows] = estimates.log_belief
        state_i, p_state, crossroad_i, p_crossroad = localizer.best_batch(estimates.log_belief)
        finished_before = done
        for slot, si, ps, ci, pc in zip(
            order,
            state_i.tolist(),
            p_state.tolist(),
            crossroad_i.tolist(),
            p_crossroad.tolist(),
            strict=True,
        ):
            trial = live[slot]
            assert trial is not None
            belief = Belief(names[si], ps, crossroads[ci], pc)
            trial.state, decision = decide(trial.state, legs, belief, the_map, replan, config)
            trial.believed.append(belief.path)
            trial.true_paths.append(trial.driving)
            if decision.leg_ends:
                trial.reached.extend(_reached(legs, decision.leg_ends, trial.driving, the_map))
            if decision.outcome is not None:
                state = trial.state
                pose = Pose(float(x[slot]), float(y[slot]), float(phi[slot]))
                results[trial.index] = RunResult(
                    outcome=decision.outcome,
                    crossroads=state.crossroads,
                    replans=state.replans,
                    localize_steps=state.localize_steps,
                    true_paths=tuple(trial.true_paths),
                    believed_paths=tuple(trial.believed),
                    legs_reached=tuple(trial.reached),
                    drift_m=odometry_drift_m(the_map, trial.start, trial.driving, pose),
                )
                done += 1
                admit(slot)
                continue
            action = decision.action
            assert action is not None
            if dry.perfect_turns:
                chosen = turns.perfect(trial.driving, action)
            else:
                chosen = turns.draw(trial.driving, action, trial.rng)
            trial.driving = chosen.depart_on.name
            trial.last_action = action
        if progress and done > finished_before:
            progress(done, total)

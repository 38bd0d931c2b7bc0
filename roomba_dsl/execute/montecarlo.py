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

:func:`run_trials` can also run the trials over worker processes (forked, so the
prepared DryRun is inherited, not pickled), each a rolling pool taking the next trial
from one shared count; results are merged in seed order, so they do not depend on how
many workers ran them.

A first Ctrl-C starts no more trials and lets those in flight finish, so the trials
done are seeds in an unbroken run (as the summary reports them, and an unbiased
sample); a second stops at once, keeping the trials finished before the first
unfinished one.
"""

from __future__ import annotations

import math
import multiprocessing
import multiprocessing.queues
import os
import queue
import signal
import threading
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from roomba_dsl.execute.executor import RunResult, legs_reached
from roomba_dsl.execute.pilot import Belief, PilotState, decide, initial_state
from roomba_dsl.localize.odometry import Pose
from roomba_dsl.localize.shape import Resampled
from roomba_dsl.map.model import Action
from roomba_dsl.sim.noise import NoiseDraws, Tracks, course_for, draw_noise, drive_courses
from roomba_dsl.sim.topological import TurnModel, odometry_drift_m

if TYPE_CHECKING:
    from multiprocessing.sharedctypes import Synchronized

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


class _CtrlC:
    """Ctrl-C during a run, in two steps: the first asks the run to start no more trials
    and finish those in flight (so the trials done are an unbroken run of seeds: an
    unbiased sample, not the short trials that happened to end first); a second stops
    at once (KeyboardInterrupt). Only in the main thread, and only over Python's default
    handler; elsewhere a Ctrl-C is the caller's as before."""

    def __init__(self) -> None:
        self.requested = False
        self._previous: Callable[..., object] | int | None = None

    def __enter__(self) -> _CtrlC:
        if (
            threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is signal.default_int_handler
        ):
            self._previous = signal.signal(signal.SIGINT, self._first)
        return self

    def _first(self, signum: int, frame: object) -> None:
        self.requested = True
        signal.signal(signal.SIGINT, signal.default_int_handler)  # the next one interrupts

    def ask(self, progress: Callable[[int, int], None] | None, done: int, total: int) -> None:
        """Call ``progress``; a KeyboardInterrupt from it counts as the first Ctrl-C."""
        if progress is None:
            return
        try:
            progress(done, total)
        except KeyboardInterrupt:
            self.requested = True

    def __exit__(self, *exc: object) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, signal.default_int_handler)
            self._previous = None


def run_trials(
    dry: DryRun,
    seeds: Sequence[int],
    *,
    workers: int = 1,
    slots: int = DEFAULT_SLOTS,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[list[RunResult], bool]:
    """:func:`run_lockstep` in this process (``workers`` 1), or over ``workers`` forked
    processes, each a rolling pool of its own fed from one shared count of the trials
    started (so none waits while another has work, and the run ends with one tail).

    The results are the same either way (each trial depends only on its seed), in seed
    order; ``progress`` is called as trials finish. Ctrl-C as :func:`run_lockstep`
    (the workers ignore it: this process tells them to stop, or stops them). A worker
    that dies leaves its trials to this process.
    """
    seeds = list(seeds)
    if workers <= 1 or len(seeds) < 2 or "fork" not in multiprocessing.get_all_start_methods():
        return run_lockstep(dry, seeds, slots=slots, progress=progress)
    context = multiprocessing.get_context("fork")
    started = context.Value("q", 0)  # trials handed out so far; its lock hands them out
    halt = context.Value("b", 0)  # 1: hand out no more
    finished: multiprocessing.queues.Queue[list[tuple[int, RunResult]] | BaseException] = (
        context.Queue()
    )
    slots = max(1, min(slots, math.ceil(len(seeds) / workers)))
    processes = [
        context.Process(
            target=_work, args=(dry, seeds, started, halt, finished, slots), daemon=True
        )
        for _ in range(workers)
    ]
    results: list[RunResult | None] = [None] * len(seeds)
    done = 0
    with _CtrlC() as ctrl_c:
        try:
            for process in processes:
                process.start()
            gone = False
            while done < len(seeds):
                if ctrl_c.requested and not halt.value:
                    with halt.get_lock():
                        halt.value = 1
                if halt.value and done >= started.value:
                    break  # every trial started has finished
                try:
                    item = finished.get(timeout=0.1)
                except queue.Empty:
                    if gone:
                        break  # every worker left, and what they sent is read
                    gone = all(process.exitcode is not None for process in processes)
                    continue
                if isinstance(item, BaseException):
                    raise item
                for index, result in item:
                    results[index] = result
                done += len(item)
                ctrl_c.ask(progress, done, len(seeds))
        except KeyboardInterrupt:
            return _finished_prefix(results), False
        finally:
            for process in processes:
                if process.is_alive():
                    process.terminate()
                process.join()
        missing = [i for i, result in enumerate(results) if result is None]
        if halt.value:
            return _finished_prefix(results), False
    if missing:  # a worker died (killed, out of memory): run its trials here
        rest, complete = run_lockstep(dry, [seeds[i] for i in missing], slots=slots)
        for i, result in zip(missing, rest, strict=False):
            results[i] = result
        if not complete:
            return _finished_prefix(results), False
    return _finished_prefix(results), True


def _work(
    dry: DryRun,
    seeds: list[int],
    started: Synchronized[int],
    halt: Synchronized[int],
    finished: multiprocessing.queues.Queue[list[tuple[int, RunResult]] | BaseException],
    slots: int,
) -> None:
    """A worker process: trials from the shared count until none are left (or the
    parent says halt)."""
    # Ctrl-C is the parent's to handle: it tells the workers to halt, or stops them.
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def take() -> int | None:
        with started.get_lock():
            index = started.value
            if index >= len(seeds) or halt.value:
                return None
            started.value = index + 1
        return index

    try:
        _run(dry, seeds, take, finished.put, slots)
    except BaseException as exc:  # handed to the parent, which raises it
        finished.put(exc)


def _finished_prefix(results: Sequence[RunResult | None]) -> list[RunResult]:
    """The results up to the first trial without one."""
    out: list[RunResult] = []
    for result in results:
        if result is None:
            break
        out.append(result)
    return out


def run_lockstep(
    dry: DryRun,
    seeds: Sequence[int],
    *,
    slots: int = DEFAULT_SLOTS,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[list[RunResult], bool]:
    """Run one trial of ``dry`` per seed, in lock step, in this process.

    Args:
        seeds: one per trial; trial ``i`` is ``dry.trial(seeds[i])``.
        slots: trials in flight at once.
        progress: called with (trials finished, trials) after each step that
            finished some; a KeyboardInterrupt from it counts as a Ctrl-C.
    Returns:
        The results in seed order, and whether all ran. A first Ctrl-C starts no more
        trials and finishes those in flight (a few dozen crossroads at most), so the
        results are every trial started; a second stops at once, with the trials
        finished before the first unfinished one.
    """
    total = len(seeds)
    results: list[RunResult | None] = [None] * total
    pending = iter(range(total))
    done = 0
    with _CtrlC() as ctrl_c:

        def take() -> int | None:
            return None if ctrl_c.requested else next(pending, None)

        def record(batch: list[tuple[int, RunResult]]) -> None:
            nonlocal done
            for index, result in batch:
                results[index] = result
            done += len(batch)
            ctrl_c.ask(progress, done, total)

        try:
            _run(dry, seeds, take, record, max(1, min(slots, total)))
        except KeyboardInterrupt:
            return _finished_prefix(results), False
        return _finished_prefix(results), not ctrl_c.requested and done == total


def _run(
    dry: DryRun,
    seeds: Sequence[int],
    take: Callable[[], int | None],
    emit: Callable[[list[tuple[int, RunResult]]], None],
    slots: int,
) -> None:
    """The lock-step loop: trials ``take()`` hands out (indices into ``seeds``, None
    when there are no more) run in ``slots``; each step's finished trials go to
    ``emit`` as ``(index, result)``."""
    the_map, legs, localizer, config = dry.the_map, dry.legs, dry.localizer, dry.config
    profile, noise, replan = dry.profile, dry.noise, dry.replan
    turns = dry.turns or TurnModel(the_map)
    names, crossroads = localizer.names, localizer.crossroads
    paths = the_map.directed_paths
    points = localizer.bank.points
    first_belief = localizer.initial(dry.plan.start)
    pilot_start = initial_state(legs, config, start_known=dry.plan.start is not None)

    live: list[_Trial | None] = [None] * slots
    beliefs = np.empty((slots, localizer.size))
    # The odometry track of each slot (see noise.Track): pose, clock, heading, residuals.
    x, y, phi, clock = (np.zeros(slots) for _ in range(4))
    heading = np.full(slots, np.nan)
    left_res, right_res = np.zeros(slots), np.zeros(slots)

    def admit(slot: int) -> None:
        index = take()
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
        running: dict[int, _Trial] = {}
        for slot, trial in enumerate(live):
            if trial is not None:
                groups.setdefault(trial.driving, []).append(slot)
                running[slot] = trial
        if not groups:
            return
        order: list[int] = []
        parts: list[Resampled] = []
        for path, members in groups.items():
            course = course_for(paths[path].geometry, profile, noise)
            draws = NoiseDraws.empty(course, len(members))
            for row, slot in enumerate(members):
                draw_noise(draws, row, course, running[slot].rng, noise)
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
        actions = [running[slot].last_action for slot in order]
        measured = localizer.measure_resampled(Resampled.concatenate(parts))
        estimates = localizer.advance_batch(beliefs[rows], actions, measured)
        beliefs[rows] = estimates.log_belief
        state_i, p_state, crossroad_i, p_crossroad = localizer.best_batch(estimates.log_belief)
        ended: list[tuple[int, RunResult]] = []
        for slot, si, ps, ci, pc in zip(
            order,
            state_i.tolist(),
            p_state.tolist(),
            crossroad_i.tolist(),
            p_crossroad.tolist(),
            strict=True,
        ):
            trial = running[slot]
            belief = Belief(names[si], ps, crossroads[ci], pc)
            trial.state, decision = decide(trial.state, legs, belief, the_map, replan, config)
            trial.believed.append(belief.path)
            trial.true_paths.append(trial.driving)
            if decision.leg_ends:
                trial.reached.extend(legs_reached(legs, decision.leg_ends, trial.driving, the_map))
            if decision.outcome is not None:
                state = trial.state
                pose = Pose(float(x[slot]), float(y[slot]), float(phi[slot]))
                result = RunResult(
                    outcome=decision.outcome,
                    crossroads=state.crossroads,
                    replans=state.replans,
                    localize_steps=state.localize_steps,
                    true_paths=tuple(trial.true_paths),
                    believed_paths=tuple(trial.believed),
                    legs_reached=tuple(trial.reached),
                    drift_m=odometry_drift_m(the_map, trial.start, trial.driving, pose),
                )
                ended.append((trial.index, result))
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
        if ended:
            emit(ended)

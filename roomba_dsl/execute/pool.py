"""Who runs the lock-step trials: this process, or worker processes; and Ctrl-C.

:func:`run_lockstep` runs the trials in this process
(:func:`roomba_dsl.execute.montecarlo.run_slots`); :func:`run_trials` can also run them
over worker processes (forked, so the prepared Simulation is inherited, not pickled),
each a rolling pool taking the next trial from one shared count; results are merged in
seed order, so they do not depend on how many workers ran them.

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

from roomba_dsl.execute.montecarlo import DEFAULT_SLOTS, run_slots
from roomba_dsl.execute.result import RunResult
from roomba_dsl.execute.simulation import Simulation

if TYPE_CHECKING:
    from multiprocessing.sharedctypes import Synchronized

MAX_AUTO_WORKERS = 2
"""Worker processes when the caller leaves it to :func:`auto_workers`: the issue's
target machine has two cores, and a Monte Carlo run should leave a bigger one usable."""
MIN_CROSSROADS_PER_WORKER = 12_000
"""Planned crossroads (trials x the plan's crossroads) below which a worker costs more
(the fork, its own caches of courses and turns, the results sent back) than it saves:
1,000 trials of the 12-crossroad Table 3 drive (about a second of work), or 15 of a
10-goal drive across a 100x100 grid (820 planned, over 1,000 driven, a trial)."""


def auto_workers(trials: int, crossroads: int = 12) -> int:
    """How many worker processes :func:`run_trials` should use for ``trials`` trials of
    a plan of ``crossroads`` crossroads: one (in-process) unless every worker gets at
    least :data:`MIN_CROSSROADS_PER_WORKER` of them and two trials, the platform can
    fork, and the process may use more than one CPU."""
    if "fork" not in multiprocessing.get_all_start_methods():
        return 1
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not on every platform
        cpus = os.cpu_count() or 1
    by_work = trials * max(1, crossroads) // MIN_CROSSROADS_PER_WORKER
    return max(1, min(MAX_AUTO_WORKERS, cpus, by_work, trials // 2))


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
    sim: Simulation,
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
        return run_lockstep(sim, seeds, slots=slots, progress=progress)
    context = multiprocessing.get_context("fork")
    started = context.Value("q", 0)  # trials handed out so far; its lock hands them out
    halt = context.Value("b", 0)  # 1: hand out no more
    finished: multiprocessing.queues.Queue[list[tuple[int, RunResult]] | BaseException] = (
        context.Queue()
    )
    slots = max(1, min(slots, math.ceil(len(seeds) / workers)))
    processes = [
        context.Process(
            target=_work, args=(sim, seeds, started, halt, finished, slots), daemon=True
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
            return finished_prefix(results), False
        finally:
            for process in processes:
                if process.is_alive():
                    process.terminate()
                process.join()
        missing = [i for i, result in enumerate(results) if result is None]
        if halt.value:
            return finished_prefix(results), False
    if missing:  # a worker died (killed, out of memory): run its trials here
        rest, complete = run_lockstep(sim, [seeds[i] for i in missing], slots=slots)
        for i, result in zip(missing, rest, strict=False):
            results[i] = result
        if not complete:
            return finished_prefix(results), False
    return finished_prefix(results), True


def _work(
    sim: Simulation,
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
        run_slots(sim, seeds, take, finished.put, slots)
    except BaseException as exc:  # handed to the parent, which raises it
        finished.put(exc)


def finished_prefix(results: Sequence[RunResult | None]) -> list[RunResult]:
    """The results up to the first trial without one: how trials finished out of
    order (by workers, or by a cluster's blocks) merge into an unbroken run of seeds."""
    out: list[RunResult] = []
    for result in results:
        if result is None:
            break
        out.append(result)
    return out


def run_lockstep(
    sim: Simulation,
    seeds: Sequence[int],
    *,
    slots: int = DEFAULT_SLOTS,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[list[RunResult], bool]:
    """Run one trial of ``sim`` per seed, in lock step, in this process.

    Args:
        seeds: one per trial; trial ``i`` is the single trial of ``seeds[i]``.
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
            run_slots(sim, seeds, take, record, max(1, min(slots, total)))
        except KeyboardInterrupt:
            return finished_prefix(results), False
        return finished_prefix(results), not ctrl_c.requested and done == total

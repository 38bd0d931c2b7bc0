"""A sweep over a Dask distributed cluster (`dry-run MISSION... --cluster ADDRESS`): the
only module that imports distributed (the optional ``[cluster]`` extra).

Each mission's prepared :class:`Simulation` goes to every worker once (scattered); its
seeds go out in blocks, one task each, and a task is
:func:`roomba_dsl.execute.pool.run_lockstep` on the block: the lock step a local run
takes. A trial depends only on its seed, so the blocks, merged in seed order by
:func:`roomba_dsl.execute.pool.finished_prefix`, are what a local run of the same seeds
gives, whichever worker ran which block. The scheduler places the blocks and reruns
those of a worker it lost; nothing here schedules.

Ctrl-C cancels the blocks not yet finished; each mission keeps the unbroken run of
seeds its finished blocks make (earlier blocks have priority, so that run is long).
"""

from __future__ import annotations

import importlib.metadata
from collections.abc import Sequence
from concurrent.futures import CancelledError

from distributed import Client, Future, as_completed

from roomba_dsl.errors import ClusterError, RoombaDslError
from roomba_dsl.execute.pool import finished_prefix, run_lockstep
from roomba_dsl.execute.result import RunResult
from roomba_dsl.execute.simulation import Simulation
from roomba_dsl.execute.stats import summarize
from roomba_dsl.execute.sweep import MissionSummary, Progress

BLOCK_TRIALS = 1000
"""Trials per task: enough that the lock step batches well and a task's overhead (about
a millisecond, against a second of work) vanishes; few enough that 10,000 trials make
ten tasks to spread over the workers, and the progress bar moves."""


def installed_version() -> str:
    """roomba-dsl's version where this runs (run on the workers: it is also the check
    that they can import roomba_dsl at all)."""
    return importlib.metadata.version("roomba-dsl")


def blocks(seeds: range, size: int) -> list[range]:
    """``seeds`` cut into consecutive blocks of ``size`` (the last may be shorter)."""
    return [seeds[i : i + size] for i in range(0, len(seeds), size)]


def sweep_on_cluster(
    address: str,
    missions: Sequence[tuple[str, Simulation]],
    count: int,
    seed: int,
    progress: Progress | None = None,
    *,
    connect_timeout_s: float,
    block_trials: int = BLOCK_TRIALS,
) -> list[MissionSummary]:
    """:func:`roomba_dsl.execute.sweep.sweep_here` on the cluster whose scheduler is at
    ``address``: ``count`` trials from ``seed`` of each ``(name, simulation)``, all
    missions' blocks at once.

    Returns:
        A summary per mission with at least one trial done, in order; each is the
        summary a local run of its seeds gives.
    Raises:
        ClusterError: the address is not one, the scheduler cannot be reached or has
            no worker within ``connect_timeout_s``, a worker has another roomba-dsl (or
            none), or a block failed.
        KeyboardInterrupt: Ctrl-C before any trial finished.
    """
    client = _connect(address, connect_timeout_s)
    try:
        _check_workers(client, address, connect_timeout_s)
        return _sweep(client, missions, range(seed, seed + count), progress, block_trials)
    finally:
        client.close(timeout=connect_timeout_s)


def _connect(address: str, timeout_s: float) -> Client:
    try:
        return Client(address, timeout=timeout_s, set_as_default=False)
    except ValueError as exc:  # distributed's word for an address it cannot parse
        raise ClusterError(
            f"--cluster {address}: not a scheduler address ({exc})",
            hint="e.g. --cluster tcp://scheduler-host:8786",
        ) from None
    except OSError as exc:  # refused, unknown host, or no answer in time
        raise ClusterError(
            f"cannot reach the Dask scheduler at {address} within {timeout_s:g} s ({exc})",
            hint="start `dask scheduler` on that machine, and check the host and the "
            "port (8786 unless it was given another)",
        ) from None


def _check_workers(client: Client, address: str, timeout_s: float) -> None:
    """Raise ClusterError unless a worker is there and every worker has this roomba-dsl."""
    try:
        client.wait_for_workers(1, timeout=timeout_s)
    except (TimeoutError, OSError):
        raise ClusterError(
            f"the Dask scheduler at {address} has no workers (waited {timeout_s:g} s)",
            hint=f"start `dask worker {address}` on the machines that should run the trials",
        ) from None
    mine = installed_version()
    try:
        theirs: dict[str, str] = client.run(installed_version)
    except Exception as exc:  # the workers cannot even unpickle a roomba_dsl function
        raise ClusterError(
            f"the workers at {address} cannot run roomba-dsl ({type(exc).__name__}: {exc})",
            hint=f"install roomba-dsl {mine} on every worker, in the environment "
            "`dask worker` runs in",
        ) from None
    others = sorted(
        f"{worker} has {version}" for worker, version in theirs.items() if version != mine
    )
    if others:
        raise ClusterError(
            f"the workers must run roomba-dsl {mine}, as here: " + "; ".join(others),
            hint=f"install roomba-dsl {mine} on those workers and restart them",
        )


def _sweep(
    client: Client,
    missions: Sequence[tuple[str, Simulation]],
    seeds: range,
    progress: Progress | None,
    block_trials: int,
) -> list[MissionSummary]:
    results: list[list[RunResult | None]] = [[None] * len(seeds) for _ in missions]
    where: dict[Future[tuple[list[RunResult], bool]], tuple[int, int]] = {}
    for k, (_, simulation) in enumerate(missions):
        shared = client.scatter(simulation, broadcast=True, hash=False)
        for part in blocks(seeds, block_trials):
            # Earlier blocks first, so that an interrupted sweep keeps long runs of seeds.
            priority = -len(where)
            future = client.submit(run_lockstep, shared, part, priority=priority, pure=False)
            where[future] = (k, part.start - seeds.start)
    done, total = 0, len(seeds) * len(missions)
    try:
        for future in as_completed(where, loop=client.loop):
            k, offset = where[future]
            block = _block(future)
            results[k][offset : offset + len(block)] = block
            done += len(block)
            if progress is not None:
                progress(done, total)
    except KeyboardInterrupt:
        client.cancel(list(where))
    summaries = [
        MissionSummary(name, summarize(finished), len(finished) == len(seeds))
        for (name, _), trials in zip(missions, results, strict=True)
        if (finished := finished_prefix(trials))
    ]
    if not summaries:
        raise KeyboardInterrupt
    return summaries


def _block(future: Future[tuple[list[RunResult], bool]]) -> list[RunResult]:
    """A block's results (all of them: a worker thread takes no Ctrl-C)."""
    try:
        block, _complete = future.result()
    except RoombaDslError:
        raise
    except CancelledError as exc:  # how distributed says it lost the scheduler
        raise ClusterError(
            f"the cluster dropped the trials ({exc})",
            hint="check that the scheduler is still running, then run the command again",
        ) from exc
    except Exception as exc:  # raised on a worker, or the cluster lost the task
        raise ClusterError(
            f"a block of trials failed on the cluster ({type(exc).__name__}: {exc})",
            hint="the workers need the same roomba-dsl and numpy as here; "
            "`dask worker` logs say more",
        ) from exc
    return block

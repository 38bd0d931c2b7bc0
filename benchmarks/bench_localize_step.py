"""One Bayes filter step (predict + shape matching + correct), localized and flat, by map size.

Targets (issue 14): on the generated 100x100 grid (39,608 directed paths) a step <= 0.1 ms
once localized and <= 20 ms when the belief is flat; issue 4: < 0.2 ms on maps/paper.yaml.
Map generation, load and `Localizer.build` are not timed (once per map). A step is one
call on a realistic segment (noisy odometry of a real path), timed two ways:

- `update`: the dense step (every directed path), as before issue 14;
- `step`: over the belief's support, dense where that would not be close enough
  (roomba_dsl/localize/sparse.py); the line says whether the timed step ran sparse and
  the size of the support it left;

each from two beliefs:

- localized: after driving a few paths from a known start with the actions that lead
  along them (the top path holds p >= 0.9), then the next segment;
- flat: the uniform belief (start unknown), a commanded action, then a segment.

`step + read` adds what the executor reads each crossroad (the top 3 paths, the top 2
crossroads). `--unshared` times the 100x100 grid again with no shape sharing (every
directed path its own reference, as on a map whose every path was recorded: the dense
step's worst case, as it matches every shape). Each grid runs in its own process, so the
peak RSS printed is that grid's (map, filter and steps). Prints the median and the range
(min-max) of several repeats of many steps, and the command:

`--lockstep TRIALS ...` also times `Localizer.step_batch` and `best_sparse` as the
lock-step Monte Carlo calls them, once per crossroad for every trial in flight: 20 calls
recorded from a dry-run of a 10-goal `go` mission from a known start (bench_scaling.py's)
with TRIALS trials at once, replayed; figures per call.

    .venv/bin/python benchmarks/bench_localize_step.py [--grids 10 30 100 200] [--repeats 7]
        [--lockstep 256 2048]

Issue 14, 100x100 grid, CPU ms (medians of 7 repeats), main 9f54009 and after the
filterstep branch, run back to back on the project's 2-core machine with others'
work (load average 6.7 and 9.7: both inflated; main gave 0.174 ms localized on a quiet
machine), `--grids 100 --repeats 7 --lockstep 256 2048`:

| figure | main | after |
|---|---|---|
| step localized (sparse) | 0.203 | 0.168 |
| step + read localized | 0.373 | 0.329 |
| step flat (dense) | 1.642 | 1.720 (the same code: load) |
| lock step 256 trials: step_batch + best_sparse | 8.43 | 5.65 |
| lock step 2048 trials: step_batch + best_sparse | 86.5 | 47.9 |
| lock step 2048 trials: best_sparse alone | 0.436 | 0.413 |

The localized step is still above the 0.1 ms target (about 0.14 ms on a quiet machine,
scaling main's 0.174 by the ratio): what is left is some 200 numpy calls on arrays of a
few to a few hundred numbers, each about half a microsecond.

Round 2: on the paper map round 1 had made the dense step slower (quiet: `update
localized` 0.102 -> 0.135 ms). The cause was shape._residual_sums, which had begun to
allocate its three work arrays itself (np.broadcast_shapes and three np.empty, some 8 us
on a paper-sized step) when pair_costs' blocks had them to lend; without work arrays it
lets its first products allocate again, and resampled_costs lends one set across its
shapes. CPU us a call, median (range) of 3 runs of 5,000 calls, run interleaved
(9f54009, round 1 164af7c, after; load 2.6): `update localized` 94.4 (92.5-96.1), 106.3
(98.3-110.3), 96.2 (94.8-100.7); `step flat` 130.2 (129.6-132.9), 135.1 (134.6-143.9),
131.5 (130.7-137.6). The paper-table3 lock step's filter (step_batch + best_sparse, 25
recorded calls of 145 trials): 8.1 -> 7.8 us a trial (medians of two runs each, ranges
7.9-8.6 and 7.7-9.0). On the 100x100 grid the sparse figures are unchanged (its sparse
step measures with pair_costs, which lends its arrays as before) and a dense step saves
the same few us of its 1.5 ms.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import resource
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import fields, replace
from typing import Any

import numpy as np

from roomba_dsl.execute.dryrun import DryRun
from roomba_dsl.execute.pool import run_lockstep
from roomba_dsl.localize.bayes import Localizer, SparseEstimate, SparseEstimates
from roomba_dsl.localize.profile import load_profile
from roomba_dsl.localize.shape import ReferenceBank, Resampled, canonical_shape, resample
from roomba_dsl.localize.sparse import SparseBeliefs
from roomba_dsl.map.generate import generate_grid
from roomba_dsl.map.load import load_map, map_from_document
from roomba_dsl.map.model import Action, Map, Turn
from roomba_dsl.mission.compile import compile_mission
from roomba_dsl.sim.synthetic import actions_for_route, drive_route

LOCALIZED_P = 0.9


def time_calls(
    call: Callable[[], object], repeats: int, budget_s: float
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Seconds per call, wall and process CPU time, one figure per repeat of a batch
    sized to ``budget_s`` (on a busy machine the wall time is the CPU time plus waiting)."""
    call()
    started = time.perf_counter()
    call()
    once = time.perf_counter() - started
    batch = max(3, int(budget_s / max(once, 1e-6)))
    wall, cpu = [], []
    for _ in range(repeats):
        started, used = time.perf_counter(), time.process_time()
        for _ in range(batch):
            call()
        wall.append((time.perf_counter() - started) / batch)
        cpu.append((time.process_time() - used) / batch)
    return tuple(wall), tuple(cpu)


def straight_route(map_: Map, length: int) -> tuple[str, ...]:
    """A route of ``length`` directed paths, each leaving where the last arrived, straight
    on where it can (the middle of a grid: a long row)."""
    names = list(map_.directed_paths)
    route = [names[len(names) // 2]]
    for _ in range(length - 1):
        here = map_.directed_paths[route[-1]]
        onward = [dp.name for dp in map_.departing(here.destination)]
        # Straight on first, then any turn but back (a sort key: False before True).
        route.append(
            min(
                onward,
                key=lambda n: (
                    map_.turn(route[-1], n) is not Turn.STRAIGHT,
                    map_.turn(route[-1], n) is Turn.BACK,
                ),
            )
        )
    return tuple(route)


def scenarios(loc: Localizer, map_: Map) -> dict[str, Callable[[], object]]:
    """The calls to time: localized and flat, dense and sparse-first."""
    profile = load_profile()
    route = straight_route(map_, 12)
    actions = actions_for_route(map_, route)
    trip, _ = drive_route(map_, route, actions, np.random.default_rng(0), profile)
    belief = loc.initial(route[0])
    sparse = loc.initial_sparse(route[0])
    for k, segment in enumerate(trip.segments[:-1]):
        belief = loc.update(belief, segment.action, segment.samples).log_belief
        sparse = loc.step(sparse, segment.action, segment.samples).belief
        name, p = loc.top(belief, 1)[0]
        if k >= 2 and name == route[k] and p >= LOCALIZED_P and loc.top(sparse, 1)[0][0] == name:
            break
    else:
        raise SystemExit(f"not localized along {' '.join(route)}")
    following = trip.segments[k + 1]
    action, samples = following.action, following.samples
    uniform, flat = loc.uniform(), loc.initial_sparse()

    def read(estimate: SparseEstimate) -> object:
        return loc.top(estimate.belief, 3), loc.top_crossroads(estimate.belief, 2)

    return {
        "update localized": lambda: loc.update(belief, action, samples),
        "update flat": lambda: loc.update(uniform, action, samples),
        "step localized": lambda: loc.step(sparse, action, samples),
        "step flat": lambda: loc.step(flat, action, samples),
        "step + read localized": lambda: read(loc.step(sparse, action, samples)),
    }


def _kind(call: Callable[[], object]) -> str:
    """Whether a timed `step` ran sparse, and the size of the support it left."""
    estimate = call()
    assert isinstance(estimate, SparseEstimate)
    left = estimate.belief.states.shape[0]
    return f"{'dense' if estimate.dense else 'sparse'}, leaves {left} states"


def unshared(loc: Localizer, map_: Map) -> Localizer:
    """The same filter with one bank entry per directed path (no shape sharing)."""
    names = loc.names
    canon = np.stack(
        [canonical_shape(resample(map_.directed_paths[n].geometry, loc.bank.points)) for n in names]
    )
    # A tiny per-path perturbation keeps identical shapes apart, as recorded paths are.
    canon += np.random.default_rng(1).normal(0.0, 1e-5, canon.shape)
    return replace(loc, bank=ReferenceBank.from_shapes(names, canon, loc.bank.lengths_m))


LOCKSTEP_SKIP = 10
"""Lock-step calls run before the recorded ones (the trials' first crossroads)."""
LOCKSTEP_CALLS = 20
"""Lock-step calls recorded and timed (each is one crossroad of every trial in flight)."""


def go_mission(the_map: Map, goals: int, seed: int, *, known: bool = True) -> str:
    """A mission of ``goals`` seeded random `go to` crossroads, from a path arriving at
    the first crossroad (``known``) or from nowhere known."""
    rng = random.Random(seed)
    crossroads = sorted(the_map.crossroads)
    start = the_map.arriving(crossroads[0])[0].name
    head = f"start on {start}\n" if known else "start unknown\n"
    return head + "".join(f"go to {rng.choice(crossroads)}\n" for _ in range(goals))


class _Enough(Exception):
    """Raised by the recording filter once it has the calls it needs."""


Call = tuple[SparseBeliefs, Sequence[Action | None], Resampled, dict[str, Any]]


def lockstep_calls(loc: Localizer, map_: Map, trials: int) -> list[Call]:
    """What the lock-step Monte Carlo hands :meth:`Localizer.step_batch` at
    :data:`LOCKSTEP_CALLS` crossroads, ``trials`` trials in flight: a 10-goal `go`
    mission from a known start (the dry-run figure's, bench_scaling.py), recorded from a
    run of it after its first :data:`LOCKSTEP_SKIP` crossroads."""
    text = go_mission(map_, 10, 0)
    recorded: list[Call] = []

    class Recording(Localizer):
        def step_batch(  # type: ignore[override]
            self,
            beliefs: SparseBeliefs,
            actions: Sequence[Action | None],
            segments: Resampled,
            edge_log_factor: None = None,
            **kw: Any,
        ) -> SparseEstimates:
            recorded.append((beliefs, actions, segments, kw))
            if len(recorded) == LOCKSTEP_SKIP + LOCKSTEP_CALLS:
                raise _Enough
            return super().step_batch(beliefs, actions, segments, edge_log_factor, **kw)

    dry = DryRun.prepare(compile_mission(text, map_), map_, load_profile())
    recording = Recording(**{f.name: getattr(loc, f.name) for f in fields(loc)})
    with contextlib.suppress(_Enough):  # the run stops at the last call recorded
        run_lockstep(replace(dry, localizer=recording), range(trials), slots=trials)
    return recorded[LOCKSTEP_SKIP:]


def lockstep_scenarios(
    loc: Localizer, map_: Map, trials: int
) -> tuple[dict[str, Callable[[], object]], str]:
    """The recorded lock-step calls replayed (one call: all of them in turn): the
    filter's step with what the Monte Carlo reads of it (:meth:`Localizer.best_sparse`),
    and the reading alone; and a line on what they hold."""
    calls = lockstep_calls(loc, map_, trials)
    stepped = [loc.step_batch(b, a, s, **kw) for b, a, s, kw in calls]

    def step_and_read() -> None:
        for beliefs, actions, segments, kw in calls:
            loc.best_sparse(loc.step_batch(beliefs, actions, segments, **kw).beliefs)

    def read() -> None:
        for estimates in stepped:
            loc.best_sparse(estimates.beliefs)

    rows = sum(b.count for b, _, _, _ in calls)
    sparse = sum(int(np.count_nonzero(~e.dense)) for e in stepped)
    support = sum(int(e.beliefs.states.shape[0]) for e in stepped) / rows
    about = (
        f"{len(calls)} calls of {rows / len(calls):.0f} trials, {sparse / rows:.1%} of the rows "
        f"sparse, {support:.1f} states a row after"
    )
    return {"step_batch + best_sparse": step_and_read, "best_sparse": read}, about


def one(
    size: int, repeats: int, no_sharing: bool = False, lockstep: Sequence[int] = ()
) -> dict[str, object]:
    """Time one map in this process: ``size`` 0 is maps/paper.yaml, else an NxN grid;
    with ``lockstep``, the recorded lock-step calls of that many trials each too."""
    profile = load_profile()
    started = time.perf_counter()
    map_ = (
        load_map("maps/paper.yaml")
        if size == 0
        else map_from_document(generate_grid(size, size, seed=0))
    )
    loaded = time.perf_counter() - started
    started = time.perf_counter()
    loc = Localizer.build(map_, profile)
    if no_sharing:
        loc = unshared(loc, map_)
    built = time.perf_counter() - started
    out: dict[str, object] = {
        "size": size,
        "states": loc.size,
        "shapes": int(loc.bank.shapes.shape[0]),
        "load_s": loaded,
        "build_s": built,
    }
    for label, call in scenarios(loc, map_).items():
        out[label], out[label + " cpu"] = time_calls(call, repeats, 1.0 if "flat" in label else 0.3)
        if label in ("step localized", "step flat"):
            out[label + " kind"] = _kind(call)
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    for trials in lockstep if size else ():
        calls, about = lockstep_scenarios(loc, map_, trials)
        out[f"lock step {trials}"] = about
        for label, call in calls.items():
            wall, cpu = time_calls(call, repeats, 1.0)
            key = f"lock step {trials} {label}"  # per call: the replay is LOCKSTEP_CALLS
            out[key] = [t / LOCKSTEP_CALLS for t in wall]
            out[key + " cpu"] = [t / LOCKSTEP_CALLS for t in cpu]
    return out


def _ms(figures: object, cpu: object) -> str:
    values = np.asarray(figures) * 1e3
    used = float(np.median(np.asarray(cpu))) * 1e3
    return f"{np.median(values):8.3f} ms ({values.min():.3f}-{values.max():.3f}), cpu {used:.3f} ms"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grids", type=int, nargs="+", default=[10, 30, 100, 200])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--unshared", action="store_true", help="also 100x100 unshared")
    parser.add_argument(
        "--lockstep",
        type=int,
        nargs="*",
        default=[],
        metavar="TRIALS",
        help="also time step_batch + best_sparse as the lock-step Monte Carlo calls them",
    )
    parser.add_argument("--one", type=int, help=argparse.SUPPRESS)  # one map, JSON out
    args = parser.parse_args(argv)
    if args.one is not None:
        print(json.dumps(one(args.one, args.repeats, args.unshared, args.lockstep)))
        return 0
    runs = [(size, False) for size in [0, *args.grids]] + ([(100, True)] if args.unshared else [])
    for size, no_sharing in runs:
        ran = subprocess.run(
            [sys.executable, __file__, "--one", str(size), "--repeats", str(args.repeats)]
            + (["--unshared"] if no_sharing else [])
            + (
                ["--lockstep", *map(str, args.lockstep)] if args.lockstep and not no_sharing else []
            ),
            capture_output=True,
            text=True,
        )
        if ran.returncode:
            sys.stderr.write(ran.stderr)
            return ran.returncode
        row = json.loads(ran.stdout)
        label = "paper map" if size == 0 else f"{size}x{size} grid"
        label += ", no shape sharing" if no_sharing else ""
        print(
            f"{label}: {row['states']} directed paths, {row['shapes']} distinct shapes, "
            f"peak RSS {row['peak_rss_mb']:.0f} MB "
            f"[not timed: load {row['load_s']:.1f} s, build {row['build_s']:.1f} s]"
        )
        for kind in ("update localized", "update flat", "step localized", "step flat"):
            ran_as = row.get(kind + " kind")
            timing = _ms(row[kind], row[kind + " cpu"])
            print(f"  {kind:22} {timing}" + (f"  ({ran_as})" if ran_as else ""))
        read = "step + read localized"
        print(f"  {read:22} {_ms(row[read], row[read + ' cpu'])}")
        for trials in args.lockstep if size else ():
            print(
                f"  lock step, {trials} trials in flight: {row[f'lock step {trials}']}; per call:"
            )
            for label in ("step_batch + best_sparse", "best_sparse"):
                key = f"lock step {trials} {label}"
                print(f"    {label:24} {_ms(row[key], row[key + ' cpu'])}")
    print(
        "targets: paper < 0.2 ms; 100x100 localized <= 0.1 ms, flat <= 20 ms "
        f"(wall: median, min-max of {args.repeats} repeats; cpu: median; load average "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)"
    )
    grids = " ".join(str(g) for g in args.grids)
    lockstep = " ".join(str(t) for t in args.lockstep)
    print(
        f"command: .venv/bin/python benchmarks/bench_localize_step.py --grids {grids} "
        f"--repeats {args.repeats}"
        + (" --unshared" if args.unshared else "")
        + (f" --lockstep {lockstep}" if lockstep else "")
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

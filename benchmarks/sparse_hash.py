"""Check: a speed change left the sparse filter's numbers bit for bit as they were.

benchmarks/results_hash.py runs the example missions, whose maps (12 to 60 directed
paths) are below ``SparseParams.min_states``: every step there is dense, and the sparse
step, ``Localizer.step_batch`` and ``best_sparse`` go unchecked. This runs them on
generated grids (30x30, with and without tape marks, and 100x100), where the steps are
sparse, and hashes (SHA-256 of the arrays' bytes and of reprs):

- filter walks (``Localizer.step`` following its own beliefs, a kidnap halfway, with
  rotations and, on the marked grid, stripe readings): every belief and estimate;
- lock-step dry-runs (``run_lockstep``): every ``step_batch`` output and what
  ``best_sparse`` reads of it, the results, and single trials of the same mission.

Run it before and after a change and compare (``--save FILE`` / ``--check FILE``):

    .venv/bin/python benchmarks/sparse_hash.py [--save FILE | --check FILE]
"""

from __future__ import annotations

import hashlib
import sys
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
from bench_localize_step import go_mission  # benchmarks/ is on the path: the script's own folder
from results_hash import check_lines

from roomba_dsl.execute.dryrun import DryRun
from roomba_dsl.execute.pool import run_lockstep
from roomba_dsl.localize.bayes import Localizer, SparseEstimates
from roomba_dsl.localize.profile import load_profile
from roomba_dsl.localize.sparse import SparseBelief, SparseBeliefs, SparseParams
from roomba_dsl.map.generate import generate_grid
from roomba_dsl.map.load import map_from_document
from roomba_dsl.map.model import Map
from roomba_dsl.mission.compile import compile_mission
from roomba_dsl.sim.synthetic import drive_route, kidnap_track, random_walk

PROFILE = load_profile()
MARKS = {"X29_0": 2, "X0_0": 4, "X29_15": 2, "X29_29": 1}
"""The marks `validate --propose-marks` gives the 30x30 grid (docs/maps.md)."""


class Digest:
    """A SHA-256 of arrays (dtype and bytes) and of other values (repr)."""

    def __init__(self) -> None:
        self._hash = hashlib.sha256()

    def feed(self, *values: object) -> None:
        for value in values:
            if isinstance(value, np.ndarray):
                self._hash.update(str(value.dtype).encode())
                self._hash.update(np.ascontiguousarray(value).tobytes())
            else:
                self._hash.update(repr(value).encode())

    def beliefs(self, b: SparseBelief | SparseBeliefs) -> None:
        self.feed(b.size, getattr(b, "bounds", None), b.states, b.log_p, b.log_floor)

    def hex(self) -> str:
        return self._hash.hexdigest()[:16]


def _grid(size: int, marks: dict[str, int] | None = None) -> Map:
    document = generate_grid(size, size, seed=0)
    if marks:
        crossroads = {k: dict(v) for k, v in document["crossroads"].items()}
        for name, stripes in marks.items():
            crossroads[name]["mark"] = stripes
        document = {**document, "crossroads": crossroads}
    return map_from_document(document)


def walks(the_map: Map, loc: Localizer, seed: int, runs: int, marks: bool) -> str:
    """Filter walks from a known start (or, one in five, none), a kidnap halfway."""
    digest, rng = Digest(), np.random.default_rng(seed)
    for _ in range(runs):
        first = loc.names[int(rng.integers(loc.size))]
        route, actions = random_walk(the_map, first, 8, rng)
        trip, track = drive_route(the_map, route, actions, rng, PROFILE)
        put_on = loc.names[int(rng.integers(loc.size))]
        after, after_actions = random_walk(the_map, put_on, 8, rng)
        track = kidnap_track(track, the_map, put_on, rng)
        logged = (actions[1], *after_actions[1:])
        trip2, _ = drive_route(the_map, after, logged, rng, PROFILE, track=track)
        belief = loc.initial_sparse(first if rng.random() < 0.8 else None)
        for k, segment in enumerate(trip.segments + trip2.segments):
            rotation = None if k % 3 == 0 else float(rng.normal(0.0, 1.5))
            stripes = int(rng.integers(0, 4)) if marks and rng.random() < 0.7 else None
            step = loc.step(
                belief, segment.action, segment.samples, rotation_rad=rotation, stripes=stripes
            )
            digest.beliefs(step.belief)
            digest.feed(step.log_evidence, step.unmatched, step.reset, step.dense)
            digest.feed(step.entropy_fraction, loc.top(step.belief, 3))
            digest.feed(loc.top_crossroads(step.belief, 2))
            belief = step.belief
    return digest.hex()


def _recording(digest: Digest) -> type[Localizer]:
    class Recording(Localizer):
        """Hashes every step_batch output and what best_sparse reads of it."""

        def step_batch(  # type: ignore[override]
            self, beliefs: SparseBeliefs, actions: Any, segments: Any, *args: Any, **kw: Any
        ) -> SparseEstimates:
            out = super().step_batch(beliefs, actions, segments, *args, **kw)
            digest.beliefs(out.beliefs)
            digest.feed(out.log_evidence, out.unmatched, out.reset, out.dense)
            digest.feed(out.dense_entropy_fraction, *self.best_sparse(out.beliefs))
            return out

    return Recording


def lockstep(the_map: Map, text: str, trials: int, slots: int) -> tuple[str, str, str]:
    """Hashes of the step_batch calls, the lock-step results and two single trials."""
    dry = DryRun.prepare(compile_mission(text, the_map), the_map, PROFILE)
    batches = Digest()
    loc = dry.localizer
    recording = _recording(batches)(**{f: getattr(loc, f) for f in loc.__dataclass_fields__})
    results, complete = run_lockstep(
        replace(dry, localizer=recording), list(range(trials)), slots=slots
    )
    runs, singles = Digest(), Digest()
    runs.feed(results, complete)
    singles.feed([dry.trial(seed, keep_reports=True) for seed in range(2)])
    return batches.hex(), runs.hex(), singles.hex()


def lines() -> list[str]:
    grid30, marked, grid100 = _grid(30), _grid(30, MARKS), _grid(100)
    small = map_from_document(generate_grid(12, 12, seed=1))
    stations = "go to workstation1\ngo to charger\ngo to workstation2\ngo to store\n"
    cases: list[tuple[str, Callable[[], tuple[str, ...] | str]]] = [
        ("walks 30x30", lambda: walks(grid30, Localizer.build(grid30, PROFILE), 1, 25, False)),
        (
            "walks 12x12 (sparse below min_states)",
            lambda: walks(
                small,
                Localizer.build(
                    small, PROFILE, SparseParams(min_states=0, max_support_fraction=0.5)
                ),
                2,
                25,
                False,
            ),
        ),
        (
            "walks 30x30 marked",
            lambda: walks(marked, Localizer.build(marked, PROFILE), 3, 25, True),
        ),
        ("walks 100x100", lambda: walks(grid100, Localizer.build(grid100, PROFILE), 4, 8, False)),
        ("lock step 30x30", lambda: lockstep(grid30, go_mission(grid30, 3, 1), 120, 64)),
        (
            "lock step 30x30 start unknown",
            lambda: lockstep(grid30, go_mission(grid30, 2, 2, known=False), 60, 32),
        ),
        (
            "lock step 30x30 marked",
            lambda: lockstep(marked, f"start on e0_0h2\n{stations}", 120, 64),
        ),
        (
            "lock step 100x100",
            lambda: lockstep(grid100, go_mission(grid100, 2, 0), 64, 64),
        ),
    ]
    out = []
    for label, run in cases:
        found = run()
        if isinstance(found, str):
            out.append(f"{label}: {found}")
        else:
            out.append(f"{label}: step_batch {found[0]} trials {found[1]} singles {found[2]}")
    return out


def main() -> int:
    return check_lines(lines, __doc__.splitlines()[0])


if __name__ == "__main__":
    sys.exit(main())

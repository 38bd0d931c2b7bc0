"""Figure: `calibrate` on two odometry worlds, against the truth it never sees (issue 12).

For each world (``noise``: the project's model, sim/noise.py, the default profile's
source; ``foreign``: sim/foreign_floor.py, written apart and fitted to nothing) and map
(maps/paper.yaml; the paper map with lookalike loops, as benchmarks/bench_worlds.py
builds it; maps/warehouse.yaml; a generated 6x6 grid; maps/marked.yaml, the paper map
with tape marks, where each world also reads marks with its own errors):

1. The floor's true turn reliabilities are not the map's: :data:`TRUE_TABLE` everywhere
   (the map says the paper's Table 1), and on the warehouse one crossroad, A3, whose
   ``left`` really goes left only 45 % of the time.
2. ``--trips`` unlabeled random walks of ``--steps`` segments (uniform random actions,
   real turns drawn from the truth) are driven in the world: the calibration logs.
3. ``calibrate`` (localize/calibrate.py) fits the profile and the table from them,
   starting from the default profile and the map's table.
4. Checks: the largest |fitted - true| / sd over the map's table, and how many of its
   16 figures are within 2 sd (over ``--repeats`` calibrations on other seeds); A3's
   column of its own (and none elsewhere); the fitted sensing values; on a marked map
   the reading rates (miss_p, miscount_p, false_p) fitted from the logs' stripes against
   the world's own (noise: the profile's; foreign: 6 %, 5 %, 1 %), in sds of the fit.
5. Held out (other seeds): the filter (bayes.Localizer, as `localize` runs it, which
   applies no turn evidence yet) with the default profile and map, and with the
   calibrated profile and map; and the calibrated model's own forward pass, which adds
   the turn evidence. Argmax accuracy and mean p(true path) from the second crossroad
   on, uniform start, on the paper's Table 3 drive (paper, lookalike, marked) and on
   random walks with mis-turns drawn from the truth (every map).

Target (issue 12): on the foreign world after calibrate, argmax accuracy >= 0.97 from
the second crossroad on, on the Table 3 drive with lookalike loops.

    .venv/bin/python benchmarks/bench_calibrate.py [--trips 40] [--repeats 2] [--steps 50]
        [--held-out 100] [--worlds noise,foreign]
        [--maps paper,lookalike,warehouse,grid6x6,marked]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from bench_worlds import TABLE3_PATHS, WORLDS, lookalike_map

from roomba_dsl.localize.bayes import ACTIONS, Localizer, run_trip
from roomba_dsl.localize.calibrate import Calibration, TripInput, calibrate, measure_trips
from roomba_dsl.localize.profile import RobotProfile, load_profile
from roomba_dsl.localize.reliabilities import TURNS, Reliabilities
from roomba_dsl.localize.smoother import Smoother
from roomba_dsl.localize.triplog import LogSegment, write_trip_log
from roomba_dsl.map.generate import generate_grid
from roomba_dsl.map.load import load_map, map_from_document
from roomba_dsl.map.model import Map
from roomba_dsl.sim.foreign_floor import ForeignFloor
from roomba_dsl.sim.synthetic import actions_for_route, random_walk
from roomba_dsl.sim.world import OdometryWorld, drive_route

ROOT = Path(__file__).resolve().parent.parent
TRUE_TABLE = np.array(
    [  # rows forward, back, left, right; columns back, left, straight, right
        [0.04, 0.07, 0.83, 0.06],
        [0.82, 0.06, 0.06, 0.06],
        [0.07, 0.80, 0.09, 0.04],
        [0.07, 0.04, 0.09, 0.80],
    ]
)
ODD_CROSSROAD = ("warehouse", "A3", 2, np.array([0.10, 0.45, 0.35, 0.10]))
"""(map, crossroad, action row, true column): one crossroad unlike the rest."""
HELD_OUT_SEED = 10_000


def maps() -> dict[str, Map]:
    return {
        "paper": load_map(str(ROOT / "maps" / "paper.yaml")),
        "lookalike": lookalike_map(),
        "warehouse": load_map(str(ROOT / "maps" / "warehouse.yaml")),
        "grid6x6": map_from_document(generate_grid(6, 6, seed=3), "grid-6x6"),
        "marked": load_map(str(ROOT / "maps" / "marked.yaml")),
    }


def truth_of(name: str, the_map: Map) -> Map:
    """The map with the floor's true reliabilities (what the simulator draws from)."""
    crossroads = tuple(the_map.crossroads)
    at = np.repeat(TRUE_TABLE[None], len(crossroads), axis=0)
    map_name, odd, row, column = ODD_CROSSROAD
    if name == map_name:
        at[crossroads.index(odd), row] = column
    return Reliabilities(TRUE_TABLE, at).on(the_map, crossroads)


def walks(
    world: OdometryWorld,
    the_map: Map,
    truth: Map,
    profile: RobotProfile,
    trips: int,
    steps: int,
    seed: int,
) -> list[tuple[TripInput, tuple[str, ...]]]:
    """Random walks (real turns from ``truth``) driven in ``world``, with their truth."""
    names = tuple(the_map.directed_paths)
    out = []
    for k in range(trips):
        rng = np.random.default_rng(seed + k)
        route, actions = random_walk(truth, names[int(rng.integers(len(names)))], steps, rng)
        trip, _ = drive_route(world, the_map, route, actions, rng, profile)
        out.append((trip_input(f"walk-{seed + k}", trip.segments), route))
    return out


def trip_input(source: str, segments: Sequence[LogSegment]) -> TripInput:
    """A driven trip as calibrate takes it, with the marks read (a marked map's only)."""
    pairs = [(s.action, s.samples) for s in segments]
    stripes = [s.stripes for s in segments]
    return (source, pairs, stripes) if any(k is not None for k in stripes) else (source, pairs)


def table3(
    world: OdometryWorld, the_map: Map, profile: RobotProfile, trips: int, seed: int
) -> list[tuple[TripInput, tuple[str, ...]]]:
    actions = actions_for_route(the_map, TABLE3_PATHS)
    out = []
    for k in range(trips):
        rng = np.random.default_rng(seed + k)
        trip, _ = drive_route(world, the_map, TABLE3_PATHS, actions, rng, profile)
        out.append((trip_input(f"table3-{seed + k}", trip.segments), TABLE3_PATHS))
    return out


def scores(
    beliefs: Sequence[np.ndarray], truths: Sequence[tuple[str, ...]], names: tuple[str, ...]
):
    """Argmax accuracy and mean p(true path) from the second segment on."""
    index = {n: i for i, n in enumerate(names)}
    hits, p_true = [], []
    for p, route in zip(beliefs, truths, strict=True):
        truth = np.array([index[n] for n in route])[1:]
        hits.extend(np.argmax(p[1:], axis=1) == truth)
        p_true.extend(p[1:][np.arange(truth.size), truth])
    return float(np.mean(hits)), float(np.mean(p_true))


def cal_names(the_map: Map) -> tuple[str, ...]:
    """The filter's state order (the map's directed paths, as Localizer.build takes them)."""
    return tuple(the_map.directed_paths)


def filter_beliefs(the_map: Map, profile: RobotProfile, trips: Sequence[TripInput]):
    loc = Localizer.build(the_map, profile)
    return [
        np.array([loc.probabilities(e.log_belief) for e in run_trip(loc, trip[1])])
        for trip in trips
    ], loc.names


def evaluate(
    the_map: Map, profile: RobotProfile, cal: Calibration, held: list
) -> tuple[tuple[float, float], ...]:
    """(default filter, calibrated filter, calibrated model with turn evidence) scores."""
    trips = [t for t, _ in held]
    truths = [r for _, r in held]
    fitted_map = cal.final.reliabilities.on(the_map, tuple(the_map.crossroads))
    before, names = filter_beliefs(the_map, profile, trips)
    after, _ = filter_beliefs(fitted_map, cal.profile(profile), trips)
    smoother = Smoother.build(fitted_map, cal.profile(profile))
    turns = smoother.filtered(cal.final, measure_trips(smoother, trips))
    return tuple(scores(b, truths, names) for b in (before, after, turns))


def table_check(cal: Calibration) -> tuple[float, int]:
    z = np.abs(cal.table - TRUE_TABLE) / cal.table_sd
    return float(z.max()), int(np.count_nonzero(z <= 2.0))


def odd_check(name: str, cal: Calibration) -> str:
    map_name, odd, row, column = ODD_CROSSROAD
    if name != map_name:
        written = [f for f in cal.figures if f.written is not None]
        return f"overrides written: {len(written)} (truth: none)"
    figure = next(f for f in cal.figures if f.crossroad == odd and f.action is ACTIONS[row])
    fit = ", ".join(
        f"{t.value} {p:.2f}±{s:.2f}" for t, p, s in zip(TURNS, figure.p, figure.sd, strict=True)
    )
    true = ", ".join(f"{t.value} {p:.2f}" for t, p in zip(TURNS, column, strict=True))
    others = sum(1 for f in cal.figures if f.written is not None and f is not figure)
    return (
        f"{odd} {ACTIONS[row].word}: fitted {fit} on {figure.crossings:.0f} crossings, "
        f"{'written' if figure.written else 'NOT written'} (true {true}); other overrides: {others}"
    )


def true_rates(world: OdometryWorld, profile: RobotProfile) -> tuple[float, float, float]:
    """The world's own reading errors (miss, miscount, false): what calibrate must find."""
    if isinstance(world, ForeignFloor):
        return world.mark_miss_p, world.mark_miscount_p, world.mark_false_p
    return profile.marks.miss_p, profile.marks.miscount_p, profile.marks.false_p


def marks_check(world: OdometryWorld, profile: RobotProfile, cal: Calibration) -> str:
    """Each reading rate: the estimate ± sd against the truth, and what was written."""
    cells = []
    for f, true in zip(cal.marks.figures, true_rates(world, profile), strict=True):
        z = abs(f.estimate - true) / f.sd
        cells.append(
            f"{f.key} {f.estimate:.4f}±{f.sd:.4f} (true {true:.4f}, {z:.1f} sd; "
            f"wrote {f.written:.4f}, {f.readings:.0f} readings)"
        )
    return "\n     marks vs truth: " + "; ".join(cells)


def run_one(args, world_name: str, map_name: str, the_map: Map, profile: RobotProfile) -> bool:
    world = WORLDS[world_name]
    truth = truth_of(map_name, the_map)
    print(f"\n== {world_name} world, map {map_name} ({len(the_map.directed_paths)} directed paths)")
    within, cells = 0, 0
    for repeat in range(args.repeats):
        logs = walks(world, the_map, truth, profile, args.trips, args.steps, seed=repeat * 1000)
        if args.trips_out and repeat == 0:
            write_logs(args.trips_out, world_name, map_name, logs)
        started = time.perf_counter()
        cal = calibrate(the_map, profile, [t for t, _ in logs])
        seconds = time.perf_counter() - started
        a = cal.after
        worst, good = table_check(cal)
        within, cells = within + good, cells + TRUE_TABLE.size
        smoothed, _ = scores(cal.expectation.smoothed, [r for _, r in logs], cal_names(the_map))
        print(
            f"   calibration {repeat + 1}: {cal.crossroads} crossroads in {args.trips} logs, "
            f"{seconds:.1f} s, {len(cal.history)} E-steps; log-likelihood "
            f"{cal.log_likelihood_before:.1f} -> {cal.log_likelihood_after:.1f}; "
            f"smoothed path right {smoothed:.4f}\n"
            f"     tau_m {a.tau_m:.3f}, gate_m {a.gate_m:.2f}, turn_spread_deg "
            f"{a.turn_spread_deg:.1f}, turn_floor {a.turn_floor:.4f}"
            + (f" ({'; '.join(cal.at_bounds)})" if cal.at_bounds else "")
            + f"\n     table vs truth: {good}/16 within 2 sd, largest |error|/sd {worst:.2f}; "
            + odd_check(map_name, cal)
            + (marks_check(world, profile, cal) if the_map.arrival_marks else "")
        )
    if args.repeats > 1:
        print(f"   all calibrations: {within}/{cells} figures within 2 sd of the truth")
    held = walks(world, the_map, truth, profile, args.held_out // 4, args.steps, HELD_OUT_SEED)
    rows = [("random walks", held)]
    if map_name in ("paper", "lookalike", "marked"):
        drives = table3(world, the_map, profile, args.held_out, HELD_OUT_SEED)
        rows.insert(0, ("Table 3 drive", drives))
    met = True
    for label, trips in rows:
        (acc0, p0), (acc1, p1), (acc2, p2) = evaluate(the_map, profile, cal, trips)
        print(
            f"   {label:<14} argmax acc / mean p(true): default {acc0:.4f} / {p0:.4f}   "
            f"calibrated {acc1:.4f} / {p1:.4f}   + turn evidence {acc2:.4f} / {p2:.4f}"
        )
        if world_name == "foreign" and map_name == "lookalike" and label == "Table 3 drive":
            met = acc1 >= 0.97
            print(f"   target (>= 0.97 after calibrate): {'met' if met else 'NOT met'}")
    return met


def write_logs(folder: str, world: str, map_name: str, logs: list) -> None:
    os.makedirs(folder, exist_ok=True)
    for trip, _ in logs:
        path = os.path.join(folder, f"{world}-{map_name}-{trip[0]}.jsonl")
        stripes = trip[2] if len(trip) == 3 else [None] * len(trip[1])
        records = [LogSegment(a, s, stripes=k) for (a, s), k in zip(trip[1], stripes, strict=True)]
        write_trip_log(path, records)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trips", type=int, default=40, help="calibration logs per world and map")
    parser.add_argument("--repeats", type=int, default=2, help="calibrations on other seeds")
    parser.add_argument("--steps", type=int, default=50, help="segments per log")
    parser.add_argument("--held-out", type=int, default=100, help="held-out Table 3 drives")
    parser.add_argument("--worlds", default="noise,foreign")
    parser.add_argument("--maps", default="paper,lookalike,warehouse,grid6x6,marked")
    parser.add_argument("--trips-out", metavar="DIR", help="also write the calibration logs")
    args = parser.parse_args(argv)
    print(
        "command: .venv/bin/python benchmarks/bench_calibrate.py "
        f"--trips {args.trips} --repeats {args.repeats} --steps {args.steps} "
        f"--held-out {args.held_out} "
        f"--worlds {args.worlds} --maps {args.maps}"
    )
    profile = load_profile()
    every = maps()
    met = True
    for world_name in args.worlds.split(","):
        for map_name in args.maps.split(","):
            met &= run_one(args, world_name, map_name, every[map_name], profile)
    print("\n(held out: other seeds; accuracy and p(true) over steps 2 on, uniform start)")
    return 0 if met else 1


if __name__ == "__main__":
    sys.exit(main())

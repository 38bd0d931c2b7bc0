"""Unlabeled trips for the calibration tests: random walks on a floor unlike its map."""

from __future__ import annotations

import numpy as np

from roomba_dsl.localize.profile import load_profile
from roomba_dsl.localize.reliabilities import Reliabilities
from roomba_dsl.map.model import Map
from roomba_dsl.sim.synthetic import drive_route, random_walk
from roomba_dsl.sim.world import OdometryWorld
from roomba_dsl.sim.world import drive_route as drive_in_world

PROFILE = load_profile()
# The floor's real reliabilities: not the paper's Table 1 the maps declare.
TRUE_TABLE = np.array(
    [
        [0.04, 0.07, 0.83, 0.06],
        [0.82, 0.06, 0.06, 0.06],
        [0.07, 0.80, 0.09, 0.04],
        [0.07, 0.04, 0.09, 0.80],
    ]
)


def with_table(the_map: Map, table: np.ndarray) -> Map:
    crossroads = tuple(the_map.crossroads)
    return Reliabilities(table, np.repeat(table[None], len(crossroads), axis=0)).on(
        the_map, crossroads
    )


def walks(the_map: Map, truth: Map, trips: int, steps: int, seed: int = 0) -> list:
    """Unlabeled random walks (real turns from ``truth``), with their routes."""
    names = tuple(the_map.directed_paths)
    out = []
    for k in range(trips):
        rng = np.random.default_rng(seed + k)
        route, actions = random_walk(truth, names[int(rng.integers(len(names)))], steps, rng)
        trip, _ = drive_route(the_map, route, actions, rng, PROFILE)
        out.append((f"walk{k}", [(s.action, s.samples) for s in trip.segments], route))
    return out


def world_walks(world: OdometryWorld, the_map: Map, trips: int, steps: int) -> list:
    """Unlabeled random walks driven in ``world``, with the tape marks it read:
    ``(name, segments, stripes)`` as calibrate takes them, and the routes."""
    names = tuple(the_map.directed_paths)
    out = []
    for k in range(trips):
        rng = np.random.default_rng(k)
        route, actions = random_walk(the_map, names[int(rng.integers(len(names)))], steps, rng)
        trip, _ = drive_in_world(world, the_map, route, actions, rng, PROFILE)
        segments = [(s.action, s.samples) for s in trip.segments]
        out.append(((f"walk{k}", segments, [s.stripes for s in trip.segments]), route))
    return out


def broken(segments: list, at: int) -> list:
    """``segments`` with the odometry jumping 1 m before segment ``at`` (a gap)."""
    shifted = [(a, s.copy()) for a, s in segments]
    for _, samples in shifted[at:]:
        samples[:, 1] += 1.0
    return shifted

"""Turn evidence: rotations measured from continuous odometry, and their likelihood."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from roomba_dsl.errors import DiagnosticsError
from roomba_dsl.localize.profile import load_profile, profile_from_values
from roomba_dsl.localize.triplog import format_trip_log, parse_trip_log
from roomba_dsl.localize.turns import (
    RotationLikelihood,
    TurnGeometry,
    measure_rotation,
    trip_rotations,
    wrap_angles_rad,
)
from roomba_dsl.map.model import Map
from roomba_dsl.sim.noise import NoiseModel
from roomba_dsl.sim.synthetic import actions_for_route, drive_route, kidnap_track, random_walk

PROFILE = load_profile()
LIKELIHOOD = RotationLikelihood.from_params(PROFILE.localization)


def wrapped(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


_TURN = 2 * math.pi
_EDGES = [0.0, math.pi, -math.pi, _TURN, -_TURN, 3 * math.pi, -3 * math.pi, 2 * _TURN]
_EDGES += [-2 * _TURN, 5 * math.pi, -5 * math.pi, math.pi - 1e-16, -math.pi - 1e-16]
_EDGES += [-_TURN - 1e-16, -3 * math.pi - 1e-15, 2 * _TURN - 1e-15, 1e300, 5e-324]


@pytest.mark.parametrize(
    "angles",
    [
        np.array(_EDGES),
        np.random.default_rng(0).uniform(-3, 3, 1000),  # in range: shifts only
        np.random.default_rng(1).uniform(-14, 14, (30, 40)),  # up to two turns out
        np.random.default_rng(2).uniform(-1e4, 1e4, 1000),  # far out: the remainder
        np.array([]),
        np.array(-7.5),
    ],
    ids=["edges", "in-range", "two-turns", "far", "empty", "scalar"],
)
def test_wrap_is_the_remainder_bit_for_bit(angles: np.ndarray) -> None:
    """The fast wrap gives exactly ``(a + pi) % (2 pi) - pi`` (the filter's numbers,
    and so every dry-run's, rest on it)."""
    want = np.asarray((angles + math.pi) % (2 * math.pi) - math.pi)
    got = wrap_angles_rad(angles)
    assert got.shape == want.shape
    assert got.tobytes() == want.tobytes()
    assert np.all((got >= -math.pi) & (got <= math.pi))


def pairs(the_map: Map) -> list[tuple[str, str]]:
    return [
        (p, q.name)
        for p, dp in sorted(the_map.directed_paths.items())
        for q in the_map.departing(dp.destination)
    ]


def drive(the_map: Map, route: tuple[str, ...], model: NoiseModel, seed: int = 0) -> list:
    trip, _ = drive_route(
        the_map,
        route,
        actions_for_route(the_map, route),
        np.random.default_rng(seed),
        PROFILE,
        model,
    )
    return [s.samples for s in trip.segments]


@pytest.mark.parametrize("map_name", ["paper_map", "warehouse_map"])
def test_noiseless_rotation_is_the_maps_nominal_turn(
    map_name: str, request: pytest.FixtureRequest
) -> None:
    the_map: Map = request.getfixturevalue(map_name)
    names = tuple(sorted(the_map.directed_paths))
    geometry = TurnGeometry.build(the_map, names)
    for p, q in pairs(the_map):
        measured = trip_rotations(drive(the_map, (p, q), NoiseModel.noiseless()))
        assert measured[0] is None
        assert measured[1] is not None
        nominal = float(geometry.nominal_rad(np.array(names.index(p)), np.array(names.index(q))))
        assert wrapped(measured[1] - nominal) == pytest.approx(0.0, abs=1e-6), (p, q)


def test_a_u_turn_measures_half_a_turn_and_a_left_a_quarter(paper_map: Map) -> None:
    # a1 arrives at B from the west: b2 leaves south (right), e1 north (left), a2 back.
    for q, expected in (("a2", math.pi), ("e1", math.pi / 2), ("b2", -math.pi / 2)):
        measured = trip_rotations(drive(paper_map, ("a1", q), NoiseModel.noiseless()))[1]
        assert measured is not None
        assert wrapped(measured - expected) == pytest.approx(0.0, abs=1e-6), q


def test_rotations_survive_the_trip_log_format(paper_map: Map) -> None:
    route = ("d1", "c1", "f2", "b1")
    trip, _ = drive_route(
        paper_map, route, actions_for_route(paper_map, route), np.random.default_rng(2), PROFILE
    )
    text = format_trip_log(trip.segments)  # rounded to micrometres, as written to disk
    read = [s.samples for s in parse_trip_log("log.jsonl", text)]
    direct = trip_rotations([s.samples for s in trip.segments])
    logged = trip_rotations(read)
    assert direct[0] is None and logged[0] is None
    for a, b in zip(direct[1:], logged[1:], strict=True):
        assert a is not None and b is not None
        assert b == pytest.approx(a, abs=1e-4)


def test_unjoined_records_give_no_rotation(paper_map: Map) -> None:
    arrived, departed = drive(paper_map, ("a1", "e1"), NoiseModel())
    assert measure_rotation(arrived, departed) is not None
    moved = departed.copy()
    moved[:, 1] += 0.2  # a gap in the log: the next record starts elsewhere
    assert measure_rotation(arrived, moved) is None
    turned = departed.copy()
    turned[:, 3] += 0.5  # the heading jumped between records
    assert measure_rotation(arrived, turned) is None
    earlier = departed.copy()
    earlier[:, 0] -= 100.0  # time went back
    assert measure_rotation(arrived, earlier) is None
    assert measure_rotation(None, departed) is None
    assert measure_rotation(arrived, departed[:3]) is None  # too short to measure


def test_a_kidnapped_robot_gives_no_rotation(paper_map: Map) -> None:
    rng = np.random.default_rng(3)
    trip, track = drive_route(paper_map, ("a1",), (None,), rng, PROFILE)
    track = kidnap_track(track, paper_map, "c1", rng)
    after, _ = drive_route(paper_map, ("c1",), (None,), rng, PROFILE, track=track)
    assert measure_rotation(trip.segments[0].samples, after.segments[0].samples) is None


def test_likelihood_is_a_density_with_a_floor() -> None:
    grid = np.linspace(-math.pi, math.pi, 20001)[:-1]
    density = np.exp(LIKELIHOOD.log_likelihood(0.3, grid))
    assert density.sum() * (2 * math.pi / grid.size) == pytest.approx(1.0, abs=1e-6)
    assert grid[int(np.argmax(density))] == pytest.approx(0.3, abs=1e-3)
    floor = math.log(LIKELIHOOD.floor / (2 * math.pi))
    far = LIKELIHOOD.log_likelihood(0.3 + math.pi, np.array([0.3]))[0]
    assert far == pytest.approx(floor, abs=1e-6)
    assert (LIKELIHOOD.log_likelihood(7.0, grid) >= floor).all()
    # Wrapping: a U-turn spun either way is the same turn.
    plus, minus = (
        LIKELIHOOD.log_likelihood(math.pi - 0.01, np.array([-math.pi]))[0],
        (LIKELIHOOD.log_likelihood(-math.pi + 0.01, np.array([-math.pi]))[0]),
    )
    assert plus == pytest.approx(minus)


def test_measured_rotation_picks_the_real_turn(paper_map: Map) -> None:
    # Random walks on the default noise: the real turn is the likeliest of the branches.
    names = tuple(sorted(paper_map.directed_paths))
    index = {n: i for i, n in enumerate(names)}
    geometry = TurnGeometry.build(paper_map, names)
    rng = np.random.default_rng(11)
    right = total = 0
    for _ in range(60):
        route, actions = random_walk(paper_map, names[int(rng.integers(len(names)))], 10, rng)
        trip, _ = drive_route(paper_map, route, actions, rng, PROFILE)
        rotations = trip_rotations([s.samples for s in trip.segments])
        for k in range(1, len(route)):
            measured = rotations[k]
            assert measured is not None
            options = paper_map.departing(paper_map.directed_paths[route[k - 1]].destination)
            dst = np.array([index[o.name] for o in options])
            ll = LIKELIHOOD.log_likelihood(
                measured, geometry.nominal_rad(np.full(dst.size, index[route[k - 1]]), dst)
            )
            right += options[int(np.argmax(ll))].name == route[k]
            total += 1
    assert right / total >= 0.99


def test_profile_checks_the_turn_fields() -> None:
    assert PROFILE.localization.turn_spread_deg > 0
    assert 0 < PROFILE.localization.turn_floor < 1
    with pytest.raises(DiagnosticsError, match="turn_floor"):
        profile_from_values("bad", {"localization": {"turn_floor": 1.0}})
    with pytest.raises(DiagnosticsError, match="turn_spread_deg"):
        profile_from_values("bad", {"localization": {"turn_spread_deg": 0.0}})
    wide = replace(LIKELIHOOD, spread_rad=math.radians(40))
    assert (
        wide.log_likelihood(0.0, np.array([0.0]))[0]
        < LIKELIHOOD.log_likelihood(0.0, np.array([0.0]))[0]
    )

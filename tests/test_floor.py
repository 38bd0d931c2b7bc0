"""The kinematic floor: tape and cliff signals, wheels and encoders, obstacles, placement."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from roomba_dsl.errors import UsageError
from roomba_dsl.localize.profile import profile_from_values
from roomba_dsl.map.load import load_map
from roomba_dsl.map.model import Map
from roomba_dsl.robot.oi import BumpsWheelDrops, LightBumper
from roomba_dsl.sim.floor import (
    CLIFF_SENSORS_M,
    Floor,
    FloorParams,
    FloorPose,
    FloorState,
    Obstacle,
    WheelCommand,
    crossroad_marks,
    start_pose,
)

PAPER = str(Path(__file__).resolve().parent.parent / "maps" / "paper.yaml")
MM_PER_COUNT = 0.444565  # the Roomba 521 profile's distance per count
QUIET = FloorParams(signal_noise_sd=0.0, slip_k_m=0.0, wheel_scale=(1.0, 1.0), wheel_base_scale=1.0)


@pytest.fixture(scope="module")
def paper() -> Map:
    return load_map(PAPER)


def line_floor(params: FloorParams = QUIET, obstacles: tuple[Obstacle, ...] = ()) -> Floor:
    # One tape along the x axis from 0 to 5 m.
    return Floor.from_lines([((0.0, 0.0), (5.0, 0.0))], obstacles, params)


def drive(floor: Floor, state: FloorState, left: int, right: int, seconds: float) -> FloorState:
    rng = np.random.default_rng(1)
    for _ in range(round(seconds / 0.015)):
        state = floor.step(state, WheelCommand(left, right), 0.015, rng)
    return state


def test_cliff_signals_are_high_over_floor_and_low_over_tape() -> None:
    floor = line_floor()
    rng = np.random.default_rng(0)
    centred = floor.sense(FloorState(FloorPose(1.0, 0.0, 0.0)), rng)
    # Centred on the tape: the front pair straddles it, the side pair is off it.
    assert centred.cliff_signals == (2600, 2600, 2600, 2600)
    assert centred.cliffs == (False, False, False, False)
    # Shifted 3.5 cm to the right: the front-left sensor is right over the tape.
    shifted = floor.sense(FloorState(FloorPose(1.0, -0.035, 0.0)), rng)
    assert shifted.cliff_signals[1] == 700 and shifted.cliffs[1]
    assert shifted.cliff_signals[2] == 2600
    # Across the tape (facing north, on it): both side sensors see it.
    across = floor.sense(FloorState(FloorPose(1.0, -0.09, math.pi / 2)), rng)
    assert across.cliff_signals[0] < 1000 and across.cliff_signals[3] < 1000


def test_a_sensor_half_on_the_tape_reads_between() -> None:
    floor = line_floor()
    _, fy = CLIFF_SENSORS_M[1]
    edge = 0.025  # half the 5 cm tape
    state = FloorState(FloorPose(1.0, -(fy - edge), 0.0))  # sensor spot centred on the edge
    value = floor.sense(state, np.random.default_rng(0)).cliff_signals[1]
    assert value == round((2600 + 700) / 2)


def test_noise_is_seeded_and_deterministic() -> None:
    floor = line_floor(FloorParams())
    state = FloorState(FloorPose(1.0, 0.0, 0.0))
    a = [floor.sense(state, np.random.default_rng(5)).cliff_signals for _ in range(2)]
    b = floor.sense(state, np.random.default_rng(6)).cliff_signals
    assert a[0] == a[1] != b


def test_straight_drive_counts_and_moves_as_commanded() -> None:
    floor = line_floor()
    end = drive(floor, FloorState(FloorPose(0.5, 0.0, 0.0)), 200, 200, 3.0)
    assert end.pose.x_m == pytest.approx(0.5 + 0.6, abs=1e-9)
    assert end.left_counts == pytest.approx(600 / MM_PER_COUNT)
    assert end.right_counts == pytest.approx(600 / MM_PER_COUNT)
    assert end.time_s == pytest.approx(3.0)


def test_spin_in_place_turns_by_the_wheel_base() -> None:
    floor = line_floor()
    end = drive(floor, FloorState(FloorPose(1.0, 1.0, 0.0)), -100, 100, 1.5)
    # 150 mm each way on a 235 mm base: 300 / 235 rad counter-clockwise.
    assert end.pose.heading_rad == pytest.approx(300 / 235)
    assert (end.pose.x_m, end.pose.y_m) == pytest.approx((1.0, 1.0))
    assert end.left_counts < 0 < end.right_counts


def test_the_wheels_are_the_profiles() -> None:
    # A robot with twice the wheel base and half the distance per count: a spin turns
    # half as far and the encoders count twice as fast.
    big = profile_from_values(
        "big", {"odometry": {"wheel_base_mm": 470.0, "distance_per_count_mm": MM_PER_COUNT / 2}}
    )
    floor = Floor.from_lines([((0.0, 0.0), (5.0, 0.0))], params=QUIET, odometry=big.odometry)
    end = drive(floor, FloorState(FloorPose(1.0, 1.0, 0.0)), -100, 100, 1.5)
    assert end.pose.heading_rad == pytest.approx(300 / 470)
    assert end.right_counts == pytest.approx(2 * 150 / MM_PER_COUNT)


def test_speeds_are_whole_mm_s_within_500() -> None:
    floor = line_floor()
    end = drive(floor, FloorState(FloorPose(0.0, 0.0, 0.0)), 900, 900, 1.5)
    assert end.pose.x_m == pytest.approx(0.75)


def test_wheel_scale_and_slip_make_odometry_drift() -> None:
    floor = line_floor(FloorParams())
    end = drive(floor, FloorState(FloorPose(0.0, 0.0, 0.0)), 300, 300, 10.0)
    # Encoders say straight; the floor curved the robot left (right wheel 0.3% bigger).
    assert end.left_counts == pytest.approx(end.right_counts)
    assert end.pose.heading_rad > 0.01
    assert 2.9 < end.pose.x_m < 3.1


def test_steps_replay_exactly_with_the_same_seed() -> None:
    floor = line_floor(FloorParams())
    start = FloorState(FloorPose(0.0, 0.0, 0.0))
    assert drive(floor, start, 250, 200, 2.0) == drive(floor, start, 250, 200, 2.0)


def test_an_obstacle_stops_the_robot_and_presses_the_bumper() -> None:
    wall = Obstacle(1.5, 0.0, 0.2)
    floor = line_floor(obstacles=(wall,))
    end = drive(floor, FloorState(FloorPose(0.5, 0.0, 0.0)), 200, 200, 5.0)
    assert end.pose.x_m == pytest.approx(1.5 - 0.2 - 0.17, abs=1e-6)
    assert end.right_counts > 1000 / MM_PER_COUNT * 0.9  # the wheels kept turning
    assert end.ground_mm == pytest.approx(0.0, abs=1e-6)
    reading = floor.sense(end, np.random.default_rng(0))
    assert reading.bumps == BumpsWheelDrops.BUMP_LEFT | BumpsWheelDrops.BUMP_RIGHT
    assert LightBumper.CENTER_LEFT in reading.light_bumper


def test_the_light_bumper_sees_an_obstacle_before_the_bumper_does() -> None:
    floor = line_floor(obstacles=(Obstacle(1.0, 0.0, 0.1),))
    near = floor.sense(FloorState(FloorPose(0.65, 0.0, 0.0)), np.random.default_rng(0))
    far = floor.sense(FloorState(FloorPose(0.2, 0.0, 0.0)), np.random.default_rng(0))
    assert near.bumps == BumpsWheelDrops(0)
    assert near.light_bumper & (LightBumper.CENTER_LEFT | LightBumper.CENTER_RIGHT)
    assert near.light_signals[2] > far.light_signals[2] + 300
    assert far.light_bumper == LightBumper(0)


def test_an_obstacle_only_exists_in_its_time_window() -> None:
    floor = line_floor(obstacles=(Obstacle(1.0, 0.0, 0.1, from_s=10.0),))
    end = drive(floor, FloorState(FloorPose(0.5, 0.0, 0.0)), 200, 200, 3.0)
    assert end.pose.x_m == pytest.approx(1.1)


def test_a_lifted_robot_does_not_move_and_sees_a_cliff() -> None:
    floor = line_floor()
    lifted = FloorState(FloorPose(1.0, 0.0, 0.0), lifted=True)
    end = drive(floor, lifted, 200, 200, 1.5)
    assert end.pose == lifted.pose and end.right_counts > 0
    reading = floor.sense(end, np.random.default_rng(0))
    assert reading.cliff_signals == (0, 0, 0, 0)
    assert reading.bumps & BumpsWheelDrops.WHEEL_DROP_LEFT


def test_start_on_a_directed_path(paper: Map) -> None:
    assert start_pose(paper, "a1") == FloorPose(0.3, 0.0, 0.0)
    assert start_pose(paper, "a2@1.0") == FloorPose(1.5, 0.0, math.pi)
    d1 = start_pose(paper, "d1@1.5")  # d1 runs west, then north, then east
    assert (d1.x_m, d1.y_m) == pytest.approx((-1.0, 0.5))
    assert d1.heading_rad == pytest.approx(math.pi / 2)


def test_start_at_a_crossroad_facing_a_branch(paper: Map) -> None:
    assert start_pose(paper, "A:E") == FloorPose(0.0, 0.0, 0.0)
    assert start_pose(paper, "A:s").heading_rad == pytest.approx(-math.pi / 2)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("z1", "no directed path 'z1'"),
        ("a1@9", "a1 is 2.50 m long"),
        ("a1@x", "not a distance"),
        ("Q:E", "no crossroad 'Q'"),
        ("A:X", "'X' is not a branch"),
        ("B:W", None),  # B has a path on W: fine
    ],
)
def test_bad_start_specs_say_what_is_wrong(paper: Map, spec: str, message: str | None) -> None:
    if message is None:
        start_pose(paper, spec)
        return
    with pytest.raises(UsageError, match=message):
        start_pose(paper, spec)


def test_the_paper_map_floor_has_tape_on_every_path(paper: Map) -> None:
    floor = Floor.from_map(paper, params=QUIET)
    for dp in paper.directed_paths.values():
        for x, y in dp.geometry:
            assert floor.tape_coverage(x, y) == 1.0
    assert floor.tape_coverage(1.0, 0.5) == 0.0


def test_crossroads_without_four_branches_get_marks_so_both_sides_cross_a_line(
    paper: Map, warehouse_map: Map
) -> None:
    assert crossroad_marks(paper, 0.2) == []  # every crossroad of the paper is a crossing
    marks = crossroad_marks(warehouse_map, 0.2)
    by_start: dict[tuple[float, float], set[tuple[float, float]]] = {}
    for start, end in marks:
        by_start.setdefault(start, set()).add(
            (round(end[0] - start[0], 6), round(end[1] - start[1], 6))
        )
    north, south, west = (0.0, 0.2), (0.0, -0.2), (-0.2, 0.0)
    assert by_start[warehouse_map.crossroads["ST"].position] == {north, south}  # a bar: dead end
    assert by_start[warehouse_map.crossroads["B0"].position] == {north, west}  # bend S-E
    assert by_start[warehouse_map.crossroads["A0"].position] == {south}  # T: W, E, N
    assert warehouse_map.crossroads["A2"].position not in by_start  # 4-way
    floor = Floor.from_map(warehouse_map, params=QUIET)
    x, y = warehouse_map.crossroads["ST"].position
    assert floor.tape_coverage(x, y + 0.13) == 1.0  # under a side sensor
    bare = Floor.from_map(warehouse_map, params=replace(QUIET, mark_length_m=0.0))
    assert bare.tape_coverage(x, y + 0.13) == 0.0

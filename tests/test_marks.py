"""Tape marks: the map's two ways of declaring them, the profile's layout, the
likelihood of a stripe count (checked against a naive count of the reading model), and
the simulators' readings."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from roomba_dsl.errors import MapError
from roomba_dsl.localize.marks import (
    UNEXPLAINED_P,
    stripe_log_likelihood,
    stripe_probabilities,
)
from roomba_dsl.localize.odometry import Pose
from roomba_dsl.localize.profile import MarkParams, packaged_profile
from roomba_dsl.map.load import load_map, load_map_bytes
from roomba_dsl.map.model import Action, StripeLayout
from roomba_dsl.sim.foreign_floor import ForeignFloor
from roomba_dsl.sim.noise import NoiseModel, Track, drive_segment
from roomba_dsl.sim.topological import TopologicalRobot, TurnModel
from roomba_dsl.sim.world import NoiseWorld
from tests.conftest import MAPS

PARAMS = packaged_profile().marks


def test_both_forms_give_the_arrival_marks() -> None:
    world = load_map(str(MAPS / "marked.yaml"))
    # B's own mark is on every line into B: a1, b1 and both ends of the loop e.
    assert {d: world.arrival_mark(d) for d in world.directed_paths} == {
        "a1": 1,
        "a2": 2,
        "b1": 1,
        "b2": 0,
        "c1": 3,
        "c2": 0,
        "d1": 0,
        "d2": 0,
        "e1": 1,
        "e2": 1,
        "f1": 0,
        "f2": 0,
    }
    assert load_map(str(MAPS / "paper.yaml")).arrival_marks == {}


def test_the_loader_checks_marks_against_the_layout_it_is_given() -> None:
    text = (MAPS / "marked.yaml").read_bytes()
    assert load_map_bytes("m.yaml", text, StripeLayout(max_stripes=3)).arrival_mark("c1") == 3
    with pytest.raises(MapError) as info:
        load_map_bytes("m.yaml", text, StripeLayout(max_stripes=2))
    assert [d.code for d in info.value.diagnostics] == ["M215"]
    # Marks laid 1.2 m before their crossroads need 2.4 m clear before them: the 2.5 m
    # path a and the 2 m path b are too short.
    with pytest.raises(MapError) as info:
        load_map_bytes("m.yaml", text, StripeLayout(offset_m=1.2))
    assert [d.message.split(":")[0] for d in info.value.diagnostics] == ["a1", "a2", "b1"]


def test_the_loaders_default_layout_is_the_packaged_profiles() -> None:
    assert PARAMS.layout == StripeLayout()


def test_stripe_spans_lie_before_the_crossroad_nearest_last() -> None:
    layout = StripeLayout()
    spans = layout.stripe_spans_m(3)
    assert spans[-1] == pytest.approx((0.22, 0.20))
    assert spans[0][0] == pytest.approx(layout.zone_m(3))
    assert all(far - near == pytest.approx(layout.stripe_m) for far, near in spans)


def _naive(read: int, true: int, p: MarkParams) -> float:
    """The reading model of localize.marks written out case by case."""
    if true == 0:
        return {0: 1 - p.false_p, 1: p.false_p}.get(read, 0.0)
    total = p.miss_p if read == 0 else 0.0
    seen = 1 - p.miss_p
    for got, share in ((true, 1 - p.miscount_p), (true - 1, p.miscount_p / 2)):
        total += seen * share if got == read else 0.0
    over = min(true + 1, p.max_stripes)
    total += seen * p.miscount_p / 2 if over == read else 0.0
    return total


@pytest.mark.parametrize(
    "params",
    [PARAMS, dataclasses.replace(PARAMS, miss_p=0.3, miscount_p=0.4, false_p=0.1, max_stripes=6)],
    ids=["packaged", "noisy"],
)
def test_the_likelihood_is_the_reading_model(params: MarkParams) -> None:
    table = stripe_probabilities(params)
    assert table.sum(axis=1) == pytest.approx(np.ones(params.max_stripes + 1))
    truths = np.arange(params.max_stripes + 1)
    for read in range(params.max_stripes + 1):
        want = [max(_naive(read, int(t), params), UNEXPLAINED_P) for t in truths]
        got = stripe_log_likelihood(read, truths, params)
        assert got == pytest.approx(np.log(want))


def test_the_likelihood_prefers_the_count_read() -> None:
    truths = np.array([0, 1, 2, 3, 4, 2])
    logs = stripe_log_likelihood(2, truths, PARAMS)
    assert logs.shape == truths.shape
    assert int(np.argmax(logs)) == 2 and logs[5] == logs[2]
    # No mark, read 0: nearly certain; a 4-stripe mark read 0: a miss.
    zero = stripe_log_likelihood(0, truths, PARAMS)
    assert math.exp(zero[0]) == pytest.approx(1 - PARAMS.false_p)
    assert math.exp(zero[4]) == pytest.approx(PARAMS.miss_p)


def test_an_odd_reading_lowers_belief_but_rules_nothing_out() -> None:
    # 3 stripes where there is no mark, and more stripes than the robot counts.
    assert np.isfinite(stripe_log_likelihood(3, np.array([0]), PARAMS)).all()
    assert stripe_log_likelihood(9, np.array([4]), PARAMS) == stripe_log_likelihood(
        4, np.array([4]), PARAMS
    )


# -- simulators -------------------------------------------------------------------------


def _drives(world_file: str, seed: int, count: int) -> tuple[list[int | None], list[str]]:
    world = load_map(str(MAPS / world_file))
    robot = TopologicalRobot(world, "a1", np.random.default_rng(seed), packaged_profile())
    stripes, paths = [], []
    for k in range(count):
        segment = robot.drive_to_crossroad()
        stripes.append(segment.stripes)
        paths.append(segment.true_path or "")
        robot.perform(list(Action)[k % 4])
    return stripes, paths


def test_the_topological_robot_reads_marks_only_on_a_marked_map() -> None:
    plain, _ = _drives("paper.yaml", 5, 40)
    assert plain == [None] * 40  # nothing read, nothing drawn
    marked, marked_paths = _drives("marked.yaml", 5, 40)
    world = load_map(str(MAPS / "marked.yaml"))
    truth = [world.arrival_mark(p) for p in marked_paths]
    right = sum(r == t for r, t in zip(marked, truth, strict=True))
    assert right >= 36 and set(truth) == {0, 1, 2, 3}


def test_a_map_without_marks_draws_what_it_drew_before() -> None:
    # The generator after the drives is where the odometry noise and the turns alone
    # leave it: the same trial as before marks existed.
    world = load_map(str(MAPS / "paper.yaml"))
    profile = packaged_profile()
    rng = np.random.default_rng(11)
    robot = TopologicalRobot(world, "a1", rng, profile)
    reference = np.random.default_rng(11)
    track = Track(pose=Pose(0.0, 0.0, 0.0))
    turns = TurnModel(world)
    driving = "a1"
    for _ in range(6):
        got = robot.drive_to_crossroad().samples
        want, track = drive_segment(
            world.directed_paths[driving].geometry, track, reference, profile, NoiseModel()
        )
        np.testing.assert_array_equal(got, want)
        robot.perform(Action.LEFT)
        driving = turns.draw(driving, Action.LEFT, reference).depart_on.name
    assert rng.random() == reference.random()


@pytest.mark.parametrize("world", [NoiseWorld(), ForeignFloor()], ids=["noise", "foreign"])
def test_each_world_reads_marks_at_its_own_rates(world: NoiseWorld | ForeignFloor) -> None:
    profile = packaged_profile()
    rng = np.random.default_rng(3)
    reads = np.array([world.read_stripes(2, rng, profile) for _ in range(20_000)])
    misses = float(np.mean(reads == 0))
    miscounts = float(np.mean((reads == 1) | (reads == 3)))
    want_miss = profile.marks.miss_p if isinstance(world, NoiseWorld) else world.mark_miss_p
    assert misses == pytest.approx(want_miss, abs=0.006)
    assert miscounts > 0.01
    falses = np.mean([world.read_stripes(0, rng, profile) for _ in range(20_000)])
    want_false = profile.marks.false_p if isinstance(world, NoiseWorld) else world.mark_false_p
    assert falses == pytest.approx(want_false, abs=0.003)

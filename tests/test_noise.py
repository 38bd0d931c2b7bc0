"""The shared odometry noise model: determinism, continuity, each error's effect, calibration."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from roomba_dsl.localize.odometry import Pose
from roomba_dsl.localize.profile import load_profile
from roomba_dsl.localize.shape import path_length
from roomba_dsl.localize.turns import (
    ARRIVE_WINDOW_M,
    DEPART_WINDOW_M,
    crossroad_headings_rad,
    odometry_heading_rad,
)
from roomba_dsl.map.model import Map
from roomba_dsl.sim.noise import (
    DEFAULT_NOISE,
    Course,
    Drives,
    NoiseDraws,
    NoiseModel,
    Track,
    Tracks,
    course_for,
    draw_noise,
    drive_courses,
    drive_segment,
    prepare_course,
)
from roomba_dsl.sim.synthetic import actions_for_route, drive_route

PROFILE = load_profile()
TOUR = ("a1", "e2", "b2", "f2", "c2", "d2")  # six "forward" actions: every path once (paper Sec. 5)
SQUARE = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0))


def test_same_seed_same_samples_other_seed_other_samples() -> None:
    track = Track(Pose(0.0, 0.0, 0.0))
    a, ta = drive_segment(SQUARE, track, np.random.default_rng(7), PROFILE)
    b, tb = drive_segment(SQUARE, track, np.random.default_rng(7), PROFILE)
    c, _ = drive_segment(SQUARE, track, np.random.default_rng(8), PROFILE)
    np.testing.assert_array_equal(a, b)
    assert ta == tb
    assert not np.array_equal(a, c)


def test_noiseless_odometry_retraces_the_reference() -> None:
    samples, track = drive_segment(
        SQUARE,
        Track(Pose(0.0, 0.0, 0.0)),
        np.random.default_rng(0),
        PROFILE,
        NoiseModel.noiseless(),
    )
    assert samples.shape[1] == 4
    np.testing.assert_allclose(samples[-1, 1:3], [0.0, 0.0], atol=1e-9)
    assert track.pose.phi_rad == pytest.approx(3 * math.pi / 2)  # three left corners
    assert path_length(samples[:, 1:3]) == pytest.approx(4.0)
    assert np.all(np.diff(samples[:, 0]) >= 0)
    assert np.diff(samples[:, 1:3], axis=0).max() <= NoiseModel.noiseless().step_m + 1e-12


def test_segments_continue_the_odometry_and_the_clock() -> None:
    rng = np.random.default_rng(1)
    first, track = drive_segment(((0.0, 0.0), (2.0, 0.0)), Track(Pose(0.0, 0.0, 0.0)), rng, PROFILE)
    second, _ = drive_segment(((2.0, 0.0), (2.0, 1.5)), track, rng, PROFILE)
    np.testing.assert_array_equal(second[0], first[-1])
    assert track.heading_rad == pytest.approx(0.0)


def test_wheel_base_error_overturns_a_crossroad_turn() -> None:
    # Arrive heading east, leave north: a quarter spot turn; odometry sees E_b times it.
    model = replace(NoiseModel.noiseless(), wheel_base_ratio=1.1)
    track = Track(Pose(0.0, 0.0, 0.0), heading_rad=0.0)
    samples, _ = drive_segment(
        ((0.0, 0.0), (0.0, 1.0)), track, np.random.default_rng(0), PROFILE, model
    )
    assert samples[1, 3] == pytest.approx(1.1 * math.pi / 2)


def test_wheel_diameter_ratio_curves_a_straight_line() -> None:
    # A bigger right wheel (E_d > 1): the encoders under-count it, odometry curves right.
    model = replace(NoiseModel.noiseless(), wheel_diameter_ratio=1.01)
    samples, track = drive_segment(
        ((0.0, 0.0), (3.0, 0.0)),
        Track(Pose(0.0, 0.0, 0.0)),
        np.random.default_rng(0),
        PROFILE,
        model,
    )
    assert track.pose.phi_rad < -0.05
    assert samples[-1, 2] < -0.05


def test_floor_scale_stretches_distance() -> None:
    model = replace(NoiseModel.noiseless(), floor_scale=1.05)
    samples, _ = drive_segment(
        ((0.0, 0.0), (2.0, 0.0)),
        Track(Pose(0.0, 0.0, 0.0)),
        np.random.default_rng(0),
        PROFILE,
        model,
    )
    assert samples[-1, 1] == pytest.approx(2.1)


def test_quantization_counts_whole_encoder_ticks() -> None:
    model = replace(NoiseModel.noiseless(), quantize=True)
    samples, track = drive_segment(
        ((0.0, 0.0), (1.0, 0.0)),
        Track(Pose(0.0, 0.0, 0.0)),
        np.random.default_rng(0),
        PROFILE,
        model,
    )
    per_count = PROFILE.odometry.distance_per_count_m
    steps = np.diff(samples[:, 1]) / per_count
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)
    assert 0.0 <= track.left_residual < 1.0 and 0.0 <= track.right_residual < 1.0
    assert abs(samples[-1, 1] - 1.0) < per_count


def test_a_prepared_course_drives_like_its_geometry() -> None:
    course = prepare_course(SQUARE, DEFAULT_NOISE, PROFILE)
    a, _ = drive_segment(course, Track(Pose(0, 0, 0)), np.random.default_rng(4), PROFILE)
    b, _ = drive_segment(SQUARE, Track(Pose(0, 0, 0)), np.random.default_rng(4), PROFILE)
    np.testing.assert_array_equal(a, b)


def test_degenerate_geometry_is_refused() -> None:
    with pytest.raises(ValueError, match="two distinct points"):
        drive_segment(
            ((1.0, 1.0), (1.0, 1.0)), Track(Pose(0, 0, 0)), np.random.default_rng(0), PROFILE
        )


def test_default_tour_drift_is_the_papers_figure(paper_map: Map) -> None:
    # Paper Sec. 5 / Fig. 7: the six-path tour drifts about 0.6 m; the defaults are
    # calibrated for that (benchmarks/bench_localize_drift.py measures it over more seeds).
    drifts = []
    for seed in range(150):
        trip, track = drive_route(
            paper_map,
            TOUR,
            actions_for_route(paper_map, TOUR),
            np.random.default_rng(seed),
            PROFILE,
        )
        assert trip.truth == TOUR
        drifts.append(math.hypot(track.pose.x_m, track.pose.y_m))
    assert 0.5 < float(np.mean(drifts)) < 0.7


def _random_tracks(state: np.random.Generator, count: int, *, unknown_every: int) -> list[Track]:
    """``count`` tracks from all over: poses, times, residuals, some headings unknown."""
    return [
        Track(
            Pose(
                float(state.uniform(-3, 3)),
                float(state.uniform(-3, 3)),
                float(state.uniform(-7, 7)),
            ),
            t_s=float(state.uniform(0, 50)),
            heading_rad=None if k % unknown_every == 0 else float(state.uniform(-4, 4)),
            left_residual=float(state.random()),
            right_residual=float(state.random()),
        )
        for k in range(count)
    ]


def _assert_each_row_is_the_drive_alone(
    drives: Drives, courses: list[Course], tracks: list[Track], seed: int, model: NoiseModel
) -> None:
    """Row k of ``drives`` is course k driven alone from track k with generator
    ``seed + k``, and its departure and arrival headings (the rotation's two, weighed
    over the window columns only) are the ones measured on that drive alone."""
    departs, arrives = crossroad_headings_rad(drives.x_m, drives.y_m, drives.phi_rad, drives.steps)
    for k, (course, track) in enumerate(zip(courses, tracks, strict=True)):
        alone, next_track = drive_segment(
            course, track, np.random.default_rng(seed + k), PROFILE, model
        )
        np.testing.assert_array_equal(drives.samples(k), alone)
        assert drives.tracks.track(k) == next_track
        for batched, window, from_end in (
            (departs[k], DEPART_WINDOW_M, False),
            (arrives[k], ARRIVE_WINDOW_M, True),
        ):
            measured = None if math.isnan(batched) else float(batched)
            assert measured == odometry_heading_rad(alone, window, from_end=from_end)


@pytest.mark.parametrize("path", ["c1", "b1", "f2", "e1"])
def test_a_batch_of_drives_is_each_drive_alone(paper_map: Map, path: str) -> None:
    # Monte Carlo drives many trials of one path at once; each row must be bit for bit
    # the trial's own drive (its own track, its own generator, bursts included).
    model = replace(DEFAULT_NOISE, burst_p=0.5)
    course = course_for(paper_map.directed_paths[path].geometry, PROFILE, model)
    tracks = _random_tracks(np.random.default_rng(9), 11, unknown_every=3)
    draws = NoiseDraws.empty(course, len(tracks))
    for k in range(len(tracks)):
        draw_noise(draws, k, course, np.random.default_rng(100 + k), model)
    assert (draws.burst_at >= 0).any() and (draws.burst_at < 0).any()
    drives = drive_courses(course, Tracks.of(tracks), draws, PROFILE, model)
    _assert_each_row_is_the_drive_alone(drives, [course] * len(tracks), tracks, 100, model)


def test_drives_of_different_paths_padded_together_are_each_drive_alone(paper_map: Map) -> None:
    # The lock step drives its small groups together, padded to the longest course
    # (paths of different lengths and corners): each row must still be the drive alone,
    # and its arrival and departure headings the ones measured on it alone.
    model = replace(DEFAULT_NOISE, burst_p=0.5)
    paths = sorted(paper_map.directed_paths)
    courses = [
        course_for(paper_map.directed_paths[paths[k % len(paths)]].geometry, PROFILE, model)
        for k in range(17)
    ]
    assert len({c.ds.shape[0] for c in courses}) > 1 and len({c.kind for c in courses}) > 2
    tracks = _random_tracks(np.random.default_rng(3), len(courses), unknown_every=4)
    draws = NoiseDraws.ragged(courses)
    for k, course in enumerate(courses):
        draw_noise(draws, k, course, np.random.default_rng(200 + k), model)
    drives = drive_courses(Course.ragged(courses), Tracks.of(tracks), draws, PROFILE, model)
    _assert_each_row_is_the_drive_alone(drives, courses, tracks, 200, model)

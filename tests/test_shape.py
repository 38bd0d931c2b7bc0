"""Shape matching: arc-length resampling, proper-rotation alignment, bounded scale, the bank."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from roomba_dsl.localize import shape
from roomba_dsl.localize.shape import (
    ReferenceBank,
    Resampled,
    canonical_shape,
    log_likelihoods,
    match_costs,
    pair_costs,
    path_length,
    polyline_lengths,
    resample,
    resample_batch,
    resampled_costs,
    segment_energies,
    shape_costs,
    shape_costs_batch,
)
from roomba_dsl.map.generate import generate_grid
from roomba_dsl.map.load import map_from_document
from roomba_dsl.map.model import Map


def _rigid(xy: np.ndarray, angle: float, dx: float, dy: float, scale: float = 1.0) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return scale * xy @ np.array([[c, s], [-s, c]]) + np.array([dx, dy])


def _costs(bank: ReferenceBank, xy: np.ndarray) -> dict[str, float]:
    return dict(zip(bank.names, match_costs(bank, xy).tolist(), strict=True))


def test_resample_spaces_points_equally_by_arc_length() -> None:
    line = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 3.0]])  # a repeated point too
    out = resample(line, 50)
    assert out.shape == (50, 2)
    np.testing.assert_allclose(out[0], [0, 0])
    np.testing.assert_allclose(out[-1], [1, 3])
    steps = np.hypot(*np.diff(out, axis=0).T)
    # Points are equally spaced along the polyline (chords shrink only across the corner).
    assert steps.max() == pytest.approx(4.0 / 49)
    assert path_length(out) <= 4.0


def test_resample_of_a_standing_robot_is_its_point() -> None:
    np.testing.assert_allclose(resample([[2.0, 1.0], [2.0, 1.0]], 5), [[2.0, 1.0]] * 5)


@settings(max_examples=60, deadline=None)
@given(
    angle=st.floats(-math.pi, math.pi),
    dx=st.floats(-50, 50),
    dy=st.floats(-50, 50),
    name=st.sampled_from(["a1", "c1", "c2", "d1", "d2", "e1", "f2"]),
)
def test_cost_does_not_depend_on_start_pose(
    paper_map: Map, angle: float, dx: float, dy: float, name: str
) -> None:
    bank = ReferenceBank.build(paper_map, 50)
    measured = _rigid(np.array(paper_map.directed_paths[name].geometry), angle, dx, dy)
    assert _costs(bank, measured)[name] < 1e-6


def test_a_mirror_image_is_never_a_match(paper_map: Map) -> None:
    # d1 runs clockwise, d2 counter-clockwise: mirror images, told apart only because
    # the alignment is a proper rotation.
    bank = ReferenceBank.build(paper_map, 50)
    d1 = np.array(paper_map.directed_paths["d1"].geometry)
    mirrored = d1 * np.array([1.0, -1.0])
    costs = _costs(bank, mirrored)
    assert costs["d2"] < 1e-6
    assert costs["d1"] > 5.0


def test_scale_is_corrected_only_within_its_band(paper_map: Map) -> None:
    bank = ReferenceBank.build(paper_map, 50)
    e1 = np.array(paper_map.directed_paths["e1"].geometry)
    assert _costs(bank, 1.04 * e1)["e1"] < 1e-6  # inside [0.95, 1.05]: free
    assert _costs(bank, 1.15 * e1)["e1"] > 1.0  # outside: the length difference counts


def _naive_cost(reference: np.ndarray, measured: np.ndarray, lo: float, hi: float) -> float:
    """Independent derivation: points as complex numbers; rotation and scale together are
    one complex factor w, the least-squares fit w = <z, r> / <z, z>; its size clipped to
    the band. Checked against a brute-force search over rotations that nothing fits better."""
    r = reference[:, 0] + 1j * reference[:, 1]
    z = measured[:, 0] + 1j * measured[:, 1]
    r, z = r - r.mean(), z - z.mean()
    w = np.vdot(z, r) / np.vdot(z, z)
    w = np.clip(abs(w), lo, hi) * np.exp(1j * np.angle(w))
    best = float(np.sum(np.abs(r - w * z) ** 2))
    for angle in np.linspace(-math.pi, math.pi, 721):
        for scale in (lo, 1.0, hi, abs(w)):
            assert float(np.sum(np.abs(r - scale * np.exp(1j * angle) * z) ** 2)) >= best - 1e-9
    return float(np.sum(np.abs(r - w * z)))


@pytest.mark.slow
def test_fast_costs_match_an_independent_alignment(paper_map: Map) -> None:
    bank = ReferenceBank.build(paper_map, 50)
    rng = np.random.default_rng(5)
    for _ in range(4):
        truth = paper_map.directed_paths[bank.names[int(rng.integers(len(bank.names)))]]
        noisy = _rigid(
            resample(truth.geometry, 50), rng.uniform(-3, 3), 4.0, -2.0, rng.uniform(0.9, 1.1)
        )
        noisy += rng.normal(0, 0.05, (50, 2))
        fast = match_costs(bank, noisy)
        for i, name in enumerate(bank.names):
            ref = resample(paper_map.directed_paths[name].geometry, 50)
            expected = _naive_cost(ref, resample(noisy, 50), 0.95, 1.05)
            assert fast[i] == pytest.approx(expected, rel=1e-9, abs=1e-9)


def test_bank_shares_identical_shapes_without_changing_costs() -> None:
    grid = map_from_document(generate_grid(4, 5, seed=2))
    bank = ReferenceBank.build(grid, 50)
    assert bank.shapes.shape[0] < len(bank.names) / 3  # straight paths of a length share one
    rng = np.random.default_rng(0)
    measured = resample(grid.directed_paths[bank.names[3]].geometry, 50) + rng.normal(
        0, 0.02, (50, 2)
    )
    fast = match_costs(bank, measured)
    for i in rng.choice(len(bank.names), 12, replace=False):
        single = ReferenceBank.build_single(grid.directed_paths[bank.names[i]].geometry, 50)
        assert fast[i] == pytest.approx(float(match_costs(single, measured)[0]), abs=1e-9)


@pytest.mark.parametrize("block", [1, 7, 100_000])
def test_a_bank_built_in_blocks_is_the_bank_of_all_paths_at_once(
    monkeypatch: pytest.MonkeyPatch, warehouse_map: Map, block: int
) -> None:
    # The bank is resampled in blocks to bound its memory on large maps; the blocks
    # (of mixed geometry sizes: the warehouse has corners) must not change one bit.
    grid = map_from_document(generate_grid(5, 6, seed=3))
    for built in (warehouse_map, grid):
        names = tuple(built.directed_paths)
        canon = np.stack(
            [canonical_shape(resample(built.directed_paths[n].geometry, 50)) for n in names]
        )
        lengths = np.array([built.directed_paths[n].length_m for n in names])
        whole = ReferenceBank.from_shapes(names, canon, lengths)
        monkeypatch.setattr(shape, "BUILD_BLOCK", block)
        blocked = ReferenceBank.build(built, 50)
        assert blocked.names == whole.names
        for field in ("shapes", "shape_of", "lengths_m", "x", "y", "by_length"):
            np.testing.assert_array_equal(getattr(blocked, field), getattr(whole, field))


def test_costs_are_finite_for_a_standing_robot(paper_map: Map) -> None:
    bank = ReferenceBank.build(paper_map, 50)
    costs = match_costs(bank, np.zeros((3, 2)))
    assert np.isfinite(costs).all() and (costs > 0).all()


def test_likelihood_floor_bounds_the_evidence() -> None:
    costs = np.array([0.1, 1.0, 50.0, math.inf])
    log_l = log_likelihoods(costs, 0.1, 2.0)
    assert np.isfinite(log_l).all()
    assert log_l[2] == log_l[3] == pytest.approx(-20.0)
    assert log_l[0] > log_l[1] > log_l[2]


def _segments(the_map: Map, count: int, points: int, seed: int) -> np.ndarray:
    """``count`` noisy, rigidly moved copies of random directed paths, ``points`` each."""
    rng = np.random.default_rng(seed)
    names = sorted(the_map.directed_paths)
    out = np.empty((count, points, 2))
    for k in range(count):
        truth = the_map.directed_paths[names[int(rng.integers(len(names)))]]
        ref = resample(truth.geometry, points)
        out[k] = _rigid(ref, rng.uniform(-3, 3), *rng.uniform(-5, 5, 2), rng.uniform(0.9, 1.1))
        out[k] += rng.normal(0, 0.03, (points, 2))
    out[0, 10:] = out[0, 10]  # a robot that stood still for most of the segment
    return out


@pytest.mark.parametrize("count", [1, 3, 9, 10, 40])
def test_a_batch_of_segments_costs_each_segment_alone(paper_map: Map, count: int) -> None:
    # Monte Carlo matches many segments at once (fewer and more segments than shapes
    # take different loops); each row must be bit for bit the segment alone.
    bank = ReferenceBank.build(paper_map, 50)
    segments = _segments(paper_map, count, 173, seed=count)
    batch = shape_costs_batch(bank, segments)
    assert batch.shape == (count, bank.shapes.shape[0])
    resampled = resample_batch(segments, 50)
    for k in range(count):
        np.testing.assert_array_equal(batch[k], shape_costs(bank, segments[k]))
        np.testing.assert_array_equal(resampled[k], resample(segments[k], 50))


def test_a_batch_against_a_large_bank_costs_each_segment_alone() -> None:
    grid = map_from_document(generate_grid(6, 6, seed=1))
    bank = ReferenceBank.build(grid, 50)
    segments = _segments(grid, 4, 60, seed=4)
    # Make the bank larger than the batch whichever way the grid came out.
    many = ReferenceBank.from_shapes(
        bank.names,
        bank.shapes[bank.shape_of] + np.arange(len(bank.names))[:, None, None] * 1e-6,
        bank.lengths_m,
    )
    assert many.shapes.shape[0] > 4
    batch = shape_costs_batch(many, segments)
    for k in range(4):
        np.testing.assert_array_equal(batch[k], shape_costs(many, segments[k]))


def test_a_non_finite_segment_costs_inf_without_touching_the_others(paper_map: Map) -> None:
    bank = ReferenceBank.build(paper_map, 50)
    segments = _segments(paper_map, 5, 80, seed=7)
    spoilt = segments.copy()
    spoilt[1, 30, 0] = math.nan
    spoilt[3, 5, 1] = math.inf
    batch = shape_costs_batch(bank, spoilt)
    assert np.isinf(batch[[1, 3]]).all()
    for k in (0, 2, 4):
        np.testing.assert_array_equal(batch[k], shape_costs(bank, segments[k]))


@settings(max_examples=80, deadline=None)
@given(
    seed=st.integers(0, 100_000),
    samples=st.integers(2, 300),
    rows=st.integers(2, 6),
    points=st.sampled_from([2, 3, 50]),
)
def test_one_polyline_resamples_as_it_does_in_a_batch(
    seed: int, samples: int, rows: int, points: int
) -> None:
    # A single segment takes np.interp, a batch the shifted search: the same numbers.
    rng = np.random.default_rng(seed)
    steps = rng.normal(0.0, 0.02, (rows, samples, 2))
    steps[rng.random((rows, samples)) < 0.3] = 0.0  # standing still now and then
    steps[0] *= rng.integers(0, 2)  # sometimes a robot that never moved
    polylines = np.cumsum(steps, axis=1) + rng.normal(0.0, 5.0, (rows, 1, 2))
    batch = resample_batch(polylines, points)
    for k in range(rows):
        np.testing.assert_array_equal(batch[k], resample(polylines[k], points))


def test_pair_costs_are_the_bank_costs_pair_by_pair() -> None:
    grid = map_from_document(generate_grid(5, 5, seed=2))
    bank = ReferenceBank.build(grid, 50)
    polylines = _segments(grid, 6, 90, seed=3)
    segments = Resampled.of(polylines[:, :, 0], polylines[:, :, 1], 50)
    every = resampled_costs(bank, segments)  # (K, U)
    rows, shapes = np.divmod(np.arange(every.size), every.shape[1])
    costs = pair_costs(bank, segments, segment_energies(segments), rows, shapes)
    np.testing.assert_allclose(costs, every.ravel(), rtol=1e-10, atol=1e-12)
    # A pair's cost does not depend on the other pairs asked with it.
    for k in range(6):
        alone = Resampled(segments.x[k : k + 1], segments.y[k : k + 1], segments.finite[k : k + 1])
        mine = rows == k
        np.testing.assert_array_equal(
            pair_costs(bank, alone, segment_energies(alone), rows[mine] * 0, shapes[mine]),
            costs[mine],
        )


def test_the_bank_sorts_its_paths_by_resampled_length() -> None:
    grid = map_from_document(generate_grid(4, 6, seed=5))
    bank = ReferenceBank.build(grid, 50)
    per_path = bank.shape_lengths_m[bank.shape_of]
    np.testing.assert_array_equal(bank.sorted_lengths_m, per_path[bank.by_length])
    assert np.all(np.diff(bank.sorted_lengths_m) >= 0)
    # A straight path's resampled length is its length (no corner to cut).
    straight = np.array([[0.0, 0.0], [2.5, 0.0]])
    resampled = resample(straight, 50)
    assert polyline_lengths(resampled[None, :, 0], resampled[None, :, 1])[0] == pytest.approx(2.5)

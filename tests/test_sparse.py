"""The sparse filter step against the dense step and the naive loops, its invariants,
and the dense path kept bit for bit."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from roomba_dsl.localize.bayes import Localizer, exit_rows, transition_arrays
from roomba_dsl.localize.profile import load_profile
from roomba_dsl.localize.shape import Resampled
from roomba_dsl.localize.sparse import (
    SparseBelief,
    SparseBeliefs,
    SparseParams,
    SparseTables,
    settle,
)
from roomba_dsl.map.generate import generate_grid
from roomba_dsl.map.load import load_map, map_from_document
from roomba_dsl.map.model import Action, Map
from roomba_dsl.sim.stripes import read_stripes
from roomba_dsl.sim.synthetic import actions_for_route, drive_route, kidnap_track, random_walk
from tests.naive_filter import naive_step

PROFILE = load_profile()
TOLERANCE = 0.02
"""The most a sparse step may differ from the dense step from the same belief, per
state (docs/localization.md: measured 0.8 % at most on 100x100 grid walks)."""
SMALL_MAPS = SparseParams(min_states=0, max_support_fraction=0.5)
"""Sparse steps on maps too small for the defaults to take them (tests only)."""


@lru_cache(maxsize=8)
def _grid(rows: int, cols: int, seed: int) -> Map:
    return map_from_document(generate_grid(rows, cols, seed=seed))


@lru_cache(maxsize=8)
def _localizer(rows: int, cols: int, seed: int, small: bool) -> Localizer:
    return Localizer.build(_grid(rows, cols, seed), PROFILE, SMALL_MAPS if small else None)


@dataclass(frozen=True)
class Walk:
    """A random walk from a known start, a kidnap, then another walk (the truth)."""

    start: str
    actions: tuple[Action | None, ...]
    samples: tuple[np.ndarray, ...]
    truth: tuple[str, ...]


def _walk(map_: Map, rng: np.random.Generator, steps: int = 8) -> Walk:
    names = list(map_.directed_paths)
    first = names[int(rng.integers(len(names)))]
    route, actions = random_walk(map_, first, steps, rng)
    trip, track = drive_route(map_, route, actions, rng, PROFILE)
    put_on = names[int(rng.integers(len(names)))]
    after, after_actions = random_walk(map_, put_on, steps, rng)
    track = kidnap_track(track, map_, put_on, rng)
    logged = (actions[1], *after_actions[1:])  # it believes it turned as told
    trip2, _ = drive_route(map_, after, logged, rng, PROFILE, track=track)
    segments = trip.segments + trip2.segments
    return Walk(
        first,
        tuple(s.action for s in segments),
        tuple(s.samples for s in segments),
        route + after,
    )


def _top_agrees(loc: Localizer, dense: np.ndarray, sparse: SparseBelief) -> None:
    """The most likely path and crossroad are the dense step's, unless the dense step
    itself has them within the tolerance of the runner-up."""
    ranked = loc.top(dense, 2)
    if ranked[0][1] - ranked[1][1] > 2 * TOLERANCE:
        assert loc.top(sparse, 1)[0][0] == ranked[0][0]
    ranked_c = loc.top_crossroads(dense, 2)
    if ranked_c[0][1] - ranked_c[1][1] > 2 * TOLERANCE:
        assert loc.top_crossroads(sparse, 1)[0][0] == ranked_c[0][0]


@pytest.mark.parametrize(
    ("rows", "cols", "seed", "small"),
    [(30, 30, 0, False), (12, 12, 1, True), (8, 10, 2, True), (6, 6, 3, True)],
)
def test_a_sparse_step_is_the_dense_step_from_the_same_belief(
    rows: int, cols: int, seed: int, small: bool
) -> None:
    loc = _localizer(rows, cols, seed, small)
    rng = np.random.default_rng(seed)
    sparse_steps = 0
    for _ in range(8):
        walk = _walk(_grid(rows, cols, seed), rng)
        belief = loc.initial_sparse(walk.start)
        for action, samples in zip(walk.actions, walk.samples, strict=True):
            estimate = loc.step(belief, action, samples)
            dense = loc.update(belief.dense(), action, samples)
            if not estimate.dense:
                sparse_steps += 1
                got = np.exp(estimate.belief.dense())
                np.testing.assert_allclose(got, np.exp(dense.log_belief), rtol=0, atol=TOLERANCE)
                assert got.sum() == pytest.approx(1.0, abs=1e-9)
                _top_agrees(loc, dense.log_belief, estimate.belief)
            belief = estimate.belief
    assert sparse_steps >= 20  # the comparison is not vacuous


@lru_cache(maxsize=2)
def _marked_grid(rows: int, cols: int, seed: int, marks: int) -> Map:
    """A generated grid with ``marks`` crossroads taped with 1 to 4 stripes (seeded)."""
    document = generate_grid(rows, cols, seed=seed)
    crossroads = {name: dict(value) for name, value in document["crossroads"].items()}
    rng = np.random.default_rng(seed)
    for name in rng.choice(sorted(crossroads), size=marks, replace=False).tolist():
        crossroads[name]["mark"] = int(rng.integers(1, 5))
    return map_from_document({**document, "crossroads": crossroads})


def test_a_sparse_step_reading_stripes_is_the_dense_step_from_the_same_belief() -> None:
    """On a map with marks, a robot that reads the stripes (the reading model's misses
    and miscounts) still steps sparse, with the dense step's posterior (its mark term:
    roomba_dsl.localize.marks) within the tolerance, and its top path."""
    map_ = _marked_grid(30, 30, 4, 120)
    loc = Localizer.build(map_, PROFILE)
    assert loc.has_marks and loc.sparse_limit > 0
    rng = np.random.default_rng(6)
    sparse_steps = read_marked = 0
    for _ in range(8):
        walk = _walk(map_, rng)
        belief = loc.initial_sparse(walk.start)
        for action, samples, truth in zip(walk.actions, walk.samples, walk.truth, strict=True):
            mark = map_.arrival_mark(truth)
            stripes = read_stripes(mark, PROFILE.marks, rng)
            estimate = loc.step(belief, action, samples, stripes=stripes)
            dense = loc.update(belief.dense(), action, samples, stripes=stripes)
            if not estimate.dense:
                sparse_steps += 1
                read_marked += mark > 0 and stripes > 0
                got = np.exp(estimate.belief.dense())
                np.testing.assert_allclose(got, np.exp(dense.log_belief), rtol=0, atol=TOLERANCE)
                assert got.sum() == pytest.approx(1.0, abs=1e-9)
                _top_agrees(loc, dense.log_belief, estimate.belief)
            belief = estimate.belief
    assert sparse_steps >= 60  # most steps stay sparse where stripes are read
    assert read_marked >= 10  # and the comparison covers stripes that say something


def test_a_sparse_step_is_the_naive_loops_from_the_same_belief() -> None:
    map_ = _grid(4, 4, 5)
    loc = _localizer(4, 4, 5, True)
    rng = np.random.default_rng(5)
    sparse_steps = 0
    for _ in range(3):
        walk = _walk(map_, rng, steps=5)
        belief = loc.initial_sparse(walk.start)
        for action, samples in zip(walk.actions, walk.samples, strict=True):
            estimate = loc.step(belief, action, samples)
            if not estimate.dense:
                sparse_steps += 1
                np.testing.assert_allclose(
                    np.exp(estimate.belief.dense()),
                    _naive(loc, map_, belief, action, samples),
                    rtol=0,
                    atol=TOLERANCE,
                )
            belief = estimate.belief
    assert sparse_steps >= 5


def test_dense_steps_are_the_dense_filter_bit_for_bit(paper_map: Map) -> None:
    """Below min_states every step is dense and is Localizer.update's, bit for bit; on a
    large map, so is every step from an unknown start while the belief stays dense (a
    dense step that hands back a support keeps its states' values)."""
    loc = Localizer.build(paper_map, PROFILE)
    route = ("d1", "c1", "f2", "b1", "e1", "b2", "c2", "a1", "e2", "a2", "d1", "d2")
    trip, _ = drive_route(
        paper_map, route, actions_for_route(paper_map, route), np.random.default_rng(4), PROFILE
    )
    cases = [(loc, trip.segments)]
    grid_loc = _localizer(30, 30, 0, False)
    walk = _walk(_grid(30, 30, 0), np.random.default_rng(9))
    grid_trip = tuple(zip(walk.actions, walk.samples, strict=True))
    cases.append((grid_loc, tuple(_Seg(a, s) for a, s in grid_trip)))
    for localizer, segments in cases:
        sparse, dense = localizer.initial_sparse(), localizer.initial()
        for segment in segments:
            step = localizer.step(sparse, segment.action, segment.samples)
            alone = localizer.update(dense, segment.action, segment.samples)
            assert step.dense
            np.testing.assert_array_equal(step.belief.log_p, alone.log_belief[step.belief.states])
            assert step.log_evidence == alone.log_evidence or (
                math.isinf(step.log_evidence) and step.log_evidence == alone.log_evidence
            )
            assert step.entropy_fraction == alone.entropy_fraction
            assert (step.lost, step.unmatched, step.reset) == (
                alone.lost,
                alone.unmatched,
                alone.reset,
            )
            if not step.belief.is_dense:
                break  # from here on its input is the support, not the dense belief
            sparse, dense = step.belief, alone.log_belief
        else:
            assert localizer is loc  # the paper map never steps sparse


def _naive(  # type: ignore[no-untyped-def]
    loc: Localizer, map_: Map, belief: SparseBelief, action, samples, edge=None
) -> np.ndarray:
    """The naive loops' step from ``belief`` (dense), with the map's likelihoods."""
    lik = np.exp(loc.measure(samples).log_likelihood)
    naive = naive_step(
        map_,
        dict(zip(loc.names, np.exp(belief.dense()), strict=True)),
        action,
        dict(zip(loc.names, lik, strict=True)),
        PROFILE.localization.kidnap_p,
        edge,
    )
    return np.array([naive[n] for n in loc.names])


@dataclass(frozen=True)
class _Seg:
    action: Action | None
    samples: np.ndarray


def _turn_factor(loc: Localizer, strength: float):  # type: ignore[no-untyped-def]
    """A per-edge log factor that depends on the transition (as turn evidence does)."""
    table = np.log1p(strength * np.sin(np.arange(loc.size) * 0.7) ** 2)

    def factor(trial: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        return table[src] - table[dst] + 0.1 * trial

    return factor


@pytest.mark.parametrize("with_factor", [False, True])
def test_a_batch_of_sparse_steps_is_each_step_alone(with_factor: bool) -> None:
    loc = _localizer(12, 12, 1, True)
    map_ = _grid(12, 12, 1)
    rng = np.random.default_rng(3)
    walks = [_walk(map_, rng, steps=6) for _ in range(6)]
    factor = _turn_factor(loc, 0.5) if with_factor else None
    # Some trials start unknown (dense first), some known (sparse at once).
    beliefs = [loc.initial_sparse(w.start if k % 2 else None) for k, w in enumerate(walks)]
    singles = list(beliefs)
    for step in range(len(walks[0].actions)):
        actions = [w.actions[step] if (step + k) % 3 else None for k, w in enumerate(walks)]
        parts = [
            Resampled.of(w.samples[step][None, :, 1], w.samples[step][None, :, 2], loc.bank.points)
            for w in walks
        ]
        batch = loc.step_batch(
            SparseBeliefs.of(beliefs), actions, Resampled.concatenate(parts), factor
        )
        for k, walk in enumerate(walks):
            alone_factor = None if factor is None else _shifted(factor, k)
            alone = loc.step(singles[k], actions[k], walk.samples[step], alone_factor)
            row = batch.row(k)
            np.testing.assert_array_equal(row.belief.states, alone.belief.states)
            np.testing.assert_array_equal(row.belief.log_p, alone.belief.log_p)
            assert row.belief.log_floor == alone.belief.log_floor or (
                math.isinf(alone.belief.log_floor) and row.belief.log_floor < 0
            )
            assert row.log_evidence == alone.log_evidence
            assert row.entropy_fraction == alone.entropy_fraction
            assert row.dense == alone.dense
            singles[k] = alone.belief
        beliefs = [batch.row(k).belief for k in range(len(walks))]
        state, p_state, crossroad, p_crossroad = loc.best_sparse(batch.beliefs)
        for k in range(len(walks)):  # what the Monte Carlo reads is what a trial alone reads
            assert loc.top(beliefs[k], 1) == ((loc.names[state[k]], float(p_state[k])),)
            assert loc.top_crossroads(beliefs[k], 1) == (
                (loc.crossroads[crossroad[k]], float(p_crossroad[k])),
            )


def _shifted(factor, k: int):  # type: ignore[no-untyped-def]
    """``factor`` for a trial alone that is trial ``k`` of the batch."""
    return lambda trial, src, dst: factor(trial + k, src, dst)


def test_a_zero_edge_factor_changes_nothing_and_a_factor_is_the_naive_loops() -> None:
    map_ = _grid(4, 4, 5)
    loc = _localizer(4, 4, 5, True)
    walk = _walk(map_, np.random.default_rng(8), steps=5)
    factor = _turn_factor(loc, 2.0)
    belief = loc.initial_sparse(walk.start)
    for action, samples in zip(walk.actions, walk.samples, strict=True):
        zero = loc.step(belief, action, samples, lambda t, s, d: np.zeros(s.shape))
        plain = loc.step(belief, action, samples)
        np.testing.assert_array_equal(zero.belief.log_p, plain.belief.log_p)
        weighted = loc.step(belief, action, samples, factor)

        def edge(before: str, after: str) -> float:
            at = (np.zeros(1, int), np.array([loc.index[before]]), np.array([loc.index[after]]))
            return math.exp(float(factor(*at)[0]))

        expected = _naive(loc, map_, belief, action, samples, edge)
        np.testing.assert_allclose(
            np.exp(weighted.belief.dense()), expected, rtol=0, atol=TOLERANCE
        )
        if weighted.dense:  # the dense step's numbers, on the states it keeps
            kept = weighted.belief.states
            np.testing.assert_allclose(
                np.exp(weighted.belief.log_p), expected[kept], rtol=1e-9, atol=1e-15
            )
        belief = weighted.belief


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    support=st.integers(1, 12),
    floor=st.sampled_from([None, 1e-9, 1e-4, 0.04]),
    action=st.sampled_from([None, *Action]),
)
def test_sparse_steps_keep_beliefs_normalised_sorted_and_finite(
    seed: int, support: int, floor: float | None, action: Action | None
) -> None:
    map_ = _grid(6, 6, 3)
    loc = _localizer(6, 6, 3, True)
    rng = np.random.default_rng(seed)
    states = np.sort(rng.choice(loc.size, size=support, replace=False))
    p = rng.dirichlet(np.full(support, 0.5))
    floor_mass = 0.0 if floor is None else floor
    log_floor = -math.inf if floor is None else math.log(floor / (loc.size - support))
    with np.errstate(divide="ignore"):
        log_p = np.log(p * (1.0 - floor_mass))
    log_p = np.maximum(log_p, -700.0)  # no state at probability 0 (sparse steps never make one)
    belief = SparseBelief(loc.size, states.astype(np.intp), log_p, log_floor)
    name = loc.names[int(rng.integers(loc.size))]
    trip, _ = drive_route(map_, [name], [None], rng, PROFILE)
    estimate = loc.step(belief, action, trip.segments[0].samples)
    out = estimate.belief
    total = np.exp(out.log_p).sum() + (loc.size - out.states.shape[0]) * math.exp(out.log_floor)
    assert total == pytest.approx(1.0, abs=1e-9)
    assert np.all(np.diff(out.states) > 0)
    assert np.isfinite(out.log_p).all() and not math.isnan(out.log_floor)
    assert 0.0 <= estimate.entropy_fraction <= 1.0 + 1e-9
    assert math.isfinite(estimate.log_evidence)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), support=st.integers(1, 40), ties=st.booleans())
def test_reading_a_sparse_belief_is_reading_it_dense(seed: int, support: int, ties: bool) -> None:
    loc = _localizer(6, 6, 3, True)
    rng = np.random.default_rng(seed)
    states = np.sort(rng.choice(loc.size, size=support, replace=False))
    weights = rng.choice([1.0, 2.0], size=support) if ties else rng.random(support)
    floor_p = float(rng.choice([0.0, weights.min() * 0.5, weights.max() * 2.0]))
    total = weights.sum() + floor_p * (loc.size - support)
    with np.errstate(divide="ignore"):
        log_floor = math.log(floor_p / total) if floor_p else -math.inf
    belief = SparseBelief(loc.size, states.astype(np.intp), np.log(weights / total), log_floor)
    dense = belief.dense()
    p_paths = dict(zip(loc.names, loc.probabilities(dense), strict=True))
    p_crossroads = dict(zip(loc.crossroads, loc.crossroad_probabilities(dense), strict=True))
    for k in (1, 3, 10):
        for got, want, p_of in (
            (loc.top(belief, k), loc.top(dense, k), p_paths),
            (loc.top_crossroads(belief, k), loc.top_crossroads(dense, k), p_crossroads),
        ):
            # The dense top-k values, each with a name that has it (exact ties may
            # order differently: sums in another order differ in the last bit).
            np.testing.assert_allclose([p for _, p in got], [p for _, p in want], rtol=1e-12)
            for name, p in got:
                assert p_of[name] == pytest.approx(p, rel=1e-12)
            for i, (name, p) in enumerate(want):
                if _clear(sorted(p_of.values(), reverse=True), p):
                    assert got[i][0] == name
    state, p_state, crossroad, p_crossroad = loc.best_sparse(SparseBeliefs.of([belief]))
    want_state, want_p, want_c, want_pc = loc.best_batch(dense[None])
    np.testing.assert_allclose([p_state[0], p_crossroad[0]], [want_p[0], want_pc[0]], rtol=1e-12)
    assert p_paths[loc.names[state[0]]] == pytest.approx(want_p[0], rel=1e-12)
    assert p_crossroads[loc.crossroads[crossroad[0]]] == pytest.approx(want_pc[0], rel=1e-12)
    if _clear(sorted(p_paths.values(), reverse=True), float(want_p[0])):
        assert state[0] == want_state[0]
    if _clear(sorted(p_crossroads.values(), reverse=True), float(want_pc[0])):
        assert crossroad[0] == want_c[0]


def _clear(values: list[float], p: float) -> bool:
    """No other value is within 1e-12 of ``p`` (its rank does not hang on rounding)."""
    return sum(abs(v - p) <= 1e-12 * max(p, 1e-300) for v in values) == 1


def test_handing_a_dense_posterior_back_folds_at_most_the_budget() -> None:
    rng = np.random.default_rng(2)
    n = 500
    prior = np.log(rng.dirichlet(np.full(n, 0.05)) * 0.98 + 0.02 / n)
    posterior = prior + rng.normal(0.0, 3.0, n)
    posterior -= np.log(np.exp(posterior).sum())
    kidnap_log = math.log(0.02 / n)
    params = SparseParams()
    settled = settle(posterior, prior, kidnap_log, 400, params)
    assert not settled.is_dense
    history = np.exp(posterior) * (1.0 - np.exp(kidnap_log - prior))
    folded = np.ones(n, dtype=bool)
    folded[settled.states] = False
    assert history[folded].sum() <= params.settle_mass
    assert np.exp(posterior[folded]).max() <= params.prune_mass
    np.testing.assert_array_equal(settled.log_p, posterior[settled.states])
    total = np.exp(settled.log_p).sum() + (n - settled.states.shape[0]) * math.exp(
        settled.log_floor
    )
    assert total == pytest.approx(1.0, abs=1e-12)
    # No support of at most 10 states holds all but 2 % of the history: stays dense.
    assert settle(posterior, prior, kidnap_log, 10, params).is_dense


def _mean_ci(values: list[float]) -> tuple[float, float]:
    x = np.asarray(values, dtype=float)
    return float(x.mean()), float(1.96 * x.std(ddof=1) / math.sqrt(x.shape[0]))


def test_sparse_runs_have_the_dense_runs_statistics() -> None:
    """Whole runs (the sparse filter follows its own beliefs): mean p(true path) and how
    often the top path is the true one, localized (steps 3-7) and after a kidnap."""
    map_, loc = _grid(30, 30, 0), _localizer(30, 30, 0, False)
    rng = np.random.default_rng(11)
    found: dict[str, dict[str, list[float]]] = {
        mode: {"p_true": [], "top_true": []} for mode in ("dense", "sparse")
    }
    sparse_steps = 0
    for _ in range(40):
        walk = _walk(map_, rng)
        dense, sparse = loc.initial(walk.start), loc.initial_sparse(walk.start)
        for k, (action, samples) in enumerate(zip(walk.actions, walk.samples, strict=True)):
            dense = loc.update(dense, action, samples).log_belief
            step = loc.step(sparse, action, samples)
            sparse, sparse_steps = step.belief, sparse_steps + (not step.dense)
            if k < 3:
                continue
            truth = loc.index[walk.truth[k]]
            for mode, values in (("dense", dense), ("sparse", sparse.dense())):
                found[mode]["p_true"].append(math.exp(values[truth]))
                found[mode]["top_true"].append(float(np.argmax(values) == truth))
    assert sparse_steps > 200
    for statistic in ("p_true", "top_true"):
        mean_d, half_d = _mean_ci(found["dense"][statistic])
        mean_s, _ = _mean_ci(found["sparse"][statistic])
        assert abs(mean_s - mean_d) < half_d, statistic


@pytest.mark.parametrize(
    "path",
    sorted(Path("maps").glob("*.yaml")) + sorted(Path("tests/data/maps/lookalikes").glob("*.yaml")),
    ids=lambda p: p.stem,
)
def test_forward_tables_from_the_exits_are_the_ones_from_the_reverse_tables(path: Path) -> None:
    the_map = load_map(str(path))
    _forward_tables_agree(the_map)


def test_forward_tables_from_the_exits_agree_on_a_generated_grid() -> None:
    _forward_tables_agree(_marked_grid(12, 9, 3, 20))


def _forward_tables_agree(the_map: Map) -> None:
    names = tuple(the_map.directed_paths)
    reverse = SparseTables.build(*transition_arrays(the_map, names))
    direct = SparseTables.from_exits(exit_rows(the_map, names), len(names))
    for field in ("dst", "prob", "inflow_max"):
        expected, got = getattr(reverse, field), getattr(direct, field)
        assert got.dtype == expected.dtype and np.array_equal(got, expected), field

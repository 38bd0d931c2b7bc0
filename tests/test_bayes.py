"""The Bayes filter against an independent naive implementation, and its invariants."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from roomba_dsl.localize.bayes import (
    Localizer,
    Measurements,
    correct,
    correct_rows,
    entropy_fraction,
    normalize,
    predict,
    turn_weighted,
    with_turn_evidence,
)
from roomba_dsl.localize.profile import load_profile, profile_from_values
from roomba_dsl.map.generate import generate_grid
from roomba_dsl.map.load import map_from_document
from roomba_dsl.map.model import Action, Map
from roomba_dsl.sim.synthetic import actions_for_route, drive_route, kidnap_track
from tests.naive_filter import naive_step

PROFILE = load_profile()
ACTIONS = tuple(Action)


@lru_cache(maxsize=32)
def _grid(rows: int, cols: int, seed: int) -> Map:
    return map_from_document(generate_grid(rows, cols, seed=seed))


@settings(max_examples=40, deadline=None)
@given(
    shape=st.sampled_from([(1, 2), (1, 4), (2, 2), (2, 3), (3, 3), (3, 4)]),
    seed=st.integers(0, 5),
    kidnap_p=st.sampled_from([0.0, 0.02, 0.3]),
    data=st.data(),
)
def test_filter_matches_the_naive_loops_on_random_maps(
    shape: tuple[int, int], seed: int, kidnap_p: float, data: st.DataObject
) -> None:
    map_ = _grid(*shape, seed)
    loc = Localizer.build(map_, PROFILE)
    rng = np.random.default_rng(seed)
    steps = data.draw(st.lists(st.sampled_from([None, *ACTIONS]), min_size=1, max_size=8))
    log_b = loc.uniform()
    naive = {name: 1.0 / loc.size for name in loc.names}
    for action in steps:
        log_lik = rng.uniform(-8.0, 0.0, loc.size)
        prior = log_b if action is None else predict(log_b, loc.transitions[action], kidnap_p)
        log_b, _, reset = correct(prior, log_lik)
        naive = naive_step(
            map_, naive, action, dict(zip(loc.names, np.exp(log_lik), strict=True)), kidnap_p
        )
        assert not reset
        np.testing.assert_allclose(
            np.exp(log_b), [naive[n] for n in loc.names], rtol=1e-9, atol=1e-12
        )


def test_filter_matches_the_naive_loops_with_real_segments(paper_map: Map) -> None:
    loc = Localizer.build(paper_map, PROFILE)
    route = ("d1", "c1", "f2", "b1", "e1", "b2")
    trip, _ = drive_route(
        paper_map, route, actions_for_route(paper_map, route), np.random.default_rng(2), PROFILE
    )
    log_b = loc.initial()
    naive = {n: 1.0 / loc.size for n in loc.names}
    for segment in trip.segments:
        measured = loc.measure(segment.samples)
        log_b = loc.update(log_b, segment.action, segment.samples).log_belief
        lik = dict(
            zip(
                loc.names,
                np.exp(measured.log_likelihood - measured.log_likelihood.max()),
                strict=True,
            )
        )
        naive = naive_step(paper_map, naive, segment.action, lik, PROFILE.localization.kidnap_p)
        np.testing.assert_allclose(
            loc.probabilities(log_b), [naive[n] for n in loc.names], rtol=1e-7, atol=1e-12
        )


def test_belief_stays_normalised_and_finite_over_thousands_of_steps(paper_map: Map) -> None:
    loc = Localizer.build(paper_map, PROFILE)
    rng = np.random.default_rng(0)
    log_b = loc.uniform()
    for step in range(3000):
        # Extreme, spiky and all-tiny likelihoods in turn.
        kind = step % 3
        if kind == 0:
            log_lik = rng.uniform(-5000.0, 0.0, loc.size)
        elif kind == 1:
            log_lik = np.full(loc.size, -1e6) + rng.uniform(0, 1e-3, loc.size)
        else:
            log_lik = np.where(rng.random(loc.size) < 0.1, 0.0, -700.0)
        prior = loc.predict(log_b, ACTIONS[step % 4])
        log_b, evidence, _ = correct(prior, log_lik)
        assert np.isfinite(log_b).all()
        assert math.isclose(float(np.exp(log_b).sum()), 1.0, rel_tol=1e-9)
        assert math.isfinite(evidence)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-1e300, 1e300), min_size=2, max_size=30))
def test_normalize_never_overflows(values: list[float]) -> None:
    out, total = normalize(np.array(values))
    assert math.isfinite(total)
    assert math.isclose(float(np.exp(out).sum()), 1.0, rel_tol=1e-9)


def test_a_segment_that_matches_nothing_is_reported_and_harmless(paper_map: Map) -> None:
    loc = Localizer.build(paper_map, PROFILE)
    prior = loc.predict(loc.initial("d1"), Action.FORWARD)
    zigzag = np.column_stack(
        [np.zeros(40), np.arange(40) * 0.3, np.tile([0.0, 2.0], 20), np.zeros(40)]
    )
    estimate = loc.correct(prior, loc.measure(zigzag))
    assert estimate.unmatched
    assert not estimate.reset
    # Every path sits on the floor: the belief is the prediction, unchanged.
    np.testing.assert_allclose(estimate.log_belief, prior, atol=1e-9)


def test_non_finite_samples_do_not_poison_the_belief(paper_map: Map) -> None:
    loc = Localizer.build(paper_map, PROFILE)
    bad = np.array([[0.0, 0.0, 0.0, 0.0], [1.0, math.nan, 1.0, 0.0], [2.0, 1.0, 1.0, 0.0]])
    estimate = loc.update(loc.uniform(), Action.LEFT, bad)
    assert estimate.unmatched
    assert np.isfinite(estimate.log_belief).all()


def test_a_contradicted_prior_resets_to_the_likelihood() -> None:
    # kidnap_p = 0 and a prior that rules out the only state the measurement allows.
    log_prior = np.array([0.0, -math.inf, -math.inf])
    log_lik = np.array([-math.inf, 0.0, -1.0])
    posterior, evidence, reset = correct(log_prior, log_lik)
    assert reset and evidence == -math.inf
    assert np.argmax(posterior) == 1
    assert math.isclose(float(np.exp(posterior).sum()), 1.0)


def test_predict_from_no_belief_starts_over(paper_map: Map) -> None:
    loc = Localizer.build(paper_map, PROFILE)
    prior = loc.predict(np.full(loc.size, -math.inf), Action.BACK)
    np.testing.assert_allclose(prior, loc.uniform())


def test_lost_is_a_flat_belief(paper_map: Map) -> None:
    loc = Localizer.build(paper_map, PROFILE)
    assert entropy_fraction(loc.uniform()) == pytest.approx(1.0)
    assert entropy_fraction(loc.initial("a1")) == 0.0
    flat = loc.correct(loc.uniform(), loc.measure(np.zeros((2, 4))))
    assert flat.lost
    route = ("a1", "e2", "b2")
    trip, _ = drive_route(
        paper_map, route, actions_for_route(paper_map, route), np.random.default_rng(0), PROFILE
    )
    log_b = loc.uniform()
    for seg in trip.segments:
        estimate = loc.update(log_b, seg.action, seg.samples)
        log_b = estimate.log_belief
    assert not estimate.lost


def test_start_beliefs(paper_map: Map) -> None:
    loc = Localizer.build(paper_map, PROFILE)
    at_b = loc.probabilities(loc.initial("B"))
    assert {loc.names[i] for i in np.flatnonzero(at_b)} == {
        dp.name for dp in paper_map.departing("B")
    }
    assert loc.top(loc.initial("workstation"), 4)[0][1] == pytest.approx(
        0.25
    )  # station C: 4 branches
    assert loc.top(loc.initial("c2"), 1) == (("c2", 1.0),)
    assert loc.initial_sparse("c2").states.tolist() == [loc.index["c2"]]
    assert loc.is_start("c2") and loc.is_start("B") and loc.is_start("workstation")
    assert not loc.is_start("nowhere")
    with pytest.raises(KeyError):
        loc.initial("nowhere")
    with pytest.raises(KeyError):
        loc.initial_sparse("nowhere")


def test_crossroad_belief_sums_the_paths_arriving_there(paper_map: Map) -> None:
    loc = Localizer.build(paper_map, PROFILE)
    rng = np.random.default_rng(1)
    log_b, _ = normalize(rng.normal(0, 3, loc.size))
    p = loc.probabilities(log_b)
    by_crossroad = dict(zip(loc.crossroads, loc.crossroad_probabilities(log_b), strict=True))
    for crossroad in paper_map.crossroads:
        expected = sum(p[loc.index[dp.name]] for dp in paper_map.arriving(crossroad))
        assert by_crossroad[crossroad] == pytest.approx(expected)
    top = loc.top(log_b, 3)
    assert [q for _, q in top] == sorted((q for _, q in top), reverse=True)
    assert top[0][0] == loc.names[int(np.argmax(p))]
    assert loc.top_crossroads(log_b, 1)[0][0] == max(by_crossroad, key=lambda c: by_crossroad[c])


TABLE3 = ("d1", "c1", "f2", "b1", "e1", "b2", "c2", "a1", "e2", "a2", "d1", "d2")


def test_the_papers_run_is_localized_from_step_two(paper_map: Map) -> None:
    # Paper Table 3 with the calibrated noise: the true path is the most likely one at
    # every step from step 2 on (benchmarks/paper_run.py reports the full statistics).
    loc = Localizer.build(paper_map, PROFILE)
    actions = actions_for_route(paper_map, TABLE3)
    p_true = []
    for seed in range(30):
        trip, _ = drive_route(paper_map, TABLE3, actions, np.random.default_rng(seed), PROFILE)
        log_b = loc.uniform()
        row = []
        for seg, truth in zip(trip.segments, trip.truth, strict=True):
            log_b = loc.update(log_b, seg.action, seg.samples).log_belief
            assert seg is trip.segments[0] or loc.top(log_b)[0][0] == truth
            row.append(loc.probabilities(log_b)[loc.index[truth]])
        p_true.append(row)
    assert float(np.mean(np.array(p_true)[:, 1:])) >= 0.95


def test_a_kidnapped_robot_is_found_again(paper_map: Map) -> None:
    loc = Localizer.build(paper_map, PROFILE)
    found_within = []
    for seed in range(40):
        rng = np.random.default_rng(seed)
        before = ("a1", "e2", "b2", "f2")
        trip, track = drive_route(
            paper_map, before, actions_for_route(paper_map, before), rng, PROFILE
        )
        log_b = loc.uniform()
        for seg in trip.segments:
            log_b = loc.update(log_b, seg.action, seg.samples).log_belief
        after = ("a2", "d1", "c1", "f1", "b1", "e2")  # put down at B, driving a2 next
        track = kidnap_track(track, paper_map, after[0], rng)
        acts = actions_for_route(paper_map, after)
        trip2, _ = drive_route(
            paper_map, after, (Action.FORWARD, *acts[1:]), rng, PROFILE, track=track
        )
        steps = None
        for k, (seg, truth) in enumerate(zip(trip2.segments, trip2.truth, strict=True), start=1):
            log_b = loc.update(log_b, seg.action, seg.samples).log_belief
            if steps is None and loc.top(log_b)[0][0] == truth:
                steps = k
            elif steps is not None and loc.top(log_b)[0][0] != truth:
                steps = None  # lost it again: count from the last recovery
        found_within.append(steps if steps is not None else 99)
    assert np.mean(np.array(found_within) <= 3) >= 0.95


def test_kidnap_probability_is_what_lets_it_recover(paper_map: Map) -> None:
    # The same kidnap without the mixture: the filter sticks with the wrong story longer.
    stubborn = Localizer.build(
        paper_map, profile_from_values("no-kidnap", {"localization": {"kidnap_p": 0.0}})
    )
    normal = Localizer.build(paper_map, PROFILE)
    rng = np.random.default_rng(11)
    before = ("a1", "e2", "b2", "f2")
    trip, track = drive_route(paper_map, before, actions_for_route(paper_map, before), rng, PROFILE)
    after = ("d1", "d1", "c1")
    track = kidnap_track(track, paper_map, "d1", rng)
    acts = actions_for_route(paper_map, after)
    trip2, _ = drive_route(paper_map, after, (Action.FORWARD, *acts[1:]), rng, PROFILE, track=track)
    p_true = {}
    for name, loc in (("stubborn", stubborn), ("normal", normal)):
        log_b = loc.uniform()
        for seg in trip.segments + trip2.segments[:1]:
            log_b = loc.update(log_b, seg.action, seg.samples).log_belief
        p_true[name] = float(loc.probabilities(log_b)[loc.index["d1"]])
    assert p_true["normal"] > 0.5 > p_true["stubborn"]


# -- batched forms (Monte Carlo trials in lock step) --------------------------------------


def _naive_transitions(
    map_: Map, names: tuple[str, ...], action: Action
) -> set[tuple[int, int, float]]:
    """(dst, src, p) of every transition, path by path from Map.exits."""
    index = {name: i for i, name in enumerate(names)}
    return {
        (index[ex.depart_on.name], i, ex.p)
        for i, name in enumerate(names)
        for ex in map_.exits(name, action)
        if ex.p > 0.0
    }


@pytest.mark.parametrize("which", ["paper", "warehouse", "grid"])
def test_transition_tables_are_what_map_exits_says_path_by_path(
    which: str, paper_map: Map, warehouse_map: Map
) -> None:
    # The build asks the map once per kind of crossroad and carries the answer by
    # branch; the warehouse has a crossroad with its own reliability table.
    map_ = {"paper": paper_map, "warehouse": warehouse_map}.get(which) or _grid(5, 7, 3)
    loc = Localizer.build(map_, PROFILE)
    for action in ACTIONS:
        table = loc.transitions[action]
        built = {
            (q, int(table.src[q, w]), float(table.prob[q, w]))
            for q in range(loc.size)
            for w in range(table.src.shape[1])
            if table.prob[q, w] > 0.0
        }
        assert built == _naive_transitions(map_, loc.names, action)
        for q in range(loc.size):  # sources in state order within a row, padding after
            real = table.prob[q] > 0.0
            assert list(table.src[q][real]) == sorted(table.src[q][real])
            assert not (np.diff(real.astype(int)) > 0).any()


@settings(max_examples=40, deadline=None)
@given(
    shape=st.sampled_from([(1, 2), (2, 2), (2, 3), (3, 4)]),
    seed=st.integers(0, 5),
    kidnap_p=st.sampled_from([0.0, 0.02, 0.3]),
    data=st.data(),
)
def test_batched_predict_and_correct_give_normalised_finite_rows_each_as_alone(
    shape: tuple[int, int], seed: int, kidnap_p: float, data: st.DataObject
) -> None:
    map_ = _grid(*shape, seed)
    loc = Localizer.build(map_, profile_from_values("k", {"localization": {"kidnap_p": kidnap_p}}))
    rows = data.draw(st.integers(1, 6))
    rng = np.random.default_rng(seed)
    beliefs = np.empty((rows, loc.size))
    for k in range(rows):  # normalised beliefs, some with impossible states
        raw = rng.normal(0, 20, loc.size)
        raw[rng.random(loc.size) < 0.3] = -math.inf
        raw[rng.integers(loc.size)] = 0.0
        beliefs[k] = normalize(raw)[0]
    actions = data.draw(st.lists(st.sampled_from(ACTIONS), min_size=rows, max_size=rows))
    log_lik = rng.uniform(-2000.0, 0.0, (rows, loc.size))
    log_lik[rng.random((rows, loc.size)) < 0.2] = -math.inf
    priors = loc.predict_batch(beliefs, actions)
    posteriors, evidence, _ = correct_rows(priors, log_lik)
    assert not np.isnan(priors).any() and not np.isnan(posteriors).any()
    np.testing.assert_allclose(np.exp(priors).sum(axis=1), 1.0, rtol=1e-9)
    np.testing.assert_allclose(np.exp(posteriors).sum(axis=1), 1.0, rtol=1e-9)
    assert np.isfinite(posteriors.max(axis=1)).all()
    for k in range(rows):
        alone = loc.predict(beliefs[k], actions[k])
        np.testing.assert_array_equal(priors[k], alone)
        posterior, ev, _ = correct(alone, log_lik[k])
        np.testing.assert_array_equal(posteriors[k], posterior)
        assert evidence[k] == ev or (math.isinf(ev) and evidence[k] == ev)


def test_a_batch_of_filter_steps_is_each_step_alone(paper_map: Map) -> None:
    loc = Localizer.build(paper_map, PROFILE)
    route = ("d1", "c1", "f2", "b1", "e1", "b2", "c2")
    actions = actions_for_route(paper_map, route)
    trips = [
        drive_route(paper_map, route, actions, np.random.default_rng(s), PROFILE)[0]
        for s in range(6)
    ]
    beliefs = np.tile(loc.uniform(), (len(trips), 1))
    singles = [loc.uniform() for _ in trips]
    for step, action in enumerate(actions):
        # Segments of one step have different sample counts: measured apart, joined.
        parts = [loc.measure_batch(t.segments[step].samples[None, :, 1:3]) for t in trips]
        moved = (
            [action if k % 2 == 0 else None for k in range(len(trips))]
            if step
            else [None] * len(trips)
        )
        batch = loc.advance_batch(beliefs, moved, Measurements.concatenate(parts))
        for k, trip in enumerate(trips):
            alone = loc.update(singles[k], moved[k], trip.segments[step].samples)
            np.testing.assert_array_equal(batch.log_belief[k], alone.log_belief)
            assert batch.row(k).lost == alone.lost and batch.row(k).unmatched == alone.unmatched
            singles[k] = alone.log_belief
        beliefs = batch.log_belief
        state, p_state, crossroad, p_crossroad = loc.best_batch(beliefs)
        for k in range(len(trips)):
            assert loc.top(beliefs[k], 1) == ((loc.names[state[k]], float(p_state[k])),)
            assert loc.top_crossroads(beliefs[k], 1) == (
                (loc.crossroads[crossroad[k]], float(p_crossroad[k])),
            )


def test_ties_go_to_map_order(paper_map: Map) -> None:
    loc = Localizer.build(paper_map, PROFILE)
    assert [name for name, _ in loc.top(loc.uniform(), 3)] == list(loc.names[:3])
    two = np.full(loc.size, -math.inf)
    two[[7, 2]] = math.log(0.5)
    assert [name for name, _ in loc.top(two, 1)] == [loc.names[2]]
    state, _, _, _ = loc.best_batch(np.stack([loc.uniform(), two]))
    assert list(state) == [0, 2]


def naive_turn_step(
    map_: Map,
    loc: Localizer,
    belief: dict[str, float],
    action: Action,
    rotation_rad: float,
    likelihood: dict[str, float],
    kidnap_p: float,
) -> dict[str, float]:
    """Eq. 7-9 with turn evidence, in loops: each source's turn probabilities weighted by
    p(rotation | that turn's nominal rotation), renormalised over the source's turns."""
    names = list(map_.directed_paths)
    where = {name: i for i, name in enumerate(loc.turn_geometry.names)}

    def turn_weight(before: str, after: str) -> float:
        nominal = loc.turn_geometry.nominal_rad(np.array([where[before]]), np.array([where[after]]))
        return float(np.exp(loc.rotation.log_likelihood(rotation_rad, nominal))[0])

    prior = dict.fromkeys(names, 0.0)
    for before in names:
        weights = {a: map_.p_turn(before, action, a) * turn_weight(before, a) for a in names}
        total = sum(weights.values())
        for after in names:
            if total > 0.0:
                prior[after] += weights[after] / total * belief[before]
    total_before = sum(belief.values())
    prior = {
        name: (1.0 - kidnap_p) * p + kidnap_p * total_before / len(names)
        for name, p in prior.items()
    }
    posterior = {name: p * likelihood[name] for name, p in prior.items()}
    eta = 1.0 / sum(posterior.values())
    return {name: p * eta for name, p in posterior.items()}


@settings(max_examples=25, deadline=None)
@given(
    shape=st.sampled_from([(1, 2), (2, 2), (2, 3), (3, 3)]),
    seed=st.integers(0, 5),
    kidnap_p=st.sampled_from([0.0, 0.02]),
    data=st.data(),
)
def test_turn_evidence_matches_the_naive_loops_on_random_maps(
    shape: tuple[int, int], seed: int, kidnap_p: float, data: st.DataObject
) -> None:
    map_ = _grid(*shape, seed)
    loc = Localizer.build(map_, profile_from_values("k", {"localization": {"kidnap_p": kidnap_p}}))
    rng = np.random.default_rng(seed)
    steps = data.draw(st.lists(st.sampled_from(ACTIONS), min_size=1, max_size=6))
    log_b = loc.uniform()
    naive = {name: 1.0 / loc.size for name in loc.names}
    for action in steps:
        rotation = float(rng.uniform(-math.pi, math.pi))
        log_lik = rng.uniform(-8.0, 0.0, loc.size)
        prior = loc.predict_batch(log_b[None], (action,), (rotation,))[0]
        log_b, _, reset = correct(prior, log_lik)
        likelihood = dict(zip(loc.names, np.exp(log_lik), strict=True))
        naive = naive_turn_step(map_, loc, naive, action, rotation, likelihood, kidnap_p)
        assert not reset
        np.testing.assert_allclose(
            np.exp(log_b), [naive[n] for n in loc.names], rtol=1e-9, atol=1e-12
        )


@pytest.mark.parametrize("which", ["paper", "warehouse", "grid"])
def test_a_rotation_weighs_through_the_nominal_table_bit_for_bit(
    which: str, paper_map: Map, warehouse_map: Map
) -> None:
    """The dense step takes each transition's nominal rotation from a table of the
    distinct ones (a grid's four; the warehouse's bends many more): the same table of
    weights as working out every transition's, to the last bit."""
    the_map = {"paper": paper_map, "warehouse": warehouse_map, "grid": _grid(6, 7, 2)}[which]
    loc = Localizer.build(the_map, PROFILE)
    codes = [0, 2, 3, 1, 0]
    rotations = np.array([0.1, math.pi / 2 + 0.2, -3.0, math.pi, 1e-3])
    src, prob = loc._src[codes], loc._prob[codes]
    want = with_turn_evidence(src, prob, rotations, loc.turn_geometry, loc.rotation)
    table = loc.nominal_table
    got = turn_weighted(src, prob, table.index[codes], table, rotations, loc.rotation)
    np.testing.assert_array_equal(got, want)
    shared = turn_weighted(src[:1], prob[:1], table.index[:1], table, rotations[:1], loc.rotation)
    np.testing.assert_array_equal(shared, want[:1])


def test_a_measured_mis_turn_is_seen_at_the_crossroad_where_it_happens(paper_map: Map) -> None:
    """Arriving on a known path, the commanded turn is most likely; the rotation of
    another turn moves the belief onto that turn's path before any shape is seen."""
    loc = Localizer.build(paper_map, PROFILE)
    start = loc.initial("a1")
    plain = loc.advance_batch(start[None], (Action.FORWARD,), _flat(loc), None).row(0)
    exits = {e.depart_on.name: e for e in paper_map.exits("a1", Action.FORWARD)}
    commanded = max(exits, key=lambda name: exits[name].p)
    other = next(name for name in exits if name != commanded)
    i, j = loc.index["a1"], loc.index[other]
    rotation = float(loc.turn_geometry.nominal_rad(np.array([i]), np.array([j]))[0])
    turned = loc.advance_batch(start[None], (Action.FORWARD,), _flat(loc), (rotation,)).row(0)
    assert loc.top(plain.log_belief)[0][0] == commanded
    assert loc.top(turned.log_belief)[0][0] == other


def _flat(loc: Localizer) -> Measurements:
    """A segment that says nothing about where the robot is."""
    return Measurements(np.zeros((1, loc.size)), np.zeros((1, 0)), np.array([False]))

"""Dry-runs on the sparse filter: turn evidence as an edge factor is the dense step's
reweighted prediction; on grids large enough to step sparse, lock step is still the
single run bit for bit; and whole Monte Carlo runs give the dense filter's statistics
within their intervals."""

from __future__ import annotations

import math
import random
import sys
from dataclasses import replace
from functools import lru_cache

import numpy as np
import pytest

from roomba_dsl.execute.dryrun import DryRun
from roomba_dsl.execute.pool import run_lockstep
from roomba_dsl.execute.stats import Summary
from roomba_dsl.localize.bayes import Localizer
from roomba_dsl.localize.profile import load_profile
from roomba_dsl.localize.sparse import SparseBelief, SparseParams
from roomba_dsl.map.generate import generate_grid
from roomba_dsl.map.load import map_from_document
from roomba_dsl.map.model import Action, Map
from roomba_dsl.mission.compile import compile_mission

PROFILE = load_profile()
DENSE = SparseParams(min_states=sys.maxsize)
"""Every step dense: the filter as it was before sparse steps (their numbers exactly)."""
SPARSE_ON_SMALL_MAPS = SparseParams(min_states=0)
"""Sparse steps on a 10x10 grid too (the defaults step dense under 1,000 paths)."""


@lru_cache(maxsize=4)
def _grid(size: int) -> Map:
    return map_from_document(generate_grid(size, size, seed=0))


def _mission(the_map: Map, goals: int, seed: int, *, known: bool) -> str:
    rng = random.Random(seed)
    crossroads = sorted(the_map.crossroads)
    start = the_map.arriving(crossroads[0])[0].name
    head = f"start on {start}\n" if known else "start unknown\n"
    return head + "".join(f"go to {rng.choice(crossroads)}\n" for _ in range(goals))


@lru_cache(maxsize=16)
def _dry(size: int, goals: int, seed: int, known: bool, params: SparseParams | None) -> DryRun:
    the_map = _grid(size)
    plan = compile_mission(_mission(the_map, goals, seed, known=known), the_map)
    dry = DryRun.prepare(plan, the_map, PROFILE)
    if params is None:
        return dry
    return replace(dry, localizer=Localizer.build(the_map, PROFILE, params))


def test_turn_evidence_as_an_edge_factor_is_the_reweighted_prediction() -> None:
    """The dense step weighs the transition table by the rotation and renormalises it
    per source; the sparse step multiplies in ``turn_log_factor``: the same prior."""
    loc = Localizer.build(_grid(10), PROFILE)
    rng = np.random.default_rng(3)
    beliefs = rng.normal(size=(6, loc.size)) * 3.0
    actions = [Action.FORWARD, Action.LEFT, Action.RIGHT, Action.BACK, Action.LEFT, None]
    rotations = [0.1, math.pi / 2 + 0.2, -1.4, None, 3.0, 0.5]
    reweighted = loc.priors_batch(beliefs, actions, rotations_rad=rotations)
    factor = loc.turn_log_factor(actions, rotations)
    as_factor = loc.priors_batch(beliefs, actions, factor)
    np.testing.assert_allclose(as_factor, reweighted, rtol=1e-12, atol=1e-12)
    plain = loc.priors_batch(beliefs, actions)
    assert not np.allclose(plain[:3], reweighted[:3])  # the rotation does weigh in
    np.testing.assert_array_equal(plain[3], reweighted[3])  # none measured: no change


def test_a_sparse_step_with_a_rotation_is_the_dense_update_with_it() -> None:
    """From a belief on a handful of paths, a sparse step given the measured rotation
    (as an edge factor) has the dense update's posterior, state for state."""
    the_map = _grid(10)
    loc = Localizer.build(the_map, PROFILE, SPARSE_ON_SMALL_MAPS)
    dry = _dry(10, 2, 0, True, None)
    result = dry.trial(5, keep_reports=True, keep_samples=True)
    stepped = 0
    for k in range(2, min(12, len(result.samples))):
        support = [loc.index[name] for name, _ in result.reports[k - 1].top]
        belief = SparseBelief.on(loc.size, support)
        action = result.reports[k - 1].decision.action
        rotation = 0.3 * (k % 3 - 1) + (math.pi / 2 if action is Action.LEFT else 0.0)
        sparse = loc.step(belief, action, result.samples[k], rotation_rad=rotation)
        dense = loc.update(belief.dense(), action, result.samples[k], rotation)
        p_sparse = np.exp(sparse.belief.dense())
        p_dense = np.exp(dense.log_belief)
        assert np.abs(p_sparse - p_dense).max() < 0.02
        assert np.argmax(p_sparse) == np.argmax(p_dense)
        stepped += not sparse.dense
    assert stepped >= 5


@pytest.mark.slow  # two grid missions, 6 seeds each, single and lock step
@pytest.mark.parametrize("known", [True, False], ids=["start-on", "start-unknown"])
def test_lock_step_is_the_single_run_where_steps_are_sparse(known: bool) -> None:
    dry = _dry(30, 2, 1, known, None)
    assert dry.localizer.sparse_params.max_support(dry.localizer.size) > 0
    seeds = list(range(40, 46))
    batched, complete = run_lockstep(dry, seeds, slots=4)
    assert complete
    assert batched == [dry.trial(seed, keep_reports=False) for seed in seeds]


def _close(dense: Summary, sparse: Summary) -> None:
    """The sparse run's statistics within the dense run's 95 % intervals (success rate:
    the larger of the two Wilson half-widths, plus one trial for ties at 100 %)."""
    half = max(dense.ci95[1] - dense.ci95[0], sparse.ci95[1] - sparse.ci95[0]) / 2
    assert abs(sparse.success_rate - dense.success_rate) <= half + 1.0 / dense.trials
    crossroads = np.asarray(dense.crossroads, dtype=float)
    spread = 1.96 * crossroads.std(ddof=1) / math.sqrt(crossroads.shape[0])
    assert abs(sparse.mean_crossroads - dense.mean_crossroads) <= 2 * spread + 1e-9


@pytest.mark.slow  # a few hundred trials each, dense and sparse
@pytest.mark.parametrize(
    ("size", "goals", "seed", "known", "params", "trials"),
    [
        (10, 3, 0, True, SPARSE_ON_SMALL_MAPS, 300),
        (10, 2, 1, False, SPARSE_ON_SMALL_MAPS, 200),
        (10, 4, 2, True, SPARSE_ON_SMALL_MAPS, 300),
        (30, 2, 3, True, None, 100),
    ],
    ids=["10x10-3-goals", "10x10-unknown-start", "10x10-4-goals", "30x30-2-goals"],
)
def test_sparse_monte_carlo_has_the_dense_statistics(
    size: int, goals: int, seed: int, known: bool, params: SparseParams | None, trials: int
) -> None:
    """The same missions and seeds on the dense filter (as before sparse steps) and the
    sparse one: success rate and crossroads driven agree within their intervals."""
    dense, _ = _dry(size, goals, seed, known, DENSE).trials(trials, 0, workers=1)
    sparse_dry = _dry(size, goals, seed, known, params)
    assert sparse_dry.localizer.sparse_params.max_support(sparse_dry.localizer.size) > 0
    sparse, _ = sparse_dry.trials(trials, 0, workers=1)
    _close(dense, sparse)

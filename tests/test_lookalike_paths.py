"""The lookalike paths listing: pairs no history of a few segments tells apart.

Checked against an independent dense implementation of the same recursion on small
maps, and against the filter itself: paths of one class stay confused on every history
driven in the noise model, and paths the listing leaves out are told apart.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from roomba_dsl.localize.bayes import Localizer
from roomba_dsl.localize.localisability import DEPTH, LookalikeModel
from roomba_dsl.localize.lookalike_paths import TURNS, lookalike_paths, symmetry_warnings
from roomba_dsl.localize.profile import load_profile
from roomba_dsl.localize.turns import trip_rotations
from roomba_dsl.map.generate import even_grid, generate_grid
from roomba_dsl.map.load import load_map, load_map_bytes, map_from_document
from roomba_dsl.map.model import Action, Map
from roomba_dsl.sim.world import NoiseWorld, drive_route
from tests.conftest import MAPS

PROFILE = load_profile()
ARRIVE = 0.95
THRESHOLD = math.log(ARRIVE / (1 - ARRIVE))


def _even_grid(rows: int, cols: int) -> Map:
    return map_from_document(even_grid(rows, cols))


def _naive(model: LookalikeModel, depth: int) -> tuple[list[int], set[frozenset[str]]]:
    """The recursion on the dense (N, N) matrix of losses, straight from its definition:
    counts of alike pairs at different crossroads per round, and the final pairs."""
    the_map, n = model.the_map, model.size
    pred = np.full((n, 4), -1)
    rot = np.zeros((n, 4))
    for i, name in enumerate(model.names):
        ways = the_map.arriving(the_map.directed_paths[name].origin)
        onward = [w for w in ways if w.name != the_map.reverse_of(name)] or ways
        for way in onward:
            slot = TURNS.index(the_map.turn(way.name, name))
            r = model.index[way.name]
            pred[i, slot] = r
            turn = model.depart_rad[i] - model.arrive_rad[r]
            rot[i, slot] = (turn + math.pi) % (2 * math.pi) - math.pi
    cost = np.maximum(-model.shape_llr[model.shape_of][:, model.shape_of], 0.0)
    if model.marks.any():
        table = model.sensing.log_table
        for m in range(table.shape[1]):
            for k in range(table.shape[1]):
                kl = float(np.sum(np.exp(table[:, m]) * (table[:, m] - table[:, k])))
                cost += np.outer(model.marks == m, model.marks == k) * kl
    loss = cost.copy()
    apart = model.destination[:, None] != model.destination[None, :]
    counts = []
    for _ in range(depth):
        worst = np.zeros((n, n))
        for slot in range(4):
            has = pred[:, slot] >= 0
            a = np.maximum(pred[:, slot], 0)
            nominal = rot[:, slot]
            at = model.rotation.log_likelihood(nominal, nominal)
            turn = at[:, None] - model.rotation.log_likelihood(nominal[:, None], nominal[None, :])
            term = np.where(np.outer(has, has), turn + loss[np.ix_(a, a)], 0.0)
            term = np.where(has[:, None] != has[None, :], np.inf, term)
            worst = np.maximum(worst, term)
        loss = cost + worst
        alike = (loss < THRESHOLD) & (loss.T < THRESHOLD)
        counts.append(int(np.count_nonzero(np.triu(alike & apart, 1))))
    p, q = np.nonzero(np.triu(alike & apart, 1))
    return counts, {frozenset((model.names[i], model.names[j])) for i, j in zip(p, q, strict=True)}


SMALL_MAPS = {
    **{path.stem: path for path in sorted(MAPS.glob("*.yaml"))},
    "grid 6x6": generate_grid(6, 6, seed=3),
    "grid 7x5": generate_grid(7, 5, seed=11),
    "even grid 5x5": "even",
}


def _small_map(which: object) -> Map:
    if which == "even":
        return _even_grid(5, 5)
    if isinstance(which, Path):
        return load_map(str(which))
    assert isinstance(which, dict)
    return map_from_document(which)


@pytest.mark.parametrize("name", sorted(SMALL_MAPS))
def test_the_listing_is_the_dense_recursion(name: str) -> None:
    model = LookalikeModel.build(_small_map(SMALL_MAPS[name]), PROFILE)
    found = lookalike_paths(model, ARRIVE)
    counts, pairs = _naive(model, DEPTH)
    assert list(found.alike_by_segments) == counts
    # Each class is a connected set of the pairs: the pairs' paths, and nothing else.
    listed = {p for c in found.classes for p in c.paths}
    assert listed == {p for pair in pairs for p in pair}
    for shown in found.classes:
        inside = [pair for pair in pairs if pair <= set(shown.paths)]
        assert len(inside) == shown.pairs
        assert len(shown.crossroads) >= 2


def test_an_even_grid_has_big_classes_and_a_generated_one_none() -> None:
    even = lookalike_paths(LookalikeModel.build(_even_grid(12, 12), PROFILE), ARRIVE)
    biggest = even.classes[0]
    # The aisles further than four segments from every edge: all one class, at many
    # crossroads; a longer history reaches an edge, so not for ever.
    assert len(biggest.paths) >= 60 and len(biggest.crossroads) >= 30
    assert not biggest.permanent
    # The grid turned a quarter round is the same grid: those places never part.
    assert any(c.permanent and len(c.crossroads) == 4 for c in even.classes)
    grid = map_from_document(generate_grid(12, 12, seed=0))
    found = lookalike_paths(LookalikeModel.build(grid, PROFILE), ARRIVE)
    # Random spacings: every pair is told apart within five segments, though many
    # pairs are alike over two (the check's W501 comes from such partial lookalikes).
    assert found.classes == () and found.alike_by_segments[0] > 50


def test_the_lookalike_map_is_symmetric_and_its_marks_break_it() -> None:
    found = lookalike_paths(
        LookalikeModel.build(load_map(str(MAPS / "lookalike.yaml")), PROFILE), ARRIVE
    )
    classes = {frozenset(c.paths) for c in found.classes}
    assert frozenset({"d1", "f1"}) in classes  # the dock's spur and the other one
    assert all(c.permanent for c in found.classes)  # the loop turned half round
    warned = symmetry_warnings(found, {})
    assert [d.code for d in warned] == ["W503"] * 3  # one per set of places, not per pair
    assert any("tells D, F apart (arriving on d1 / f1)" in d.message for d in warned)
    marked = load_map(str(MAPS / "lookalike-marked.yaml"))
    assert lookalike_paths(LookalikeModel.build(marked, PROFILE), ARRIVE).classes == ()


def test_a_longer_depth_leaves_fewer_pairs() -> None:
    model = LookalikeModel.build(map_from_document(generate_grid(8, 8, seed=2)), PROFILE)
    counts = lookalike_paths(model, ARRIVE, depth=6).alike_by_segments
    assert len(counts) == 6 and list(counts) == sorted(counts, reverse=True)


@pytest.mark.parametrize(("depth", "confidence"), [(0, 0.95), (4, 0.5), (4, 1.0)])
def test_a_depth_or_confidence_out_of_range_is_refused(depth: int, confidence: float) -> None:
    model = LookalikeModel.build(load_map(str(MAPS / "paper.yaml")), PROFILE)
    with pytest.raises(ValueError, match="depth"):
        lookalike_paths(model, confidence, depth=depth)


# -- against the filter ----------------------------------------------------------------


def _history(the_map: Map, last: str, rng: np.random.Generator) -> list[str]:
    """``DEPTH + 1`` paths ending with ``last``, drawn backwards as the check draws them."""
    out = [last]
    for _ in range(DEPTH):
        ways = the_map.arriving(the_map.directed_paths[out[-1]].origin)
        onward = [w for w in ways if w.name != the_map.reverse_of(out[-1])] or ways
        out.append(onward[int(rng.integers(len(onward)))].name)
    return out[::-1]


def _belief(
    localizer: Localizer, the_map: Map, route: list[str], rng: np.random.Generator
) -> dict[str, float]:
    """The filter's belief after driving ``route`` in the noise model, from uniform."""
    actions: list[Action | None] = [None]
    for came, went in itertools.pairwise(route):
        turn = the_map.turn(came, went)
        assert turn is not None
        actions.append(Action.for_turn(turn))
    trip, _ = drive_route(NoiseWorld(), the_map, route, actions, rng, PROFILE)
    rotations = trip_rotations([s.samples for s in trip.segments])
    log_belief = localizer.uniform()
    for segment, rotation in zip(trip.segments, rotations, strict=True):
        estimate = localizer.update(
            log_belief, segment.action, segment.samples, rotation, segment.stripes
        )
        log_belief = estimate.log_belief
    return {name: float(p) for name, p in zip(localizer.names, np.exp(log_belief), strict=True)}


def _share(belief: dict[str, float], path: str, other: str) -> float:
    """``other``'s share of the belief the two hold."""
    return belief[other] / (belief[path] + belief[other])


def test_paths_of_one_class_stay_confused_on_every_history() -> None:
    the_map = load_map(str(MAPS / "lookalike.yaml"))
    localizer = Localizer.build(the_map, PROFILE)
    found = lookalike_paths(LookalikeModel.build(the_map, PROFILE), ARRIVE)
    rng = np.random.default_rng(5)
    for shown in found.classes:
        path, other = shown.paths
        for _ in range(6):
            belief = _belief(localizer, the_map, _history(the_map, path, rng), rng)
            assert _share(belief, path, other) > 1 - ARRIVE  # never sure it is not ``other``


def test_paths_the_listing_leaves_out_are_told_apart_by_the_filter() -> None:
    """The dock's spur and the other one, one length, but a short spur more at C: the
    ways into B from C now differ from the ways into E from A three segments back, so
    d1 and f1 are no class, and a history through that spur tells them apart."""
    text = (MAPS / "lookalike.yaml").read_text()
    text = text.replace(
        "  F: {x: -2.0, y: 3.0}\n", "  F: {x: -2.0, y: 3.0}\n  G: {x: 4.0, y: 4.2}\n"
    )
    text = text.replace(
        "  f: {from: E.W, to: F.E}\n", "  f: {from: E.W, to: F.E}\n  g: {from: C.N, to: G.S}\n"
    )
    the_map = load_map_bytes("spur.yaml", text.encode())
    found = lookalike_paths(LookalikeModel.build(the_map, PROFILE), ARRIVE)
    assert not any({"d1", "f1"} <= set(c.paths) for c in found.classes)
    localizer = Localizer.build(the_map, PROFILE)
    rng = np.random.default_rng(7)
    shares = []
    for _ in range(6):
        route = ["a1", "b1", "g1", "g2", "b2", "d1"]  # out to G's dead end and back, to D
        shares.append(_share(_belief(localizer, the_map, route, rng), "d1", "f1"))
    assert max(shares) < 1 - ARRIVE

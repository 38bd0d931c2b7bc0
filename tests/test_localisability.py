"""The localisability check: lookalike places warned about where the filter cannot tell
them apart, marks proposed that fix it, and the filter's use of the stripes it reads."""

from __future__ import annotations

import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from roomba_dsl.cli import main
from roomba_dsl.errors import MapError
from roomba_dsl.localize.bayes import Localizer
from roomba_dsl.localize.lint import (
    SHARES,
    Need,
    OverBudget,
    _counts_with_room,
    lookalike_warnings,
    marked_share,
    propose_marks,
    settle,
)
from roomba_dsl.localize.localisability import (
    CARRY_FRACTION,
    LookalikeModel,
    _predict,
    anywhere_confidence,
    arrival_confidence,
    simulate,
)
from roomba_dsl.localize.marks import stripe_log_likelihood
from roomba_dsl.localize.profile import load_profile
from roomba_dsl.localize.sparse import SparseParams
from roomba_dsl.map.generate import generate_grid
from roomba_dsl.map.load import load_map, map_from_document
from roomba_dsl.map.locate import crossroad_spans
from roomba_dsl.map.model import Map
from roomba_dsl.map.yamlio import load_yaml
from roomba_dsl.sim.synthetic import random_walk
from roomba_dsl.sim.world import NoiseWorld, drive_route
from tests.conftest import DATA, MAPS, ROOT, assert_expected_diagnostics

CASES = DATA / "maps" / "lookalikes"
PROFILE = load_profile()
MISSIONS = ROOT / "examples" / "missions"


def _validate_json(*argv: str, capsys: pytest.CaptureFixture[str]) -> tuple[int, list[dict]]:
    code = main(["validate", "--json", *argv])
    # Only the localisability codes: a mark at a dead end also warns W201 (read only
    # on a floor taped with crossroad stubs), which tests/data/maps/warnings/ covers.
    found = json.loads(capsys.readouterr().out)
    return code, [d for d in found if not d["code"].startswith("W2")]


@pytest.mark.parametrize("path", sorted(CASES.glob("*.yaml")), ids=lambda p: p.stem)
def test_each_case_warns_where_its_expected_file_says(
    path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from roomba_dsl.errors import Diagnostic, Severity, Span

    code, found = _validate_json(str(path), capsys=capsys)
    assert code == 0  # warnings only
    diagnostics = [
        Diagnostic(d["code"], d["message"], Span(d["file"], d["line"], d["column"])) for d in found
    ]
    assert all(d["severity"] == Severity.WARNING.value for d in found)
    assert_expected_diagnostics(diagnostics, path.with_suffix(".expected"))


@pytest.mark.parametrize("path", sorted(MAPS.glob("*.yaml")), ids=lambda p: p.stem)
def test_only_the_lookalike_map_of_the_shipped_maps_warns(
    path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, found = _validate_json(str(path), capsys=capsys)
    assert code == 0
    expected = ["W501"] if path.stem == "lookalike" else []
    assert [d["code"] for d in found] == expected


def test_the_warning_names_the_lookalike_and_a_mark_count(
    capsys: pytest.CaptureFixture[str],
) -> None:
    _, (warning,) = _validate_json(str(MAPS / "lookalike.yaml"), capsys=capsys)
    assert "looks like arriving at F on f1" in warning["message"]
    assert "`mark: 2`" in warning["hint"] and "path d longer" in warning["hint"]
    line = (MAPS / "lookalike.yaml").read_text().splitlines()[warning["line"] - 1]
    assert line[warning["column"] - 1 :].startswith("D:")


def test_strict_turns_the_warning_into_an_error(capsys: pytest.CaptureFixture[str]) -> None:
    code, (found,) = _validate_json("--strict", str(MAPS / "lookalike.yaml"), capsys=capsys)
    assert code == 1 and found["severity"] == "error" and found["code"] == "W501"
    assert main(["validate", "--strict", str(MAPS / "lookalike-marked.yaml")]) == 0


def test_pasting_the_proposed_marks_silences_the_check(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mission = MISSIONS / "lookalike-dock.mission"
    argv = ["--mission", str(mission), "--propose-marks", str(MAPS / "lookalike.yaml")]
    assert main(["validate", *argv]) == 0
    out = capsys.readouterr().out
    proposed = dict(re.findall(r"^  (\w+): \{x: [-\d.]+, y: [-\d.]+, mark: (\d)\}$", out, re.M))
    assert proposed  # the unknown start needs the dock and one half of the loop marked
    text = (MAPS / "lookalike.yaml").read_text()
    for crossroad, count in proposed.items():
        text = re.sub(
            rf"^(  {crossroad}: \{{x: [^,]+, y: [^}}]+)\}}",
            rf"\1, mark: {count}}}",
            text,
            flags=re.M,
        )
    (tmp_path / "marked.yaml").write_text(text)
    shutil.copy(mission, tmp_path / "m.mission")
    marked = ["--mission", str(tmp_path / "m.mission"), str(tmp_path / "marked.yaml")]
    code, found = _validate_json(*marked, capsys=capsys)
    assert (code, found) == (0, [])


def test_compile_warns_for_the_goal_and_the_unknown_start(
    capsys: pytest.CaptureFixture[str],
) -> None:
    mission = str(MISSIONS / "lookalike-dock.mission")
    assert main(["compile", mission]) == 0
    err = capsys.readouterr().err
    assert "warning[W501]" in err and "warning[W502]" in err
    assert "lookalike-dock.mission:5:1" in err  # W502 at the mission's first task
    assert main(["compile", "--strict", "--json", mission]) == 1
    codes = [d["code"] for d in json.loads(capsys.readouterr().out)]
    assert codes == ["W501", "W502"]
    assert main(["compile", "--strict", str(MISSIONS / "lookalike-dock-marked.mission")]) == 0


def _hinted_marks(hint: str) -> dict[str, str]:
    """``{"D": "2", "E": "4"}`` from a hint's "proposes: 2 stripes at D (...), 4 at E"."""
    listed = hint.split("proposes: ", 1)[1].split(";", 1)[0]
    return dict((c, n) for n, c in re.findall(r"(\d) (?:stripes? )?at (\w+)", listed))


@pytest.mark.parametrize("with_mission", [False, True], ids=["stations", "mission"])
def test_the_hint_quotes_the_marks_propose_marks_prints(
    with_mission: bool, capsys: pytest.CaptureFixture[str]
) -> None:
    mission = ["--mission", str(MISSIONS / "lookalike-dock.mission")] if with_mission else []
    _, found = _validate_json(*mission, str(MAPS / "lookalike.yaml"), capsys=capsys)
    assert main(["validate", *mission, "--propose-marks", str(MAPS / "lookalike.yaml")]) == 0
    out = capsys.readouterr().out
    proposed = dict(re.findall(r"^  (\w+): \{x: [-\d.]+, y: [-\d.]+, mark: (\d)\}$", out, re.M))
    assert proposed and [d["code"] for d in found] == ["W501", "W502"][: 1 + with_mission]
    for warning in found:
        assert _hinted_marks(warning["hint"]) == proposed
    command = "validate --mission MISSION --propose-marks" if with_mission else "validate --propose"
    assert all(command in w["hint"] for w in found)
    if with_mission:  # compile quotes the proposal `validate --mission` prints
        assert main(["compile", "--json", str(MISSIONS / "lookalike-dock.mission")]) == 0
        compiled = json.loads(capsys.readouterr().out)
        hints = [d["hint"] for d in compiled["warnings"] if d["code"].startswith("W5")]
        assert len(hints) == 2 and all(_hinted_marks(h) == proposed for h in hints)


def test_where_the_proposal_is_dear_the_hint_points_to_propose_marks() -> None:
    the_map = load_map(str(MAPS / "lookalike.yaml"))
    model = LookalikeModel.build(the_map, PROFILE)
    needs = [Need("D", 0.95)]
    with pytest.raises(OverBudget):
        propose_marks(model, needs, PROFILE.marks, budget=model.size * 16 * 2)
    (warning,) = lookalike_warnings(zip(needs, settle(model, needs), strict=True), {}, None)
    assert warning.hint is not None and "stripes" in warning.hint
    assert warning.hint.startswith("add a tape mark at D (`validate --propose-marks` says how many")


_SPURS = [(length_m, back) for length_m in (0.6, 0.7, 0.8, 0.95, 1.1) for back in (0, 1, 4)]


@pytest.mark.parametrize(
    ("length_m", "back"),
    [(m, b) for m, b in _SPURS if not b or PROFILE.marks.layout.room_m(b) <= m],
)
def test_the_counts_proposed_are_those_the_loader_accepts(length_m: float, back: int) -> None:
    located, _ = load_yaml("two-spurs.yaml", (CASES / "two-spurs.yaml").read_bytes())
    assert located is not None
    document = dict(located.value)
    crossroads = {name: dict(value) for name, value in document["crossroads"].items()}
    crossroads["D"]["x"] = crossroads["B"]["x"] + length_m  # the spur d is length_m long
    paths = dict(document["paths"])
    if back:
        paths["d"] = {**paths["d"], "marks": {"from": back}}  # before B, seen driving d2
    the_map = map_from_document({**document, "crossroads": crossroads, "paths": paths})
    offered = _counts_with_room(LookalikeModel.build(the_map, PROFILE), "D", PROFILE.marks)
    accepted = []
    for stripes in range(1, PROFILE.marks.max_stripes + 1):
        crossroads["D"]["mark"] = stripes
        try:
            map_from_document({**document, "crossroads": crossroads, "paths": paths})
        except MapError as exc:
            assert {d.code for d in exc.diagnostics} <= {"M217", "M218"}
        else:
            accepted.append(stripes)
    assert offered == accepted


def test_put_down_anywhere_on_a_grid_takes_marks_at_many_crossroads() -> None:
    the_map = map_from_document(generate_grid(12, 12, seed=1))
    model = LookalikeModel.build(the_map, PROFILE)
    need = Need(None, 0.8)
    share = marked_share(model, need, PROFILE.marks)
    assert share.met and need.met(share.confidence)
    tried = [math.ceil(s * 144) for s in SHARES]
    assert share.crossroads == 144 and 0 < tried.index(share.marked) < len(SHARES) - 1
    # The share before it (the same crossroads, fewer of them) is short.
    fewer = marked_share(model, need, PROFILE.marks, shares=SHARES[: tried.index(share.marked)])
    assert not fewer.met and fewer.marked < share.marked


def test_a_mark_at_the_station_lifts_its_confidence() -> None:
    the_map = load_map(str(MAPS / "lookalike.yaml"))
    model = LookalikeModel.build(the_map, PROFILE)
    before = arrival_confidence(model, "D", samples=32)
    assert before.mean < 0.6  # the map is the same turned half round: D or F
    assert before.lookalike is not None and before.lookalike.other_crossroad == "F"
    proposal = propose_marks(model, [Need("D", 0.95)], PROFILE.marks)
    assert [m.crossroad for m in proposal.marks] == ["D"] and proposal.complete
    (after,) = proposal.after
    assert after.mean >= 0.95


def test_an_arrival_comes_out_the_same_in_any_batch() -> None:
    model = LookalikeModel.build(load_map(str(MAPS / "lookalike.yaml")), PROFILE)
    (whole,) = simulate(model, [("D", range(16))])
    first, other, rest = simulate(model, [("D", range(3)), (None, range(5)), ("D", range(3, 16))])
    joined = first.joined(rest)
    np.testing.assert_array_equal(joined.p_at, whole.p_at)
    np.testing.assert_array_equal(joined.other, whole.other)
    assert joined.confidence(model) == arrival_confidence(model, "D")
    (anywhere,) = simulate(model, [(None, range(64))])
    np.testing.assert_array_equal(anywhere.p_at[:5], other.p_at)
    assert anywhere.confidence(model) == anywhere_confidence(model)


def _settle_cases() -> list[tuple[Map, list[Need]]]:
    lookalike = load_map(str(MAPS / "lookalike.yaml"))
    grid = _marked_grid()
    picked = sorted(grid.crossroads)[::9]
    return [
        (lookalike, [Need(c, 0.95) for c in lookalike.crossroads] + [Need(None, 0.8)]),
        (load_map(str(MAPS / "lookalike-marked.yaml")), [Need("D", 0.95), Need(None, 0.8)]),
        (grid, [Need(c, t) for c in picked for t in (0.3, 0.95)] + [Need(None, 0.8)]),
    ]


@pytest.mark.parametrize("case", range(3))
def test_settling_early_decides_each_need_as_all_its_arrivals_do(case: int) -> None:
    the_map, needs = _settle_cases()[case]
    model = LookalikeModel.build(the_map, PROFILE)
    settled = settle(model, needs)
    full = [need.evaluate(model, 4, 16) for need in needs]
    for need, early, every in zip(needs, settled, full, strict=True):
        assert need.met(early) == need.met(every)
        if early.stopped_early:
            assert not need.met(every) and len(early.p_at) < len(every.p_at)
            assert early.p_at == every.p_at[: len(early.p_at)]
        else:
            assert early == every
    # Not vacuous: the bare map stops early, the marked one does not, the grid both.
    stopped = {r.stopped_early for r in settled}
    assert stopped == [{True}, {False}, {True, False}][case]


def test_crossroad_spans_match_the_exact_located_pass() -> None:
    for path in [*MAPS.glob("*.yaml"), *CASES.glob("*.yaml")]:
        data = path.read_bytes()
        names = list(load_map(str(path)).crossroads)
        located, _ = load_yaml(str(path), data)
        assert located is not None
        exact = {n: located.span(("crossroads", n), key=True) for n in names}
        spans = crossroad_spans(str(path), data, names)
        assert {n: (s.line, s.column) for n, s in spans.items()} == {
            n: (s.line, s.column) for n, s in exact.items()
        }


def test_crossroad_spans_of_a_flow_layout_come_from_the_yaml_reader() -> None:
    data = b"version: 1\ncrossroads: {A: {x: 0, y: 0},\n  B: {x: 2, y: 0}}\n"
    spans = crossroad_spans("m.yaml", data, ["B"])
    assert (spans["B"].line, spans["B"].column) == (3, 3)


# -- the filter's stripe evidence --------------------------------------------------------


def _segment(the_map_path: Path, name: str) -> np.ndarray:
    geometry = np.array(load_map(str(the_map_path)).directed_paths[name].geometry)
    t = np.arange(len(geometry), dtype=float)
    return np.column_stack([t, geometry, np.zeros(len(geometry))])


@pytest.mark.parametrize("stripes", [0, 1, 3])
def test_stripes_change_nothing_on_a_map_without_marks(stripes: int) -> None:
    localizer = Localizer.build(load_map(str(MAPS / "paper.yaml")), PROFILE)
    samples = _segment(MAPS / "paper.yaml", "a1")
    start = localizer.uniform()
    read = localizer.update(start, None, samples, None, stripes)
    assert np.array_equal(read.log_belief, localizer.update(start, None, samples).log_belief)


@pytest.mark.parametrize("stripes", [0, 1, 2, 4])
def test_the_stripe_count_multiplies_the_belief_by_its_likelihood(stripes: int) -> None:
    the_map = load_map(str(MAPS / "lookalike-marked.yaml"))
    localizer = Localizer.build(the_map, PROFILE)
    samples = _segment(MAPS / "lookalike-marked.yaml", "d1")
    plain = localizer.update(localizer.uniform(), None, samples).log_belief
    read = localizer.update(localizer.uniform(), None, samples, None, stripes).log_belief
    marks = np.array([the_map.arrival_mark(n) for n in localizer.names])
    expected = plain + stripe_log_likelihood(stripes, marks, PROFILE.marks)
    expected -= np.logaddexp.reduce(expected)
    np.testing.assert_allclose(read, expected, atol=1e-12)


def test_the_sparse_step_reads_stripes_as_the_dense_update() -> None:
    the_map = load_map(str(MAPS / "lookalike-marked.yaml"))
    localizer = Localizer.build(the_map, PROFILE)
    samples = _segment(MAPS / "lookalike-marked.yaml", "d1")
    dense = localizer.update(localizer.uniform(), None, samples, None, 2)
    sparse = localizer.step(localizer.initial_sparse(), None, samples, stripes=2)
    np.testing.assert_array_equal(sparse.belief.dense(), dense.log_belief)
    assert localizer.top(sparse.belief)[0][0] == "d1"


def _marked_grid() -> Map:
    document = generate_grid(12, 12, seed=1)
    for i, crossroad in enumerate(sorted(document["crossroads"])[::7]):
        document["crossroads"][crossroad]["mark"] = 1 + i % 4
    return map_from_document(document)


def test_sparse_steps_read_stripes_as_the_dense_steps_do() -> None:
    the_map = _marked_grid()
    params = SparseParams(min_states=0, max_support_fraction=0.5)  # sparse on a small map
    localizer = Localizer.build(the_map, PROFILE, params)
    rng = np.random.default_rng(4)
    names = list(the_map.directed_paths)
    sparse_steps = 0
    for _ in range(6):
        start = names[int(rng.integers(len(names)))]
        route, actions = random_walk(the_map, start, 10, rng)
        trip, _ = drive_route(NoiseWorld(), the_map, route, actions, rng, PROFILE)
        belief = localizer.initial_sparse(start)
        for segment in trip.segments:
            assert segment.stripes is not None  # a marked map: every arrival is read
            step = localizer.step(belief, segment.action, segment.samples, stripes=segment.stripes)
            dense = localizer.update(
                belief.dense(), segment.action, segment.samples, None, segment.stripes
            )
            if not step.dense:
                sparse_steps += 1
                got = np.exp(step.belief.dense())
                np.testing.assert_allclose(got, np.exp(dense.log_belief), rtol=0, atol=0.02)
            belief = step.belief
    assert sparse_steps >= 20  # the comparison is not vacuous


@pytest.mark.parametrize("name", ["warehouse.yaml", "marked.yaml"])
def test_a_prediction_is_the_plain_loop_over_the_states_holding_mass(name: str) -> None:
    model = LookalikeModel.build(load_map(str(MAPS / name)), PROFILE)
    n = model.size
    rng = np.random.default_rng(7)
    belief = rng.dirichlet(np.full(n, 0.3), size=5)
    belief[2] = 1.0 / n  # uniform: every state carries
    belief[3] = 0.0
    belief[3, 4] = 1.0  # one state carries, the rest is below the carry fraction
    codes = rng.integers(0, model.tables.dst.shape[0] - 1, size=5)
    measured = rng.uniform(-math.pi, math.pi, size=5)
    got = _predict(model, belief, codes, measured)

    expected = np.zeros_like(belief)
    fit = np.exp(model.rotation.log_likelihood(measured[:, None], model.nominal_rad[None, :]))
    kidnap = model.kidnap_p
    for row in range(belief.shape[0]):
        moved = 0.0
        for state in range(n):
            if belief[row, state] <= CARRY_FRACTION / n:
                continue
            exits = model.tables.dst[codes[row], state]
            weight = (
                model.tables.prob[codes[row], state] * fit[row][model.nominal_of[codes[row], state]]
            )
            share = belief[row, state] * (1.0 - kidnap)
            for to, w in zip(exits, weight, strict=True):
                expected[row, to] += w * share / max(weight.sum(), 1e-300)
            moved += share
        total = belief[row].sum()
        expected[row] += (kidnap * total + total * (1.0 - kidnap) - moved) / n
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-15)

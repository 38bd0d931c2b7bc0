"""The plots a user looks at: on the paper map, the warehouse and a 10x10 grid, at 6, 50
and 500 steps, no label covers another or leaves the map, the route has one set of
arrows, and the dry-run picture links the map to the belief bars."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrowPatch
from matplotlib.text import Text

from roomba_dsl.cli import main
from roomba_dsl.execute.dryrun import DryRun
from roomba_dsl.execute.executor import RunResult
from roomba_dsl.localize.profile import load_profile
from roomba_dsl.map.load import load_map
from roomba_dsl.map.model import Map, Turn
from roomba_dsl.mission.compile import compile_mission
from roomba_dsl.mission.model import Plan
from roomba_dsl.viz.geometry import lane, point_at
from roomba_dsl.viz.labels import LabelPlacer, text_extent
from roomba_dsl.viz.layout import map_frame
from roomba_dsl.viz.map_plot import map_figure
from roomba_dsl.viz.plan_plot import plan_figure, plan_labels, wait_text
from roomba_dsl.viz.trip_plot import mis_turns, trial_figure
from tests.conftest import MAPS, ROOT

PROFILE = load_profile(None)


@pytest.fixture(scope="module")
def grid_map(tmp_path_factory: pytest.TempPathFactory) -> Map:
    out = tmp_path_factory.mktemp("grid") / "g10.yaml"
    assert main(["map", "generate", "--grid", "10x10", "--out", str(out)]) == 0
    return load_map(str(out))


@pytest.fixture(scope="module", params=["paper", "warehouse", "grid"])
def any_map(request: pytest.FixtureRequest, grid_map: Map) -> Map:
    if request.param == "grid":
        return grid_map
    return load_map(str(MAPS / f"{request.param}.yaml"))


def labels_of(figure: Figure) -> list[Text]:
    """The map axes' texts that say something, as drawn."""
    figure.canvas.draw()
    return [t for t in figure.axes[0].texts if t.get_text()]


def assert_readable(figure: Figure) -> list[Text]:
    """No two labels of the map overlap (boxes included) and none leaves its axes."""
    renderer = figure.canvas.get_renderer()  # type: ignore[attr-defined]
    texts = labels_of(figure)
    boxes = [text_extent(t, renderer) for t in texts]
    frame = figure.axes[0].get_window_extent()
    for text, box in zip(texts, boxes, strict=True):
        assert frame.x0 <= box.x0 and box.x1 <= frame.x1, text.get_text()
        assert frame.y0 <= box.y0 and box.y1 <= frame.y1, text.get_text()
    for (ta, a), (tb, b) in itertools.combinations(zip(texts, boxes, strict=True), 2):
        assert not a.overlaps(b), (ta.get_text(), tb.get_text())
    return texts


# --- map plot ---------------------------------------------------------------------------


def test_map_labels_never_overlap_and_stay_inside(any_map: Map) -> None:
    texts = {t.get_text() for t in assert_readable(map_figure(any_map))}
    # Every crossroad is named; a map this size has room for it.
    assert set(any_map.crossroads) <= texts


@pytest.mark.parametrize("name", ["paper", "warehouse"])
def test_small_maps_name_every_path_and_station(name: str) -> None:
    the_map = load_map(str(MAPS / f"{name}.yaml"))
    texts = {t.get_text() for t in labels_of(map_figure(the_map))}
    assert set(the_map.paths) <= texts
    assert set(the_map.stations) <= texts


def test_the_warehouse_spur_s_is_labelled_inside_the_map(warehouse_map: Map) -> None:
    figure = map_figure(warehouse_map)
    (label,) = [t for t in labels_of(figure) if t.get_text() == "s"]
    box = label.get_window_extent(figure.canvas.get_renderer())  # type: ignore[attr-defined]
    frame = figure.axes[0].get_window_extent()
    assert frame.x0 < box.x0 and box.x1 < frame.x1


def test_a_grid_map_says_what_it_left_out(grid_map: Map) -> None:
    figure = map_figure(grid_map)
    named = {t.get_text() for t in labels_of(figure)} & set(grid_map.paths)
    title = figure.axes[0].get_title()
    left_out = len(grid_map.paths) - len(named)
    assert len(named) > len(grid_map.paths) / 2
    assert (f"{left_out} path names left out" in title) == (left_out > 1)
    assert "branches E, N, W, S point east" in title  # no per-crossroad letters on a grid


# --- compile --plot ---------------------------------------------------------------------


def _plan(the_map: Map, text: str) -> Plan:
    return compile_mission(text, the_map)


ROUTES = {
    6: "start on d2\ndrive forward forward forward forward forward forward\n",
    50: "start on d2\nrepeat 17 {\n go to workstation\n go to B\n go to store\n}\n",
    500: "start on d2\nrepeat 167 {\n go to workstation\n go to B\n go to store\n}\n",
}


@pytest.mark.parametrize("steps", sorted(ROUTES))
def test_plan_plot_is_readable_at_any_length(paper_map: Map, steps: int) -> None:
    plan = _plan(paper_map, ROUTES[steps])
    assert abs(len(plan.steps) - steps) <= 1
    figure = plan_figure(paper_map, plan, title="t")
    texts = assert_readable(figure)
    # One label per directed path arrived on, not one per step stacked up.
    arrivals = [t for t in texts if t.get_text()[:1].isdigit()]
    assert len(arrivals) <= len(set(plan_labels(plan, paper_map).route))


@pytest.mark.parametrize("steps", sorted(ROUTES))
def test_plan_plot_draws_one_set_of_arrows(paper_map: Map, steps: int) -> None:
    plan = _plan(paper_map, ROUTES[steps])
    figure = plan_figure(paper_map, plan, title="t")
    arrows = [p for p in figure.axes[0].patches if isinstance(p, FancyArrowPatch)]
    # One arrowhead per directed path the route drives, and none of the map's own.
    assert len(arrows) == len(set(plan_labels(plan, paper_map).route))


def test_plan_plot_on_the_grid_is_readable(grid_map: Map) -> None:
    plan = _plan(grid_map, "start on e0_0h2\ngo to workstation2\ngo to workstation1\n")
    assert_readable(plan_figure(grid_map, plan, title="t"))


def test_plan_labels_number_the_steps_where_the_route_reaches_them(warehouse_map: Map) -> None:
    mission = (ROOT / "examples" / "missions" / "deliver.mission").read_text("utf-8")
    mission = mission.replace('map "../../maps/warehouse.yaml"', "")
    labels = plan_labels(_plan(warehouse_map, mission), warehouse_map)
    # store -> workstation1 (wait 30 s) -> store: out on s, g, d, m and back.
    assert labels.route == ("s2", "s1", "g1", "d1", "m1", "m2", "d2", "g2", "s2")
    assert labels.steps == ("1 B", "2 L", "3 R", "4 L", "5 B", "6 R", "7 L", "8 R")
    assert labels.waits == {"W1": ["30 s"]}
    figure = plan_figure(warehouse_map, _plan(warehouse_map, mission), title="t")
    texts = {t.get_text() for t in assert_readable(figure)}
    assert {"1 B", "5 B", "8 R", "wait 30 s"} <= texts


def test_waits_alike_are_counted_not_repeated() -> None:
    assert wait_text(["10 s", "10 s", "10 s"]) == "wait 10 s ×3"
    assert wait_text(["30 s"]) == "wait 30 s"
    assert wait_text(["30 s", "10 s"]) == "wait 30 s, 10 s"


# --- dry-run --plot ---------------------------------------------------------------------


def _trial_with_misturns(the_map: Map, text: str) -> RunResult:
    """The first of a few seeds whose trial has a mis-turn (Table 1 makes one likely)."""
    run = DryRun.prepare(compile_mission(text, the_map), the_map, PROFILE)
    for seed in range(20):
        result = run.trial(seed, keep_samples=True)
        if mis_turns(the_map, result):
            return result
    raise AssertionError("no mis-turn in 20 trials")


def test_mis_turns_are_the_turns_the_robot_did_not_mean(warehouse_map: Map) -> None:
    result = _trial_with_misturns(warehouse_map, "start on s2\ngo store -> workstation1\n")
    expected = []
    for k in range(1, len(result.reports)):
        meant = result.reports[k - 1].decision.action
        real = result.reports[k].true_turn  # the simulator's own account of the turn
        if meant is not None and real != meant.intended_turn.value:
            expected.append((k, real, meant.intended_turn.value))
    assert [(t.number, t.real, t.meant) for t in mis_turns(warehouse_map, result)] == expected
    assert all(t.real in {turn.value for turn in Turn} for t in mis_turns(warehouse_map, result))


@pytest.mark.parametrize("go_count", [1, 6])
def test_trial_plot_links_the_map_to_the_belief(warehouse_map: Map, go_count: int) -> None:
    text = "start on s2\n" + "go store -> workstation1\ngo workstation1 -> store\n" * go_count
    result = _trial_with_misturns(warehouse_map, text)
    figure = trial_figure(warehouse_map, result, title="t", arrive_confidence=0.95)
    texts = assert_readable(figure)
    map_ax, belief = figure.axes[0], figure.axes[1]
    # The crossroad numbers on the map are the bars' numbers.
    numbers = {int(n) for t in texts for n in t.get_text().split(" · ") if n.isdigit()}
    assert 1 in numbers and numbers <= set(range(1, len(result.reports) + 1))
    assert belief.get_xlim()[0] < 1 and len(result.reports) < belief.get_xlim()[1]
    # A red cross on the map for every mis-turn, and one above its bar.
    turns = mis_turns(warehouse_map, result)
    crosses = [line for line in map_ax.lines if line.get_marker() == "X"]
    assert len(crosses) == len(turns)
    (above,) = [line for line in belief.lines if line.get_label() == "mis-turn"]
    assert list(above.get_xdata()) == [t.number for t in turns]
    # The pilot's arrival threshold is a line across the bars.
    (threshold,) = [line for line in belief.lines if "arrival" in str(line.get_label())]
    assert list(threshold.get_ydata()) == [0.95, 0.95]


def test_open_loop_trial_plot_has_no_arrival_line(paper_map: Map) -> None:
    run = DryRun.prepare(compile_mission(ROUTES[6], paper_map), paper_map, PROFILE, open_loop=True)
    result = run.trial(0, keep_samples=True)
    figure = trial_figure(paper_map, result, title="t", arrive_confidence=None)
    assert not [line for line in figure.axes[1].lines if "arrival" in str(line.get_label())]


@pytest.mark.slow
def test_trial_plot_of_a_long_run_is_readable(grid_map: Map) -> None:
    text = "start on e0_0h2\nrepeat 12 {\n go to workstation2\n go to store\n}\n"
    run = DryRun.prepare(compile_mission(text, grid_map), grid_map, PROFILE)
    result = run.trial(0, keep_samples=True)
    assert len(result.reports) > 300
    assert_readable(trial_figure(grid_map, result, title="t", arrive_confidence=0.95))


# --- the pieces -------------------------------------------------------------------------


def test_a_lane_runs_beside_its_line_on_the_right() -> None:
    line = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0]])  # east, then north
    shifted = lane(line, 0.1)
    assert np.allclose(shifted, [[0.0, -0.1], [2.1, -0.1], [2.1, 1.0]])
    point, direction = point_at(line, 0.5)
    assert np.allclose(point, [1.5, 0.0]) and np.allclose(direction, [1.0, 0.0])


def test_a_placer_never_puts_a_label_on_another(paper_map: Map) -> None:
    frame = map_frame(paper_map)
    placer = LabelPlacer(frame.ax)
    first = placer.place("workstation", (0.0, 0.0), [(0, 0)])
    second = placer.place("workstation", (0.0, 0.0), [(0, 0)])  # the only spot is taken
    third = placer.place("workstation", (0.0, 0.0), [(0, 0), (0, 40)])
    outside = placer.place("x", (100.0, 100.0), [(0, 0)])
    assert first is not None and second is None and third is not None and outside is None
    assert placer.left_out == 2
    assert third.xyann == (0, 40)


def test_plots_write_files(tmp_path: Path, paper_map: Map) -> None:
    for suffix in ("png", "svg", "pdf"):
        out = tmp_path / f"map.{suffix}"
        assert main(["map", "plot", str(MAPS / "paper.yaml"), "--out", str(out)]) == 0
        assert out.stat().st_size > 1000


def test_map_plot_draws_each_stripe_of_a_tape_mark_before_its_crossroad() -> None:
    from matplotlib.collections import LineCollection

    world = load_map(str(ROOT / "maps" / "marked.yaml"))
    figure = map_figure(world)
    ax = figure.axes[0]
    ticks = [c for c in ax.collections if isinstance(c, LineCollection)][1].get_segments()
    assert len(ticks) == sum(world.arrival_marks.values())
    c = np.array(world.crossroads["C"].position)
    # c1 arrives at C from the west: its three ticks lie just west of C, across the line.
    near_c = [t for t in ticks if np.hypot(*(t.mean(axis=0) - c)) < 0.4]
    assert len(near_c) == 3
    assert all(t[:, 0].mean() < c[0] and abs(t[0, 0] - t[1, 0]) < 1e-9 for t in near_c)
    assert "tape mark" in ax.get_title()

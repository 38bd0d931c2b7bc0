"""Drawing a map: the tape, its tape marks, crossroads, stations, path names with their
direction, and branch letters, each label where it covers no other (or left out and
counted)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrowPatch

from roomba_dsl.map.model import Map
from roomba_dsl.viz.figure import save_figure
from roomba_dsl.viz.geometry import point_before_end
from roomba_dsl.viz.labels import AROUND, LabelPlacer
from roomba_dsl.viz.layout import map_frame, points_per_m

LABEL_LIMIT = 400
"""Above this many crossroads, draw the tape only: names would be specks, and placing
them would take longer than the user wants to wait."""
BRANCH_LETTER_LIMIT = 40
"""Above this many crossroads, branch letters are noise; the title says what they are."""
ARROW_PT = 9.0
"""Half the length of a path's direction arrow."""
MARK_OFFSET_PT, MARK_PITCH_PT, MARK_HALF_PT = 14.0, 3.5, 4.5
"""A tape mark's ticks: the nearest this far before the crossroad, this far apart, and
this long to each side of the line (points on the page)."""


class MapStyle(Enum):
    """How much of the map to draw."""

    FULL = "full"
    """`map plot`: path names with direction arrows, branch letters."""
    BACKDROP = "backdrop"
    """Under a route or a trip: light tape, crossroads, stations, path names in grey."""


@dataclass(frozen=True, slots=True)
class MapDrawing:
    """What was drawn: the label size, and what was left out for lack of room."""

    font_pt: float
    paths_left_out: int
    branch_letters: bool


def font_size(ax: Axes, the_map: Map) -> float:
    """Label size in points: a tenth of a typical path's length on the page, within
    6.5..10 (small maps get larger labels, dense ones the smallest readable)."""
    lengths = [p.length_m for p in the_map.directed_paths.values() if p.direction == 1]
    typical_pt = float(np.median(lengths)) * points_per_m(ax) if lengths else 100.0
    return float(np.clip(typical_pt / 10, 6.5, 10.0))


def draw_map(
    ax: Axes,
    the_map: Map,
    placer: LabelPlacer,
    style: MapStyle,
    keep_clear: Sequence[np.ndarray] = (),
) -> MapDrawing:
    """Draw ``the_map`` on ``ax`` (its limits already fixed). Labels go through
    ``placer``, crossroads first, so labels placed later (a route's) avoid them too;
    no label covers the lines ``keep_clear`` (a route to be drawn over the map)."""
    full = style is MapStyle.FULL
    lines = [np.asarray(p.geometry) for p in the_map.directed_paths.values() if p.direction == 1]
    tape = LineCollection(lines, colors="0.6" if full else "0.8", linewidths=2.4, zorder=1)
    tape.set_capstyle("round")
    ax.add_collection(tape)
    size = font_size(ax, the_map)
    if len(the_map.crossroads) > LABEL_LIMIT:
        xy = np.asarray([c.position for c in the_map.crossroads.values()])
        ax.plot(xy[:, 0], xy[:, 1], "o", ms=1.5, color="0.2", zorder=5)
        return MapDrawing(size, len(the_map.paths), False)
    _draw_marks(ax, the_map, placer)
    _draw_crossroads(ax, the_map, placer, size)
    for line in keep_clear:
        placer.reserve_line(line, 2.5)
    letters = full and len(the_map.crossroads) <= BRANCH_LETTER_LIMIT
    if letters:
        _draw_branch_letters(the_map, placer, size)
    _draw_stations(the_map, placer, size)
    before = placer.left_out
    _draw_path_names(ax, the_map, placer, size, arrows=full)
    return MapDrawing(size, placer.left_out - before, letters)


def _draw_marks(ax: Axes, the_map: Map, placer: LabelPlacer) -> None:
    """Each tape mark as its stripes, ticks across the line before the crossroad.

    Drawn to the page, not to scale (real stripes are 2 cm): the nearest tick
    ``MARK_OFFSET_PT`` before the crossroad's centre, ``MARK_PITCH_PT`` apart, so that
    a count reads at any zoom; the ticks are kept clear of labels.
    """
    per_m = points_per_m(ax)
    ticks: list[np.ndarray] = []
    for name, count in sorted(the_map.arrival_marks.items()):
        line = np.asarray(the_map.directed_paths[name].geometry)
        for i in range(count):
            back_m = (MARK_OFFSET_PT + i * MARK_PITCH_PT) / per_m
            at, direction = point_before_end(line, back_m, at_least=0.5)
            across = np.array([-direction[1], direction[0]]) * (MARK_HALF_PT / per_m)
            ticks.append(np.stack([at - across, at + across]))
    if not ticks:
        return
    ax.add_collection(LineCollection(ticks, colors="#b8860b", linewidths=1.6, zorder=3))
    for tick in ticks:
        placer.reserve_line(tick, 1.5)


def crossroad_style(size: float) -> dict[str, Any]:
    """White on a dark rounded box: the box grows with the name."""
    box = {"boxstyle": "round,pad=0.28", "fc": "0.15", "ec": "none"}
    return {"fontsize": size, "color": "white", "weight": "bold", "bbox": box, "zorder": 7}


def _draw_crossroads(ax: Axes, the_map: Map, placer: LabelPlacer, size: float) -> None:
    for c in the_map.crossroads.values():
        if placer.place(c.name, c.position, [(0, 0)], **crossroad_style(size)) is None:
            ax.plot(c.x_m, c.y_m, "o", ms=4, color="0.15", zorder=7)
            placer.reserve(c.position, 3, 3)


def _draw_branch_letters(the_map: Map, placer: LabelPlacer, size: float) -> None:
    for c in the_map.crossroads.values():
        for branch in the_map.branches(c.name):
            ux, uy = branch.unit
            near, far = 1.8 * size, 2.4 * size  # beyond the crossroad's box
            placer.place(
                branch.name,
                c.position,
                [(near * ux, near * uy), (far * ux, far * uy)],
                fontsize=size - 1.5,
                color="tab:red",
                zorder=6,
            )


def _draw_stations(the_map: Map, placer: LabelPlacer, size: float) -> None:
    at: dict[str, list[str]] = {}
    for station, crossroad in the_map.stations.items():
        at.setdefault(crossroad, []).append(station)
    box = {"boxstyle": "round,pad=0.25", "fc": "honeydew", "ec": "darkgreen", "lw": 0.8}
    for crossroad, names in at.items():
        offsets = [(1.5 * size * dx / 7, 1.5 * size * dy / 7) for dx, dy in AROUND]
        position = the_map.crossroads[crossroad].position
        text = ", ".join(sorted(names))
        placer.place(text, position, offsets, fontsize=size, color="darkgreen", bbox=box, zorder=8)


def label_spot(line: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Where a path's arrow and name go: the middle of its longest straight piece (the
    middle of a loop is a corner). Returns the point, the direction of travel there,
    and the piece's length."""
    steps = np.diff(line, axis=0)
    lengths = np.hypot(*steps.T)
    k = int(np.argmax(lengths))
    return (line[k] + line[k + 1]) / 2, steps[k] / (lengths[k] or 1.0), float(lengths[k])


def _draw_path_names(
    ax: Axes, the_map: Map, placer: LabelPlacer, size: float, *, arrows: bool
) -> None:
    arrow_m = ARROW_PT / points_per_m(ax)
    box = {"boxstyle": "round,pad=0.12", "fc": "white", "ec": "none", "alpha": 0.85}
    style = {"fontsize": size, "color": "tab:blue" if arrows else "0.5", "bbox": box, "zorder": 5}
    for path in the_map.paths.values():
        line = np.asarray(the_map.directed_paths[f"{path.name}1"].geometry)
        mid, direction, piece_m = label_spot(line)
        if arrows:
            _draw_arrow(ax, mid, direction, arrow_m)
            half = np.abs(direction[::-1]) * 3.5 + np.abs(direction) * ARROW_PT
            placer.reserve(tuple(mid), float(half[0]), float(half[1]))
        normal = np.array([-direction[1], direction[0]])
        away = 3.5 + 0.5 * size  # clear of the arrow (3.5 pt either side of the tape)
        spots = []
        for shift in (0.0, -0.25, 0.25):  # along the piece, as a fraction of it
            anchor = tuple(mid + shift * piece_m * direction)
            spots += [(anchor, tuple(away * normal)), (anchor, tuple(-away * normal))]
        placer.place_any(path.name, spots, **style)


def _draw_arrow(ax: Axes, mid: np.ndarray, direction: np.ndarray, half_m: float) -> None:
    ax.add_patch(
        FancyArrowPatch(
            tuple(mid - half_m * direction),
            tuple(mid + half_m * direction),
            arrowstyle="-|>",
            mutation_scale=9,
            color="tab:blue",
            lw=1.4,
            shrinkA=0,
            shrinkB=0,
            zorder=4,
        )
    )


def plot_map(the_map: Map, out: str) -> None:
    """Draw ``the_map`` into the picture file ``out`` (.png, .svg or .pdf)."""
    save_figure(map_figure(the_map), out)


def map_figure(the_map: Map) -> Figure:
    """The `map plot` picture of ``the_map``; its first axes is the map."""
    frame = map_frame(the_map)
    drawing = draw_map(frame.ax, the_map, LabelPlacer(frame.ax), MapStyle.FULL)
    stations = f", {len(the_map.stations)} stations" if the_map.stations else ""
    key = ["arrow: a path's direction 1 (a1; a2 runs against it)"]
    if the_map.arrival_marks:
        key.append("ochre ticks: a tape mark's stripes")
    if drawing.branch_letters:
        key.append("red: branches")
    else:
        key.append("branches E, N, W, S point east, north, west, south")
    if drawing.paths_left_out:
        names = "path name" if drawing.paths_left_out == 1 else "path names"
        key.append(f"{drawing.paths_left_out} {names} left out for room")
    frame.ax.set_title(
        f"{the_map.name}: {len(the_map.crossroads)} crossroads, {len(the_map.paths)} paths"
        f"{stations}\n" + "; ".join(key),
        fontsize=10,
    )
    return frame.figure

"""Drawing a map: crossroads, paths with direction arrows and names, branches, stations."""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from roomba_dsl.map.model import Map
from roomba_dsl.sim.floor import point_along
from roomba_dsl.viz.figure import save_figure

LABEL_LIMIT = 400
"""Above this many crossroads, names would be unreadable: draw lines only."""


def draw_map(ax: Axes, the_map: Map, *, labels: bool = True) -> None:
    """Draw ``the_map`` on ``ax`` (used by the map plot and the trip plots)."""
    crossroads = the_map.crossroads
    labels = labels and len(crossroads) <= LABEL_LIMIT
    for path in the_map.paths.values():
        forward = the_map.directed_paths[f"{path.name}1"]
        line = np.asarray(forward.geometry)
        ax.plot(line[:, 0], line[:, 1], color="0.55", lw=2.2, solid_capstyle="round", zorder=1)
        if not labels:
            continue
        # Arrow and name 40% along direction 1 (the middle of a loop is a corner).
        pose = point_along(forward.geometry, 0.4 * forward.length_m)
        mid = np.array([pose.x_m, pose.y_m])
        direction = np.array([np.cos(pose.heading_rad), np.sin(pose.heading_rad)])
        ax.annotate(
            "",
            xy=tuple(mid + 0.12 * direction),
            xytext=tuple(mid - 0.12 * direction),
            arrowprops={"arrowstyle": "-|>", "color": "tab:blue", "lw": 1.5},
            zorder=3,
        )
        normal = np.array([-direction[1], direction[0]])
        label_at = mid + 0.15 * normal
        ax.text(
            float(label_at[0]),
            float(label_at[1]),
            f"{path.name}  ({path.name}1 →)",
            fontsize=7,
            color="tab:blue",
            ha="center" if abs(normal[0]) < 0.5 else ("left" if normal[0] > 0 else "right"),
            va="center",
            zorder=4,
        )
    xs = [c.x_m for c in crossroads.values()]
    ys = [c.y_m for c in crossroads.values()]
    ax.scatter(xs, ys, s=220 if labels else 6, color="black", zorder=5)
    if labels:
        station_at: dict[str, list[str]] = {}
        for station, at in the_map.stations.items():
            station_at.setdefault(at, []).append(station)
        for c in crossroads.values():
            ax.text(
                c.x_m,
                c.y_m,
                c.name,
                color="white",
                fontsize=6,
                ha="center",
                va="center",
                weight="bold",
                zorder=6,
            )
            for branch in the_map.branches(c.name):
                ux, uy = branch.unit
                ax.text(
                    c.x_m + 0.3 * ux,
                    c.y_m + 0.3 * uy,
                    branch.name,
                    fontsize=6,
                    color="tab:red",
                    ha="center",
                    va="center",
                    zorder=6,
                )
            if c.name in station_at:
                ax.annotate(
                    ", ".join(sorted(station_at[c.name])),
                    (c.x_m, c.y_m),
                    xytext=(10, 10),
                    textcoords="offset points",
                    fontsize=8,
                    color="darkgreen",
                    bbox={"boxstyle": "round", "fc": "honeydew", "ec": "darkgreen"},
                    zorder=7,
                )
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)


def map_figure(the_map: Map, min_width: float = 4.0, min_height: float = 4.0) -> Figure:
    """A figure shaped like the map: 14 inches on its long side, 2 inches a metre at
    most."""
    span_x = np.ptp([c.x_m for c in the_map.crossroads.values()]) + 2
    span_y = np.ptp([c.y_m for c in the_map.crossroads.values()]) + 2
    scale = min(14.0 / max(span_x, span_y), 2.0)
    return Figure(figsize=(max(min_width, span_x * scale), max(min_height, span_y * scale)))


def plot_map(the_map: Map, out: str) -> None:
    """Draw ``the_map`` into the picture file ``out`` (.png or .svg)."""
    figure = map_figure(the_map)
    ax = figure.add_subplot()
    draw_map(ax, the_map)
    ax.set_title(
        f"{the_map.name}: {len(the_map.crossroads)} crossroads, "
        f"{len(the_map.paths)} paths (branch letters in red)"
    )
    save_figure(figure, out)

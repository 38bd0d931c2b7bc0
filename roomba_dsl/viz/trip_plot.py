"""Dry-run pictures: a trial's true and odometry trajectories on the map (like the
paper's Fig. 7) with the belief of the true path per crossroad, and a Monte Carlo
histogram of crossroads driven."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from roomba_dsl.execute.executor import RunResult
from roomba_dsl.execute.stats import Summary
from roomba_dsl.map.model import Map
from roomba_dsl.viz.figure import save_figure
from roomba_dsl.viz.map_plot import draw_map


def _align_odometry(the_map: Map, result: RunResult) -> np.ndarray:
    """Odometry in the map frame: the first segment's start put on its path's start,
    heading along it (odometry starts at its own origin)."""
    odo = np.concatenate([s[:, 1:3] for s in result.samples])
    first = the_map.directed_paths[result.true_paths[0]].geometry
    start = np.asarray(first[0])
    direction = np.asarray(first[1]) - start
    angle = float(np.arctan2(direction[1], direction[0])) - float(result.samples[0][0, 3])
    c, s = np.cos(angle), np.sin(angle)
    rotated: np.ndarray = (odo - odo[0]) @ np.array([[c, s], [-s, c]]) + start
    return rotated


def plot_trial(the_map: Map, result: RunResult, out: str, *, title: str) -> None:
    """The true route and the odometry on the map, and p(true path) per crossroad.

    Needs a simulated trial (true paths known) run with ``keep_samples``.
    """
    figure = Figure(figsize=(13, 6))
    ax_map, ax_belief = figure.subplots(1, 2, width_ratios=(1.6, 1))
    draw_map(ax_map, the_map)
    if result.true_paths and result.samples:
        truth = np.concatenate(
            [np.asarray(the_map.directed_paths[p].geometry) for p in result.true_paths]
        )
        ax_map.plot(
            truth[:, 0],
            truth[:, 1],
            color="tab:green",
            lw=4,
            alpha=0.35,
            label="true route",
            zorder=2,
        )
        odo = _align_odometry(the_map, result)
        ax_map.plot(odo[:, 0], odo[:, 1], color="tab:orange", lw=1.4, label="odometry", zorder=8)
        ax_map.plot(*odo[-1], marker="x", color="tab:orange", ms=10, mew=2, zorder=9)
        drift = float(np.hypot(*(odo[-1] - truth[-1])))
        ax_map.set_title(f"true route and odometry (end drift {drift:.2f} m)")
        ax_map.legend(loc="best", fontsize=8)
    p_true = [
        next((p for name, p in report.top if name == report.true_path), 0.0)
        for report in result.reports
    ]
    steps = np.arange(1, len(p_true) + 1)
    ax_belief.bar(steps, p_true, color="tab:blue", alpha=0.8)
    for report in result.reports:
        kinds = {e.kind for e in report.decision.events}
        if "replan" in kinds:
            ax_belief.axvline(report.index, color="tab:red", ls="--", lw=1)
    ax_belief.axhline(0.86, color="0.5", ls=":", lw=1, label="paper's 0.86")
    ax_belief.set_ylim(0, 1.05)
    ax_belief.set_xlabel("crossroad")
    ax_belief.set_ylabel("p(true directed path)")
    ax_belief.set_title("belief of the true path (red: replan)")
    ax_belief.legend(loc="lower right", fontsize=8)
    figure.suptitle(f"{title}: {result.outcome.value}")
    save_figure(figure, out)


def plot_histogram(summary: Summary, out: str, *, title: str) -> None:
    """Histogram of crossroads driven per trial."""
    figure = Figure(figsize=(7, 4.5))
    ax = figure.add_subplot()
    counts = np.asarray(summary.crossroads)
    bins = [float(b) - 0.5 for b in range(int(counts.min()), int(counts.max()) + 2)]
    ax.hist(counts, bins=bins, color="tab:blue", alpha=0.85)
    ax.axvline(
        summary.mean_crossroads,
        color="tab:red",
        ls="--",
        label=f"mean {summary.mean_crossroads:.1f}",
    )
    ax.set_xlabel("crossroads driven")
    ax.set_ylabel("trials")
    ax.set_title(
        f"{title}\nsuccess {summary.success_rate:.1%} "
        f"(95% CI {summary.ci95[0]:.1%}-{summary.ci95[1]:.1%})"
    )
    ax.legend()
    save_figure(figure, out)

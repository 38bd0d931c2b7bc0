"""Synthetic warehouse grids for tests and benchmarks: a pure document generator.

A ROWS x COLS grid of crossroads joined by straight paths. Row and column spacings
vary (seeded) so path lengths differ, which is what localization feeds on. Edge
crossroads are T-junctions and the corners are bends, except for a few corners that
carry a loop through their two free branches. Stations: a store, work stations and a
charging spot.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from roomba_dsl.map.model import PAPER_RELIABILITY, Branch

LOOP_SIDE_M = 0.8


def crossroad_id(row: int, col: int) -> str:
    return f"X{row}_{col}"


def generate_grid(rows: int, cols: int, seed: int = 0) -> dict[str, Any]:
    """A map document (the YAML format as Python values) for a ``rows`` x ``cols`` grid.

    Raises:
        ValueError: fewer than 1 row or column, or a grid of one crossroad.
    """
    if rows < 1 or cols < 1 or rows * cols < 2:
        raise ValueError("a grid needs at least 1x2 crossroads")
    rng = np.random.default_rng(seed)
    xs = np.concatenate([[0.0], np.cumsum(rng.uniform(1.5, 3.0, cols - 1))])
    ys = np.concatenate([[0.0], np.cumsum(rng.uniform(1.5, 3.0, rows - 1))])
    crossroads = {
        crossroad_id(r, c): {"x": round(float(xs[c]), 3), "y": round(float(ys[r]), 3)}
        for r in range(rows)
        for c in range(cols)
    }
    paths: dict[str, Any] = {}
    for r in range(rows):
        for c in range(cols):
            if c + 1 < cols:
                paths[f"e{r}_{c}h"] = {
                    "from": f"{crossroad_id(r, c)}.E",
                    "to": f"{crossroad_id(r, c + 1)}.W",
                }
            if r + 1 < rows:
                paths[f"e{r}_{c}v"] = {
                    "from": f"{crossroad_id(r, c)}.N",
                    "to": f"{crossroad_id(r + 1, c)}.S",
                }
    # Loops on the corners that have two free branches (all four, when the grid is
    # at least 2x2): a square out of one branch and back through the other.
    corners = {
        (0, 0): (Branch.W, Branch.S),
        (0, cols - 1): (Branch.S, Branch.E),
        (rows - 1, cols - 1): (Branch.E, Branch.N),
        (rows - 1, 0): (Branch.N, Branch.W),
    }
    if rows >= 2 and cols >= 2:
        for (r, c), (out_branch, in_branch) in corners.items():
            x, y = float(xs[c]), float(ys[r])
            u, w = out_branch.unit, in_branch.unit
            side = LOOP_SIDE_M
            points = [
                (x, y),
                (x + side * u[0], y + side * u[1]),
                (x + side * (u[0] + w[0]), y + side * (u[1] + w[1])),
                (x + side * w[0], y + side * w[1]),
                (x, y),
            ]
            paths[f"loop{r}_{c}o"] = {
                "from": f"{crossroad_id(r, c)}.{out_branch.name}",
                "to": f"{crossroad_id(r, c)}.{in_branch.name}",
                "geometry": {
                    "points": [{"x": round(px, 3), "y": round(py, 3)} for px, py in points]
                },
            }
    stations = {"store": crossroad_id(0, 0), "charger": crossroad_id(rows - 1, 0)}
    for i, col in enumerate(sorted({cols - 1, cols // 2})):
        stations[f"workstation{i + 1}"] = crossroad_id(rows - 1, col)
    return {
        "version": 1,
        "name": f"grid-{rows}x{cols}",
        "description": f"generated {rows}x{cols} warehouse grid, seed {seed}",
        "crossroads": crossroads,
        "paths": paths,
        "reliability": {
            action.word: {turn.value: p for turn, p in column.items()}
            for action, column in PAPER_RELIABILITY.items()
        },
        "stations": stations,
    }

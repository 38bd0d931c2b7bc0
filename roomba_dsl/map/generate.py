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
MEAN_SPACING_M = 2.25
"""The mean row and column spacing (uniform 1.5 to 3.0 m)."""
FIXED_TEXT_BYTES = 1_500
"""The YAML of a grid besides its crossroad and path lines: header, loops, tables."""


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


def even_grid(rows: int, cols: int, spacing_m: float = 2.0) -> dict[str, Any]:
    """:func:`generate_grid`'s grid with one spacing everywhere and no corner loops: a
    floor of one aisle length, whose places repeat (the lookalike listing's worst case).

    Raises:
        ValueError: as :func:`generate_grid`.
    """
    document = generate_grid(rows, cols)
    document["paths"] = {k: v for k, v in document["paths"].items() if not k.startswith("loop")}
    document["description"] = f"{rows}x{cols} grid, every spacing {spacing_m:g} m"
    for r in range(rows):
        for c in range(cols):
            document["crossroads"][crossroad_id(r, c)] = {"x": c * spacing_m, "y": r * spacing_m}
    return document


def estimate_yaml_bytes(rows: int, cols: int) -> int:
    """About how many bytes :func:`generate_grid`'s document takes as YAML, from the
    dimensions alone (no document is built: a grid too big to load is refused first).

    It counts every crossroad and path line of the flow-style dump, name digits
    included, with three decimals for each coordinate (some have fewer): it errs
    high, by about 0.3% on grids of 10,000 crossroads and more.
    """
    row_digits = sum(_digits(r) for r in range(rows))
    col_digits = sum(_digits(c) for c in range(cols))
    # `  X<r>_<c>: {x: <x>, y: <y>}`: 17 fixed bytes, the name's digits, two numbers.
    total = rows * cols * 17 + cols * row_digits + rows * col_digits
    total += rows * sum(_coordinate_len(c) for c in range(cols))
    total += cols * sum(_coordinate_len(r) for r in range(rows))
    # `  e<r>_<c>h: {from: X<r>_<c>.E, to: X<r>_<c+1>.W}`: 30 fixed bytes, the digits.
    h_cols = cols - 1
    total += rows * h_cols * 30 + 3 * h_cols * row_digits
    total += rows * (2 * (col_digits - _digits(cols - 1)) + (col_digits - _digits(0)))
    # `  e<r>_<c>v: {from: X<r>_<c>.N, to: X<r+1>_<c>.S}`: the same, by rows.
    v_rows = rows - 1
    total += cols * v_rows * 30 + 3 * v_rows * col_digits
    total += cols * (2 * (row_digits - _digits(rows - 1)) + (row_digits - _digits(0)))
    return total + FIXED_TEXT_BYTES


def _digits(n: int) -> int:
    return len(str(n))


def _coordinate_len(index: int) -> int:
    # The index-th coordinate is about index x the mean spacing: its whole digits,
    # the point and three decimals ("0.0" at the origin).
    return 3 if index == 0 else _digits(int(index * MEAN_SPACING_M)) + 4


def largest_side(limit_bytes: int, rows: int | None = None) -> int:
    """The most columns a grid of ``rows`` rows (None: a square grid) may have for its
    YAML to stay within ``limit_bytes`` (0: none)."""
    low, high = 0, 1
    while _fits(rows, high, limit_bytes):
        low, high = high, high * 2
    while high - low > 1:  # the estimate grows with each side
        middle = (low + high) // 2
        low, high = (middle, high) if _fits(rows, middle, limit_bytes) else (low, middle)
    return low


def _fits(rows: int | None, cols: int, limit_bytes: int) -> bool:
    return estimate_yaml_bytes(cols if rows is None else rows, cols) <= limit_bytes

"""Parsing a 10,000-line mission (target: under 1 s).

The mission cycles through every statement form (go with via/avoid/optimize, go to,
follow, drive, wait, repeat blocks, comments), 10,000 lines in all; the figure is
the median time of `parse_mission` over several runs, the grammar already loaded.

    .venv/bin/python benchmarks/bench_compile_parse.py [--lines 10000] [--runs 7]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

from roomba_dsl.mission.parse import parse_mission

LINES = (
    "go A -> C via B avoid e2, f optimize distance",
    "go to store",
    "# a comment line",
    "follow d1 c1 f2 b1",
    "drive forward right left back",
    "wait 5 s",
    "repeat 3 {",
    "    go to workstation optimize turns  # a trailing comment",
    "}",
    "",
)


def mission_text(lines: int) -> str:
    body = [LINES[i % len(LINES)] for i in range(lines)]
    return "start on d2\n" + "\n".join(body) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lines", type=int, default=10_000)
    parser.add_argument("--runs", type=int, default=7)
    args = parser.parse_args(argv)
    text = mission_text(args.lines)
    parse_mission("stop\n")  # load the grammar once
    times = []
    for _ in range(args.runs):
        started = time.perf_counter()
        mission = parse_mission(text, "bench.mission")
        times.append(time.perf_counter() - started)
    lines = text.count("\n")
    median = statistics.median(times)
    print(
        f"parse {lines:,} lines ({len(text):,} bytes, {len(mission.statements):,} top-level "
        f"statements): {median:.3f} s median of {args.runs} ({lines / median:,.0f} lines/s; "
        "target < 1 s)"
    )
    print("command: .venv/bin/python " + " ".join(sys.argv))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

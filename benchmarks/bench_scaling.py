"""The scaling table of issue 14: each large-map figure at 10x10, 30x30, 100x100 and
200x200 generated grids, with its peak RSS, printed as a markdown table.

Rows, each run as a user runs it, in a fresh process (wall time, CPU time and that
process's peak RSS, from ``os.wait4``):

- ``roomba-dsl validate GRID``;
- ``roomba-dsl compile`` of a mission of 100 ``go to`` seeded random crossroads;
- a filter step (``Localizer.step``) once localized and from a flat belief: the
  median of benchmarks/bench_localize_step.py's repeats, in its own process;
- ``roomba-dsl dry-run --trials N --json`` of a 10-goal ``go`` mission (the issue's
  target is 1,000 trials on 100x100 in at most 60 s).

Dry-runs on large grids are long: ``--trials`` sets N per grid (the table says which
N ran). Missions are seeded (``random.Random(0)``), so every run measures the same work.
The 100x100 dry-run (1,000 trials, 820 crossroads planned, 1,145 driven a trial) now
runs on two worker processes (the default follows the planned crossroads, not the
trials): 145 s of CPU in all and 411 s wall at a load average of 7-9 on the two cores,
against 136 s of CPU and 523 s wall in one process before (the same load; 545 and 462 MB
peak per process). Not measured on an idle machine; the set-up (about 8 s in one
process) plus the rest of the CPU time split over two cores is about 77 s: over the
60 s target.

    .venv/bin/python benchmarks/bench_scaling.py [--grids 10 30 100 200]
        [--trials 1000 1000 1000 100] [--skip-dry-run]
"""

from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from roomba_dsl.map.generate import generate_grid
from roomba_dsl.map.load import map_from_document
from roomba_dsl.map.model import Map
from roomba_dsl.map.yamlio import dump_yaml

HERE = Path(__file__).resolve().parent


@dataclass(frozen=True, slots=True)
class Run:
    wall_s: float
    cpu_s: float
    peak_rss_mb: float
    stdout: str


# A small process starts the command and reports its rusage: a child's ru_maxrss starts
# at its parent's RSS at the fork (Linux keeps the high-water mark across exec), so a
# child forked from this process, which holds a generated map, would report this
# process's size, not its own.
_MEASURE = """
import os, subprocess, sys, time
started = time.perf_counter()
child = subprocess.Popen(sys.argv[2:])
_, status, usage = os.wait4(child.pid, 0)
wall = time.perf_counter() - started
with open(sys.argv[1], "w") as out:
    out.write(f"{os.waitstatus_to_exitcode(status)} {wall} {usage.ru_utime + usage.ru_stime} "
              f"{usage.ru_maxrss}")
"""


def run(argv: list[str]) -> Run:
    """``argv`` in a child process: its wall and CPU time and its own peak RSS."""
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "rusage"
        measure = [sys.executable, "-c", _MEASURE, str(report), *argv]
        subprocess.run(measure, stdout=out, stderr=subprocess.DEVNULL, check=True)
        code, wall, cpu, maxrss_kb = report.read_text().split()
        out.seek(0)
        text = out.read()
    if int(code) not in (0, 1):
        raise SystemExit(f"{' '.join(argv)}: exit {code}")
    return Run(float(wall), float(cpu), int(maxrss_kb) / 1024, text)


def _goals(the_map: Map, goals: int) -> str:
    rng = random.Random(0)
    crossroads = sorted(the_map.crossroads)
    start = the_map.arriving(crossroads[0])[0].name
    lines = "".join(f"go to {rng.choice(crossroads)}\n" for _ in range(goals))
    return f"start on {start}\n{lines}"


def _cell(r: Run) -> str:
    return f"{r.wall_s:.2f} s ({r.cpu_s:.2f} s cpu), {r.peak_rss_mb:.0f} MB"


def grid_rows(size: int, trials: int | None, folder: Path) -> list[tuple[str, str, str]]:
    """The table's rows for one grid: (what, figure, command)."""
    the_map = map_from_document(generate_grid(size, size, seed=0))
    grid = folder / f"grid{size}.yaml"
    grid.write_text(dump_yaml(generate_grid(size, size, seed=0)))
    many, ten = folder / f"goals100-{size}.mission", folder / f"goals10-{size}.mission"
    many.write_text(_goals(the_map, 100))
    ten.write_text(_goals(the_map, 10))
    cli = [sys.executable, "-m", "roomba_dsl"]
    label = f"{size}x{size}"
    rows = []
    validate = run([*cli, "validate", str(grid)])
    rows.append((f"validate {label}", _cell(validate), f"roomba-dsl validate {grid.name}"))
    compiled = run([*cli, "compile", str(many), "--map", str(grid), "--json"])
    rows.append(
        (
            f"compile 100 goals {label}",
            _cell(compiled),
            f"roomba-dsl compile {many.name} --map {grid.name} --json",
        )
    )
    step = run([sys.executable, str(HERE / "bench_localize_step.py"), "--one", str(size)])
    figures = json.loads(step.stdout)
    for kind in ("step localized", "step flat"):
        ms = sorted(figures[kind])[len(figures[kind]) // 2] * 1e3
        rows.append(
            (
                f"filter {kind} {label}",
                f"{ms:.3f} ms ({figures[kind + ' kind']}); process {step.peak_rss_mb:.0f} MB",
                f"python benchmarks/bench_localize_step.py --grids {size}",
            )
        )
    if trials:
        dry = run(
            [*cli, "dry-run", str(ten), "--map", str(grid), "--trials", str(trials), "--json"]
        )
        summary = json.loads(dry.stdout)
        rows.append(
            (
                f"dry-run {trials} trials, 10 goals {label}",
                f"{_cell(dry)}; success {summary['success_rate']:.1%}, "
                f"{summary['mean_crossroads']:.0f} crossroads a trial",
                f"roomba-dsl dry-run {ten.name} --map {grid.name} --trials {trials} --json",
            )
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grids", type=int, nargs="+", default=[10, 30, 100, 200])
    parser.add_argument("--trials", type=int, nargs="+", help="dry-run trials per grid")
    parser.add_argument("--skip-dry-run", action="store_true")
    args = parser.parse_args(argv)
    trials = args.trials or [1000] * len(args.grids)
    if len(trials) != len(args.grids):
        parser.error("give one --trials per grid")
    print("command: .venv/bin/python " + " ".join(sys.argv))
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores\n")
    print("| what | wall (cpu), peak RSS | command |")
    print("|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for size, count in zip(args.grids, trials, strict=True):
            for what, figure, command in grid_rows(
                size, None if args.skip_dry_run else count, Path(tmp)
            ):
                print(f"| {what} | {figure} | `{command}` |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Figure: memory and time of loading a large map, 10x10 to 200x200 crossroads.

Issue 14: memory at most 1 GB, and growth linear from 10x10 through 30x30 and 100x100
to 200x200. Each row runs in fresh processes, ``--runs`` times, and prints the median
and range of:

- ``roomba-dsl validate GRID``: CPU time and peak RSS of the process (start-up
  included);
- ``load_map``: the load alone (CPU, measured inside the child), the RSS it adds and
  the child's peak RSS;
- ``Localizer.build`` after the load (what dry-run and the filter build first): its
  CPU and the child's peak RSS.

Peak RSS is the child's own ``ru_maxrss`` (``os.wait4``: the child's
``RUSAGE_CHILDREN`` figure, one child at a time).

    .venv/bin/python benchmarks/bench_map_memory.py [--grids 10 30 100 200] [--runs 3]
        [--skip-localizer]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path

from bench_scaling import run

from roomba_dsl.map.generate import generate_grid
from roomba_dsl.map.yamlio import dump_yaml

# The child: load (and build), print CPU seconds and RSS in MB as JSON.
_CHILD = """
import json, sys, time
def rss_mb():
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
from roomba_dsl.map.load import load_map
if sys.argv[2] == "localizer":
    from roomba_dsl.localize.bayes import Localizer
    from roomba_dsl.localize.profile import load_profile
    profile = load_profile(None)
before = rss_mb()
started = time.process_time()
the_map = load_map(sys.argv[1])
out = {"load_s": time.process_time() - started, "load_mb": rss_mb() - before}
if sys.argv[2] == "localizer":
    started = time.process_time()
    Localizer.build(the_map, profile)
    out["build_s"] = time.process_time() - started
print(json.dumps(out))
"""


def _spread(values: list[float], unit: str, digits: int) -> str:
    low, mid, high = min(values), statistics.median(values), max(values)
    return f"{mid:.{digits}f} {unit} ({low:.{digits}f}-{high:.{digits}f})"


def grid_row(size: int, runs: int, localizer: bool, folder: Path) -> str:
    grid = folder / f"grid{size}.yaml"
    grid.write_text(dump_yaml(generate_grid(size, size, seed=0)))
    validate = [
        run([sys.executable, "-m", "roomba_dsl", "validate", str(grid)]) for _ in range(runs)
    ]
    mode = "localizer" if localizer else "load"
    loads = [run([sys.executable, "-c", _CHILD, str(grid), "load"]) for _ in range(runs)]
    figures = [json.loads(r.stdout) for r in loads]
    cells = [
        f"{size}x{size}",
        f"{_spread([r.cpu_s for r in validate], 's', 2)}, "
        f"{_spread([r.peak_rss_mb for r in validate], 'MB', 0)}",
        f"{_spread([f['load_s'] for f in figures], 's', 2)}, "
        f"+{_spread([f['load_mb'] for f in figures], 'MB', 0)}, "
        f"peak {_spread([r.peak_rss_mb for r in loads], 'MB', 0)}",
    ]
    if mode == "localizer":
        built = [run([sys.executable, "-c", _CHILD, str(grid), mode]) for _ in range(runs)]
        build_s = [json.loads(r.stdout)["build_s"] for r in built]
        cells.append(
            f"{_spread(build_s, 's', 2)}, peak {_spread([r.peak_rss_mb for r in built], 'MB', 0)}"
        )
    return "| " + " | ".join(cells) + " |"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grids", type=int, nargs="+", default=[10, 30, 100, 200])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--skip-localizer", action="store_true")
    args = parser.parse_args(argv)
    print("command: .venv/bin/python " + " ".join(sys.argv))
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; medians (range)\n")
    header = "| grid | validate: cpu, peak RSS | load_map: cpu, RSS added, peak RSS |"
    rule = "|---|---|---|"
    if not args.skip_localizer:
        header, rule = header + " Localizer.build: cpu, peak RSS |", rule + "---|"
    print(header)
    print(rule)
    with tempfile.TemporaryDirectory() as tmp:
        for size in args.grids:
            print(grid_row(size, args.runs, not args.skip_localizer, Path(tmp)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

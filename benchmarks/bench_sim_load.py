"""`run --sim` on a busy machine: outcomes and the link's watchdog stops per run.

Runs MISSION --runs times with `roomba-dsl run MISSION --sim` in this process (the
virtual Roomba on a pty in a thread, paced at 50x), each time with --hogs processes
spinning on the CPU meanwhile, and reports the outcomes and, per run, how often the
link's watchdog stopped the wheels because a frame came late (a busy machine's stall
taken for a dead link). The figure to look at: success in every run, and watchdog stops
near 0.

Run:

    .venv/bin/python benchmarks/bench_sim_load.py [--runs 10] [--hogs 4] [MISSION]
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import io
import json
import multiprocessing
import statistics
import sys
from pathlib import Path

from roomba_dsl.cli import main as cli_main
from roomba_dsl.robot import link as link_module

ROOT = Path(__file__).resolve().parent.parent
TOUR = str(ROOT / "examples" / "missions" / "paper-tour.mission")


def _spin() -> None:
    while True:
        pass


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mission", nargs="?", default=TOUR)
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--hogs", type=int, default=4, help="CPU-bound processes meanwhile")
    args = parser.parse_args(argv)

    stops: list[int] = []
    close = link_module.Link.close

    def counting_close(self: link_module.Link) -> None:
        stops.append(self.stats().watchdog_stops)
        close(self)

    link_module.Link.close = counting_close  # type: ignore[method-assign]
    hogs = [multiprocessing.Process(target=_spin, daemon=True) for _ in range(args.hogs)]
    for hog in hogs:
        hog.start()
    outcomes: collections.Counter[str] = collections.Counter()
    try:
        for _ in range(args.runs):
            out = io.StringIO()
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
                cli_main(["run", args.mission, "--sim", "--json"])
            try:
                outcome = str(json.loads(out.getvalue())["outcome"])
            except (ValueError, KeyError):  # an error before the run: no result printed
                outcome = "no result"
            outcomes[outcome] += 1
    finally:
        for hog in hogs:
            hog.terminate()
        link_module.Link.close = close  # type: ignore[method-assign]
    print(f"{args.mission}: {args.runs} runs of `run --sim` with {args.hogs} CPU hogs")
    print(f"outcomes: {dict(outcomes)}")
    print(
        f"watchdog stops per run: median {statistics.median(stops):g}, "
        f"max {max(stops)} (each a wheel stop for a late frame)"
    )
    print(f"command: {' '.join([Path(sys.executable).name, *sys.argv])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

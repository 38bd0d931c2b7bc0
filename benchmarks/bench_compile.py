"""Compiling a 100-goal `go` mission on the generated 100x100 grid (target: at most 2 s
end to end, start-up and map included).

The mission is `start on ...` and 100 `go to X` lines to seeded random crossroads of
the grid (10,000 crossroads, 39,608 directed paths). Printed, as medians with their
range:

- end to end: ``roomba-dsl compile MISSION --map MAP --json`` in a fresh process, wall
  clock and the process's CPU time (the steadier figure on a shared machine);
- then, in this process, what it is made of (CPU seconds): the map (the loader's fast
  path), the planning graph (once per map), its weights and landmarks (once per map
  and cost), the first compile (parse, check, 100 searches) and a compile again
  (the searches remembered);
- whether compile computed the closed-loop outlook or skipped it (by its estimated
  work), and with ``--outlook`` (passed on to compile, which then always computes it)
  the outlook's own CPU seconds in this process.

    .venv/bin/python benchmarks/bench_compile.py [--goals 100] [--runs 5] [--grid 100]
        [--outlook]

Measured with ``--grid 100 --runs 5`` (session 3 of issue 14, load average 7 to 10 on
the 2 shared cores, so CPU is the figure to read; "before" is main at 9f54009 with the
same command):

- end to end, CPU: 10.07 s (9.10-10.66) before, 9.68 s (9.33-10.04) after. Most of it
  is compile's W501 check of the 100 goal crossroads (roomba_dsl/localize, 6 s on a
  quiet machine, about 8 s at this load); without it (stubbed out for the measurement
  only, 5 interleaved runs each): 1.98 s (1.84-2.03) before, 1.65 s (1.53-1.70) after.
- in process (CPU), before: map 0.654 s, planning graph 0.199 s, weights 0.058 s,
  landmarks 0.279 s, first compile 0.489 s, compile again 0.024 s; after: 0.506,
  0.206, 0.050, 0.263, 0.431 and 0.015 s (at this load, steps under 0.05 s are noise).

Session 3, round 2 (compile now runs the W501 check of the mission's goals; load
average 2 to 3; "before" is main at 164af7c, interleaved runs): end to end, CPU,
2.32 s (2.23-2.39) before, 2.11 s (1.97-2.23) after; ``benchmarks/bench_marks.py
--scenario none --runs 5`` puts compile's check at 0.61 s (0.59-0.63) before and
0.47 s (0.45-0.50) after, and ``compile --json`` end to end at 2.37 s (2.30-2.41) and
2.10 s (2.07-2.15). The check builds its forward tables straight from the map's exits
and predicts one belief row at a time (in the cache; the same sums, bit for bit).
These figures compile the package's modules on every start (the machine sets
PYTHONDONTWRITEBYTECODE); with bytecode cached a start costs about 0.07 s less.

What the round 1 "after" is made of: the check imports no jsonschema for the robot profile
(map/schema.py asks jsonschema-rs first), the collector does not scan the map and
plan (cli/mission_cmd.py), the plan's JSON is written without the generator encoder
(cli/json_text.py), the map checks and the planning graph make fewer Python calls per
path, and A* keeps one record per node.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from bench_validate import end_to_end

from roomba_dsl.execute.legs import closed_loop_outlook
from roomba_dsl.map.generate import generate_grid
from roomba_dsl.map.load import load_map_bytes
from roomba_dsl.map.yamlio import dump_yaml
from roomba_dsl.mission.compile import compile_mission
from roomba_dsl.mission.model import DEFAULT_COST
from roomba_dsl.mission.route import PlanningGraph, planning_graph

T = TypeVar("T")


def _cpu(run: Callable[[], T]) -> tuple[float, T]:
    started = time.process_time()
    result = run()
    return time.process_time() - started, result


def _spread(values: list[float]) -> str:
    return f"{statistics.median(values):.3f} s ({min(values):.3f}-{max(values):.3f})"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", type=int, default=100)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--grid", type=int, default=100, help="the grid is N x N")
    parser.add_argument("--outlook", action="store_true", help="compile with --outlook")
    args = parser.parse_args(argv)
    print("command: .venv/bin/python " + " ".join(sys.argv))
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    data = dump_yaml(generate_grid(args.grid, args.grid, seed=0)).encode()
    with tempfile.TemporaryDirectory() as tmp:
        map_file = Path(tmp) / "grid.yaml"
        map_file.write_bytes(data)
        map_s, the_map = _cpu(lambda: load_map_bytes(str(map_file), data))
        rng = random.Random(0)
        crossroads = sorted(the_map.crossroads)
        start = the_map.arriving(crossroads[0])[0].name
        text = f"start on {start}\n" + "".join(
            f"go to {rng.choice(crossroads)}\n" for _ in range(args.goals)
        )
        mission = Path(tmp) / "goals.mission"
        mission.write_text(text)
        argv = ["compile", str(mission), "--map", str(map_file), "--json"]
        argv += ["--outlook"] if args.outlook else []
        walls, cpus = end_to_end(argv, args.runs)
        doc = json.loads(
            subprocess.run(
                [sys.executable, "-m", "roomba_dsl", *argv], check=True, capture_output=True
            ).stdout
        )

    graph_s, _ = _cpu(lambda: PlanningGraph(the_map))
    graph = planning_graph(the_map)
    weights_s, _ = _cpu(lambda: graph._weighted(DEFAULT_COST))
    landmarks_s, _ = _cpu(lambda: graph._landmarks(DEFAULT_COST))
    first_s, plan = _cpu(lambda: compile_mission(text, the_map))
    again = [_cpu(lambda: compile_mission(text, the_map))[0] for _ in range(3)]
    outlook_s = _cpu(lambda: closed_loop_outlook(plan, the_map))[0] if args.outlook else None

    print(
        f"{args.goals}-goal go mission on the {args.grid}x{args.grid} grid "
        f"({len(crossroads)} crossroads, {len(the_map.directed_paths)} directed paths): "
        f"{len(plan.steps)} steps, {plan.length_m:.0f} m, p_success {plan.p_success_text}"
    )
    print(f"end to end: wall {_spread(walls)}, cpu {_spread(cpus)}  (target <= 2 s)")
    print(
        f"in process (cpu): map {map_s:.3f} s, planning graph {graph_s:.3f} s, weights "
        f"{weights_s:.3f} s, landmarks {landmarks_s:.3f} s, first compile {first_s:.3f} s, "
        f"compile again {statistics.median(again):.3f} s"
        + ("" if outlook_s is None else f", outlook {outlook_s:.3f} s")
    )
    print(f"closed loop: {doc['closed_loop'] or doc['closed_loop_skipped']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Figure: the cost of `validate --lookalikes` (the lookalike paths listing), and of the
editor's station check (W501 in the language server).

For each map it prints what the listing finds (classes, the largest, alike pairs over
2 to 5 segments) and, as medians with their range over ``--runs`` runs, the CPU
seconds in this process of:

- the listing (:func:`~roomba_dsl.localize.lookalike_paths.lookalike_paths`) on a built
  model, and the model's build (which `validate` makes for its W501 check anyway);
- the editor's station check (:func:`~roomba_dsl.lsp.lookalikes.station_warnings`:
  model, stations' arrivals, their lines);

and for the 100x100 grid `roomba-dsl validate` with and without ``--lookalikes`` end to
end, in a fresh process (CPU seconds of the child).

Maps: maps/lookalike.yaml, generated grids (random spacings: ``map generate``), and the
same grids with every spacing 2 m and no corner loops (one aisle length, as on many
real floors: the listing's worst case, classes of thousands of paths).

    python benchmarks/bench_lookalike_paths.py [--runs 5] [--sizes 30,100]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from roomba_dsl.execute.pilot import PilotConfig
from roomba_dsl.localize.localisability import LookalikeModel
from roomba_dsl.localize.lookalike_paths import lookalike_paths
from roomba_dsl.localize.profile import load_profile
from roomba_dsl.lsp.lookalikes import station_warnings
from roomba_dsl.map.generate import even_grid, generate_grid
from roomba_dsl.map.load import load_map_bytes
from roomba_dsl.map.yamlio import dump_yaml

ROOT = Path(__file__).resolve().parent.parent
PROFILE = load_profile()


def _cpu(run: Callable[[], object], runs: int) -> list[float]:
    times = []
    for _ in range(runs):
        started = time.process_time()
        run()
        times.append(time.process_time() - started)
    return times


def _spread(values: list[float]) -> str:
    return f"{statistics.median(values):.3f} s ({min(values):.3f}-{max(values):.3f})"


def _child_cpu(argv: list[str], runs: int) -> list[float]:
    out = []
    for _ in range(runs):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run([sys.executable, "-m", "roomba_dsl", *argv], check=True, capture_output=True)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        out.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return out


def measure(label: str, path: Path, runs: int) -> None:
    data = path.read_bytes()
    text = data.decode("utf-8")
    the_map = load_map_bytes(str(path), data)
    model = LookalikeModel.build(the_map, PROFILE)
    arrive = PilotConfig().arrive_confidence
    found = lookalike_paths(model, arrive)
    largest = max((len(c.paths) for c in found.classes), default=0)
    lasting = sum(c.permanent for c in found.classes)
    print(
        f"{label}: {len(the_map.directed_paths)} directed paths; {len(found.classes)} classes "
        f"(largest {largest} paths, {lasting} for ever); alike pairs over 2-5 segments "
        f"{', '.join(str(n) for n in found.alike_by_segments)}"
    )
    listing = _cpu(lambda: lookalike_paths(model, arrive), runs)
    build = _cpu(lambda: LookalikeModel.build(the_map, PROFILE), runs)
    editor = _cpu(lambda: station_warnings(the_map, text, str(path)), runs)
    print(f"  listing {_spread(listing)}; model build {_spread(build)}")
    print(f"  editor's station check {_spread(editor)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--sizes", default="30,100", help="grid sides, comma-separated")
    args = parser.parse_args()
    command = "python benchmarks/bench_lookalike_paths.py"
    print(f"command: {command} --runs {args.runs} --sizes {args.sizes}")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; CPU seconds")
    measure("maps/lookalike.yaml", ROOT / "maps" / "lookalike.yaml", args.runs)
    with tempfile.TemporaryDirectory() as tmp:
        for n in (int(s) for s in args.sizes.split(",")):
            grid = Path(tmp) / f"grid{n}.yaml"
            grid.write_text(dump_yaml(generate_grid(n, n)))
            measure(f"{n}x{n} grid", grid, args.runs)
            even = Path(tmp) / f"even{n}.yaml"
            even.write_text(dump_yaml(even_grid(n, n)))
            measure(f"{n}x{n} grid, every spacing 2 m", even, args.runs)
            if n == max(int(s) for s in args.sizes.split(",")):
                plain = _child_cpu(["validate", str(grid)], args.runs)
                listed = _child_cpu(["validate", "--lookalikes", str(grid)], args.runs)
                print(
                    f"  end to end, `validate` {_spread(plain)}; "
                    f"`validate --lookalikes` {_spread(listed)}"
                )
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()

"""Figure: time to validate generated grid maps of 10x10, 30x30 and 100x100 crossroads.

Target (issue 2): the 100x100 map (10,000 crossroads) validates in under 3 s, and the
cost grows about linearly. Prints the median of several runs per size, the time per
crossroad, and the end-to-end `roomba-dsl validate` time for the largest map.

    python benchmarks/bench_validate.py [--runs 5]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from roomba_dsl.map.generate import generate_grid
from roomba_dsl.map.load import validate_map
from roomba_dsl.map.yamlio import dump_yaml


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()
    print(f"command: python benchmarks/bench_validate.py --runs {args.runs}")
    with tempfile.TemporaryDirectory() as tmp:
        rows = []
        for n in (10, 30, 100):
            path = Path(tmp) / f"grid-{n}x{n}.yaml"
            path.write_text(dump_yaml(generate_grid(n, n)))
            times = []
            for _ in range(args.runs):
                start = time.perf_counter()
                diagnostics = validate_map(str(path))
                times.append(time.perf_counter() - start)
                assert diagnostics == [], diagnostics[:3]
            median = statistics.median(times)
            rows.append((n, path.stat().st_size, median))
            print(
                f"{n:>3}x{n:<3} {n * n:>6} crossroads  {path.stat().st_size / 1e6:6.2f} MB  "
                f"median {median:7.3f} s  ({median / (n * n) * 1e6:6.1f} us/crossroad, "
                f"min {min(times):.3f} s, max {max(times):.3f} s)"
            )
        small, large = rows[1], rows[2]
        print(
            f"growth 30x30 -> 100x100: {large[2] / small[2]:.1f}x time for "
            f"{100 * 100 / (30 * 30):.1f}x crossroads"
        )
        cli = []
        for _ in range(3):
            start = time.perf_counter()
            subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "roomba_dsl",
                    "validate",
                    str(Path(tmp) / "grid-100x100.yaml"),
                ],
                check=True,
                capture_output=True,
            )
            cli.append(time.perf_counter() - start)
        print(
            f"end to end: roomba-dsl validate grid-100x100.yaml"
            f"  median {statistics.median(cli):.3f} s"
        )


if __name__ == "__main__":
    main()

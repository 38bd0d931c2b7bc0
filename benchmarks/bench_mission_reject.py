"""Figure: how long refusing an over-long mission takes (issue 10: 300,000 lines, 30.9 s).

Writes a mission of ``--lines`` lines (`drive forward` after a `map` and a `start`
line) to a temporary file and times `compile_mission_file` on it, as `roomba-dsl
compile` runs it, until it raises; median of ``--runs``. Prints the code and place of
the first diagnostic, so the figure says what was refused and where.

    .venv/bin/python benchmarks/bench_mission_reject.py [--lines 300000] [--runs 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

from roomba_dsl.errors import DiagnosticsError
from roomba_dsl.mission.load import compile_mission_file

ROOT = Path(__file__).resolve().parent.parent


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lines", type=int, default=300_000)
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args(argv)
    header = f'map "{ROOT / "maps" / "paper.yaml"}"\nstart on d2\n'
    with tempfile.TemporaryDirectory() as folder:
        file = Path(folder) / "long.mission"
        file.write_text(header + "drive forward\n" * (args.lines - 2), "utf-8")
        times = []
        first = None
        for _ in range(args.runs):
            started = time.perf_counter()
            try:
                compile_mission_file(str(file), None)
            except DiagnosticsError as exc:
                first = exc.diagnostics[0]
            times.append(time.perf_counter() - started)
        size = file.stat().st_size
    said = f"{first.code} at line {first.span.line}" if first and first.span else "accepted"
    median, low, high = (1000 * x for x in (statistics.median(times), min(times), max(times)))
    print(
        f"refuse a {args.lines:,}-line mission ({size:,} bytes): {median:.1f} ms median of "
        f"{args.runs} (range {low:.1f}-{high:.1f} ms); {said}"
    )
    print("command: .venv/bin/python " + " ".join(sys.argv))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

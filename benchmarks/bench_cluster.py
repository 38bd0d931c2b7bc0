"""Figure: the same Monte Carlo sweep on this machine and on a Dask cluster (issue 14:
"beyond one machine"), and that both give the same JSON.

Times the whole command, `roomba-dsl dry-run MISSION --trials N --json`, start-up
included: on its own (the local worker pool, two processes from 2,000 trials) and with
``--cluster`` against a LocalCluster this script starts on 127.0.0.1 with two worker
processes of one thread. On a 2-core machine both use the same two cores, so no
speed-up is expected: the figure is the cluster's overhead, and the check is that the
JSON is byte for byte the same. CPU seconds (the command, its forked workers and the
cluster's workers; not the scheduler's bookkeeping) say what the load cannot change
much. Runs alternate (local, cluster, local, ...) so that the
machine's other load falls on both alike; medians and ranges of ``--repeats``.

    python benchmarks/bench_cluster.py [--trials 10000] [--repeats 3] [--mission FILE]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

from distributed import Client, LocalCluster

ROOT = Path(__file__).resolve().parent.parent
MISSION = ROOT / "examples" / "missions" / "paper-table3.mission"


def _children_cpu_s() -> float:
    """CPU seconds of this script's finished children: the command and its forked
    workers (the local pool's), once they have ended."""
    used = resource.getrusage(resource.RUSAGE_CHILDREN)
    return used.ru_utime + used.ru_stime


def _process_cpu_s(pids: list[int]) -> float:
    """CPU seconds so far of running processes (the cluster's workers), from /proc."""
    ticks = 0
    for pid in pids:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        ticks += int(fields[11]) + int(fields[12])  # utime, stime (fields 14 and 15)
    return ticks / os.sysconf("SC_CLK_TCK")


def _command(
    mission: str, trials: int, cluster: str | None, workers: list[int]
) -> tuple[float, float, bytes]:
    """Wall and CPU seconds (the command's own, and the cluster workers') and the JSON."""
    argv = [sys.executable, "-m", "roomba_dsl", "dry-run", mission, "--trials", str(trials)]
    argv += ["--json", *(["--cluster", cluster] if cluster else [])]
    cpu = _children_cpu_s() + _process_cpu_s(workers)
    started = time.perf_counter()
    out = subprocess.run(argv, check=True, capture_output=True).stdout
    wall = time.perf_counter() - started
    return wall, _children_cpu_s() + _process_cpu_s(workers) - cpu, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=10_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--mission", default=str(MISSION.relative_to(ROOT)))
    args = parser.parse_args()
    print(
        f"command: python benchmarks/bench_cluster.py --trials {args.trials} "
        f"--repeats {args.repeats} --mission {args.mission}"
    )
    started = time.perf_counter()
    with LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
    ) as cluster:
        print(f"LocalCluster, 2 worker processes: started in {time.perf_counter() - started:.1f} s")
        with Client(cluster.scheduler_address, set_as_default=False) as client:
            workers = list(client.run(os.getpid).values())
        walls: dict[str, list[float]] = {"local": [], "cluster": []}
        cpus: dict[str, list[float]] = {"local": [], "cluster": []}
        outputs: set[bytes] = set()
        for _ in range(args.repeats):
            for where, address in (("local", None), ("cluster", cluster.scheduler_address)):
                mine = workers if address else []
                wall, cpu, out = _command(str(ROOT / args.mission), args.trials, address, mine)
                walls[where].append(wall)
                cpus[where].append(cpu)
                outputs.add(out)
    print(f"{'where':<8} {'wall s (median)':>16}  {'runs':<20} {'cpu s (median)':>15}  runs")
    for where, times in walls.items():
        runs = " ".join(f"{t:.2f}" for t in times)
        cpu_runs = " ".join(f"{t:.2f}" for t in cpus[where])
        print(
            f"{where:<8} {statistics.median(times):>16.2f}  {runs:<20} "
            f"{statistics.median(cpus[where]):>15.2f}  {cpu_runs}"
        )
    same = "identical" if len(outputs) == 1 else f"DIFFERENT ({len(outputs)} versions)"
    print(f"--json output of all {2 * args.repeats} runs: {same}")


if __name__ == "__main__":
    main()

"""Virtual Roomba speed against real time (target: at least 20x in fast mode).

Two figures, each the median of --repeats runs of --seconds of simulated time with the
line follower's packet list streaming and a wheel command sent after every frame (what
a closed-loop controller does):

- **core**: the device alone in this process (VirtualRoomba.tick + receive, no I/O):
  the ceiling, simulated seconds per wall second;
- **pty, --fast**: `roomba-dsl sim-robot --pty --fast` as its own process, driven over
  the pty by a client that parses every frame (our Link) -- what a test or a dry run
  over the real driver gets. Fast mode paces the simulator at 50x; the figure is the
  speed achieved end to end. ``--pty-speed 1000`` shows the ceiling of that path.

Run:

    .venv/bin/python benchmarks/bench_oi_virtual.py [--seconds 60] [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

from roomba_dsl.map.load import load_map
from roomba_dsl.robot import oi
from roomba_dsl.robot.link import SENSOR_PACKETS, Link
from roomba_dsl.sim.device import PERIOD_S, build_device
from roomba_dsl.sim.pace import FAST_TIME_SCALE

ROOT = Path(__file__).resolve().parent.parent
MAP = str(ROOT / "maps" / "paper.yaml")


def core_speed(seconds: float) -> float:
    world = load_map(MAP)
    device = build_device(world, "A:E")
    device.receive(oi.encode_all([oi.START, oi.FULL, oi.Stream(SENSOR_PACKETS)]))
    ticks = round(seconds / PERIOD_S)
    command = oi.encode(oi.DriveDirect(left_mm_s=-100, right_mm_s=100))  # spin: stays on the map
    start = time.perf_counter()
    for _ in range(ticks):
        device.tick()
        device.receive(command)
    return device.time_s / (time.perf_counter() - start)


def pty_speed(seconds: float, pace: float | None) -> float:
    flags = ["--fast"] if pace is None else ["--speed", str(pace)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "roomba_dsl", "sim-robot", "--map", MAP, "--pty", *flags],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        cwd=ROOT,
    )
    try:
        assert proc.stdout is not None
        url = proc.stdout.readline().strip()
        frames = round(seconds / PERIOD_S)
        with Link(url, time_scale=pace or FAST_TIME_SCALE) as link:
            link.start_stream(SENSOR_PACKETS)
            count = 0
            start = time.perf_counter()
            for _ in link.frames():
                link.drive(-100, 100)
                count += 1
                if count == frames:
                    break
            wall = time.perf_counter() - start
        return count * PERIOD_S / wall
    finally:
        proc.terminate()
        proc.wait(10)


def main() -> int:
    args = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    args.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per run")
    args.add_argument("--repeats", type=int, default=5)
    args.add_argument(
        "--pty-speed", type=float, help="pace the pty run at X instead of --fast (the ceiling)"
    )
    opts = args.parse_args()
    core = statistics.median(core_speed(opts.seconds) for _ in range(opts.repeats))
    pty = statistics.median(pty_speed(opts.seconds, opts.pty_speed) for _ in range(opts.repeats))
    print(f"core (in process, no I/O): {core:,.0f}x real time")
    how = "--fast" if opts.pty_speed is None else f"--speed {opts.pty_speed:g}"
    print(f"pty, sim-robot {how}, closed loop over our Link: {pty:.1f}x real time (target >= 20x)")
    print(f"median of {opts.repeats} runs of {opts.seconds:g} s simulated each")
    print(
        "command: .venv/bin/python benchmarks/bench_oi_virtual.py "
        f"--seconds {opts.seconds:g} --repeats {opts.repeats}"
        + (f" --pty-speed {opts.pty_speed:g}" if opts.pty_speed else "")
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Per-frame cost of the line follower: parse a frame, step the controller, encode the command.

What the robot does every 15 ms, timed frame by frame over --frames recorded frames
(target: 99th percentile under 0.2 ms on this machine; the frame period is 15 ms and a
Raspberry Pi is several times slower).

The frames are recorded first: the controller drives the virtual Roomba in lock step
on maps/paper.yaml (the device in this process, no I/O), taking the actions forward,
left, forward, right, forward, back in turn at the crossroads, so the stream holds line
following, crossroad approaches, turns, corners and searches. Then each run replays the
recorded bytes, one frame's bytes at a time, through ``StreamParser.feed``,
``controller.step`` (and ``begin_action`` at a crossroad, with the same actions) and
``oi.encode(DriveDirect(...))`` with the link's speed clamping, timing each frame with
``perf_counter_ns``. The figures are the median over --repeats runs of each run's
median and 99th percentile.

Run:

    .venv/bin/python benchmarks/bench_controller.py [--frames 100000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import sys
import time
from pathlib import Path

from roomba_dsl.localize.profile import load_profile
from roomba_dsl.map.load import load_map
from roomba_dsl.map.model import Action
from roomba_dsl.robot import controller as ctl
from roomba_dsl.robot import oi
from roomba_dsl.robot.link import SENSOR_PACKETS
from roomba_dsl.sim.device import PERIOD_S, build_device

ROOT = Path(__file__).resolve().parent.parent
MAP = str(ROOT / "maps" / "paper.yaml")
ACTIONS = (Action.FORWARD, Action.LEFT, Action.FORWARD, Action.RIGHT, Action.FORWARD, Action.BACK)


def record(frames: int) -> list[bytes]:
    """The stream bytes of ``frames`` frames of the controller driving the virtual Roomba."""
    config = ctl.ControllerConfig.from_profile(load_profile())
    device = build_device(load_map(MAP), "d2")
    device.receive(oi.encode_all([oi.START, oi.FULL, oi.Stream(SENSOR_PACKETS)]))
    parser = oi.StreamParser(SENSOR_PACKETS)
    actions = itertools.cycle(ACTIONS)
    out: list[bytes] = []
    state: ctl.ControllerState | None = None
    while len(out) < frames:
        chunk = device.tick()
        (frame,) = parser.feed(chunk)
        out.append(chunk)
        if state is None:
            state = ctl.start(frame, config)
            continue
        result = ctl.step(state, frame, config)
        state = result.state
        if any(e.kind is ctl.EventKind.CROSSROAD for e in result.events):
            state = ctl.begin_action(state, next(actions), config)
        if any(e.kind in ctl.STOPPING_EVENTS for e in result.events):
            raise RuntimeError(f"the recording drive stopped: {result.events}")
        device.receive(
            oi.encode(
                oi.DriveDirect(
                    left_mm_s=oi.clamp_speed(result.left_mm_s),
                    right_mm_s=oi.clamp_speed(result.right_mm_s),
                )
            )
        )
    return out


def replay(chunks: list[bytes]) -> list[int]:
    """Nanoseconds per frame: parse + step (+ begin_action) + clamp and encode."""
    config = ctl.ControllerConfig.from_profile(load_profile())
    parser = oi.StreamParser(SENSOR_PACKETS)
    actions = itertools.cycle(ACTIONS)
    (first,) = parser.feed(chunks[0])
    state = ctl.start(first, config)
    clock = time.perf_counter_ns
    step, encode, clamp = ctl.step, oi.encode, oi.clamp_speed
    crossroad = ctl.EventKind.CROSSROAD
    times: list[int] = []
    for chunk in chunks[1:]:
        t0 = clock()
        for frame in parser.feed(chunk):
            result = step(state, frame, config)
            state = result.state
            for event in result.events:
                if event.kind is crossroad:
                    state = ctl.begin_action(state, next(actions), config)
            encode(
                oi.DriveDirect(
                    left_mm_s=clamp(result.left_mm_s), right_mm_s=clamp(result.right_mm_s)
                )
            )
        times.append(clock() - t0)
    return times


def percentile(values: list[int], q: float) -> float:
    ordered = sorted(values)
    return float(ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))])


def main() -> int:
    args = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    args.add_argument("--frames", type=int, default=100_000, help="frames recorded and replayed")
    args.add_argument("--repeats", type=int, default=5)
    opts = args.parse_args()
    chunks = record(opts.frames)
    medians, p99s = [], []
    for _ in range(opts.repeats):
        times = replay(chunks)
        medians.append(statistics.median(times) / 1000.0)
        p99s.append(percentile(times, 0.99) / 1000.0)
    median_us, p99_us = statistics.median(medians), statistics.median(p99s)
    print(
        f"per frame (parse + controller step + command encoding), {opts.frames:,} frames "
        f"({opts.frames * PERIOD_S / 60:.0f} min of driving): median {median_us:.1f} us, "
        f"99th percentile {p99_us:.1f} us (target < 200 us; the frame period is 15,000 us)"
    )
    print(f"median over {opts.repeats} runs")
    print(
        "command: .venv/bin/python benchmarks/bench_controller.py "
        f"--frames {opts.frames} --repeats {opts.repeats}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

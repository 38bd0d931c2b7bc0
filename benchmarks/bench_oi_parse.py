"""OI stream parsing: frames per second over a 100,000-frame capture with line noise,
and how many frames the parser recovers.

The capture: frames of the line follower's packet list (roomba_dsl.robot.link.
SENSOR_PACKETS, 40 bytes a frame) with every frame's values distinct (a frame counter in
the encoders), then line noise: each bit flipped with probability --ber, plus now and
then a burst of junk bytes and a lost byte. It is fed to a StreamParser in 64-byte
chunks (what a serial read returns). Reported:

- throughput: frames per second (median of --repeats runs);
- recovered: frames decoded, against the frames the noise left intact (the most a
  correct parser can find) and against all frames;
- false frames: decoded frames that match no sent frame. The OI's 8-bit sum cannot see
  two bit flips that cancel (+2^k in one byte, -2^k in another), so at a high bit
  error rate a few corrupt frames pass; that is the protocol's limit, not the parser's.

Run:

    .venv/bin/python benchmarks/bench_oi_parse.py [--frames 100000] [--ber 1e-4] [--repeats 5]
"""

from __future__ import annotations

import argparse
import random
import statistics
import sys
import time

from roomba_dsl.robot import oi
from roomba_dsl.robot.link import SENSOR_PACKETS

CHUNK = 64


def build(frames: int, ber: float, seed: int) -> tuple[bytes, list[dict[int, int]], int]:
    """The noisy capture, the sent values, and how many frames the noise left intact."""
    rng = random.Random(seed)
    members = [m for pid in SENSOR_PACKETS for m in oi.members(pid)]
    sent = []
    out = bytearray()
    intact = 0
    for i in range(frames):
        values = {m: rng.randrange(0, 4096) for m in members}
        values.update({7: i % 4, 35: 3, 43: i % 65536, 44: (i // 65536) % 65536, 45: 0})
        sent.append(values)
        frame = bytearray(oi.encode_frame(SENSOR_PACKETS, values))
        touched = False
        for j in range(len(frame)):
            for bit in range(8):
                if rng.random() < ber:
                    frame[j] ^= 1 << bit
                    touched = True
        if rng.random() < ber * 50:  # a lost byte
            del frame[rng.randrange(len(frame))]
            touched = True
        intact += not touched
        out += frame
        if rng.random() < ber * 50:  # a burst of junk between frames (19s included)
            out += bytes(rng.choice((19, rng.randrange(256))) for _ in range(rng.randrange(1, 40)))
    return bytes(out), sent, intact


def parse(data: bytes) -> tuple[list[oi.Frame], oi.ParserStats]:
    parser = oi.StreamParser(SENSOR_PACKETS)
    frames: list[oi.Frame] = []
    for start in range(0, len(data), CHUNK):
        frames += parser.feed(data[start : start + CHUNK])
    parser.flush()
    return frames, parser.stats


def main() -> int:
    args = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    args.add_argument("--frames", type=int, default=100_000)
    args.add_argument("--ber", type=float, default=1e-4, help="bit error rate")
    args.add_argument("--repeats", type=int, default=5)
    args.add_argument("--seed", type=int, default=1)
    opts = args.parse_args()

    data, sent, intact = build(opts.frames, opts.ber, opts.seed)
    times = []
    frames: list[oi.Frame] = []
    for _ in range(opts.repeats):
        start = time.perf_counter()
        frames, stats = parse(data)
        times.append(time.perf_counter() - start)
    median = statistics.median(times)

    def genuine(frame: oi.Frame) -> bool:
        index = frame[43] + 65536 * frame[44]
        return index < len(sent) and sent[index] == dict(frame.values)

    false_frames = sum(1 for f in frames if not genuine(f))
    print(f"capture: {opts.frames} frames, {len(data)} bytes, bit error rate {opts.ber:g}")
    print(
        f"throughput: {len(frames) / median:,.0f} frames/s "
        f"({len(data) / median / 1e6:.1f} MB/s; median of {opts.repeats}, "
        f"{median * 1000:.0f} ms per pass)"
    )
    print(
        f"recovered: {len(frames)} frames = {len(frames) / intact:.2%} of the {intact} the "
        f"noise left intact, {len(frames) / opts.frames:.2%} of all"
    )
    print(
        f"false frames: {false_frames} (corrupt frames the 8-bit checksum cannot see); "
        f"bad checksums rejected: {stats.bad_checksums}"
    )
    print(
        "command: .venv/bin/python benchmarks/bench_oi_parse.py "
        f"--frames {opts.frames} --ber {opts.ber:g} --repeats {opts.repeats} --seed {opts.seed}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

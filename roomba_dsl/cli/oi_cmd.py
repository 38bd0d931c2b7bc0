"""`roomba-dsl sim-robot` (the virtual Roomba) and `roomba-dsl oi decode` (a protocol analyser)."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from types import FrameType
from typing import Any

from roomba_dsl.cli.args import SEED, SPEED_FACTOR, IntRange
from roomba_dsl.errors import UsageError
from roomba_dsl.sim.pace import FAST_TIME_SCALE

MAX_DECODE_BYTES = 10**15


def register(top: Any, groups: dict[str, Any]) -> None:
    """Add `sim-robot` and `oi decode`."""
    sim = top.add_parser(
        "sim-robot",
        help="run a virtual Roomba on a pty or TCP port",
        description=(
            "Serve the device side of the iRobot Open Interface on a simulated floor made "
            "from the map's lines. Prints the port to open (a pty path, or socket://HOST:PORT) "
            "and runs until interrupted or until a scenario closes the port."
        ),
    )
    sim.add_argument("--map", required=True, metavar="MAP", help="the map file (YAML)")
    where = sim.add_mutually_exclusive_group(required=True)
    where.add_argument("--pty", action="store_true", help="serve on a new pseudo-terminal")
    where.add_argument("--tcp", metavar="HOST:PORT", help="listen on HOST:PORT (port 0: any)")
    sim.add_argument(
        "--start",
        metavar="SPEC",
        help="where the robot stands: on a directed path (d1, d1@0.5 m) or at a crossroad "
        "facing a branch (A:E); default: the first path leaving the first crossroad",
    )
    sim.add_argument("--scenario", metavar="FILE", help="obstacles and faults (YAML)")
    sim.add_argument(
        "--seed", type=SEED, metavar="N", help="random seed (overrides the scenario's)"
    )
    pace = sim.add_mutually_exclusive_group()
    pace.add_argument(
        "--speed",
        type=SPEED_FACTOR,
        default=1.0,
        metavar="X",
        help="simulated time per wall time (above 0, at most 1e6)",
    )
    pace.add_argument(
        "--fast",
        action="store_true",
        help=f"run {FAST_TIME_SCALE:g}x faster than real time (for tests)",
    )
    sim.add_argument("--json", action="store_true", help="print the port as a JSON object")
    sim.set_defaults(handler=_sim_robot)

    decode = groups["oi"].add_parser(
        "decode",
        help="decode the stream frames in a captured byte stream",
        description=(
            "Print every valid OI stream frame in CAPTURE as its packets' values, and "
            "count the bytes that had to be skipped. CAPTURE is raw bytes read from the "
            "robot (possibly with the sent bytes mixed in), or the hexdump pyserial's "
            "spy://PORT?file=CAPTURE writes. The packet list comes from the Stream "
            "command in the capture, or from --packets."
        ),
    )
    decode.add_argument("capture", metavar="CAPTURE", help="raw bytes or a spy:// hexdump")
    decode.add_argument(
        "--packets", metavar="IDS", help="comma-separated packet ids streamed, e.g. 7,29,43"
    )
    decode.add_argument("--json", action="store_true", help="JSON Lines, one object per frame")
    decode.add_argument(
        "--max-bytes",
        type=IntRange(1, MAX_DECODE_BYTES),
        metavar="N",
        help="decode only the first N bytes (a device such as /dev/ttyUSB0 never ends; "
        "without this, Ctrl-C ends it after printing what was decoded)",
    )
    decode.set_defaults(handler=_decode)


# -- sim-robot ---------------------------------------------------------------------------


def _parse_tcp(text: str) -> tuple[str, int]:
    host, sep, port_text = text.rpartition(":")
    # isdecimal, not isdigit: int() refuses "²"; and it refuses 4300 digits and more.
    port_ok = port_text.isdecimal() and len(port_text) <= 5 and int(port_text) <= 65535
    if not sep or not host or not port_ok:
        raise UsageError(f"--tcp {text}: expected HOST:PORT", hint="for example 127.0.0.1:7070")
    return host, int(port_text)


def _sim_robot(args: argparse.Namespace) -> int:
    from roomba_dsl.map.load import load_map
    from roomba_dsl.sim.device import build_device, default_start
    from roomba_dsl.sim.scenario import scenario_for_run
    from roomba_dsl.sim.serve import Endpoint, PtyEndpoint, TcpEndpoint, serve

    tcp = _parse_tcp(args.tcp) if args.tcp else None
    the_map = load_map(args.map)
    scenario = scenario_for_run(args.scenario, the_map, args.seed)
    device = build_device(the_map, args.start or default_start(the_map), scenario)
    endpoint: Endpoint = TcpEndpoint(*tcp) if tcp else PtyEndpoint()
    time_scale = FAST_TIME_SCALE if args.fast else args.speed

    def announce(url: str) -> None:
        if args.json:
            transport = "tcp" if tcp else "pty"
            print(json.dumps({"url": url, "transport": transport, "speed": time_scale}))
        else:
            print(url)
        sys.stdout.flush()

    stop = threading.Event()

    def on_term(signum: int, frame: FrameType | None) -> None:
        del signum, frame
        stop.set()

    previous = signal.signal(signal.SIGTERM, on_term)
    try:
        summary = serve(device, endpoint, time_scale=time_scale, stop=stop, ready=announce)
    finally:
        signal.signal(signal.SIGTERM, previous)
    ending = "the port closed (scenario fault)" if summary.port_closed else "stopped"
    print(
        f"sim-robot: {ending} after {summary.simulated_s:.2f} s simulated in "
        f"{summary.wall_s:.2f} s ({summary.time_scale:.1f}x real time), "
        f"{summary.frames_sent} stream frames sent",
        file=sys.stderr,
    )
    return 0


# -- oi decode ---------------------------------------------------------------------------


def _decode(args: argparse.Namespace) -> int:
    # Imported here: the OI tables are for this command only (every command starts
    # by building the whole parser, so this module is imported by all of them).
    from roomba_dsl.cli.oi_decode import decode

    return decode(args)

"""`roomba-dsl sim-robot` (the virtual Roomba) and `roomba-dsl oi decode` (a protocol analyser)."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from collections.abc import Callable
from types import FrameType
from typing import Any, TextIO

from roomba_dsl.cli.args import SEED, SPEED_FACTOR, IntRange
from roomba_dsl.errors import ProtocolError, UsageError
from roomba_dsl.fileio import read_input_chunks
from roomba_dsl.robot import capture as captures
from roomba_dsl.robot import oi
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

READ_BYTES = 1 << 16
"""Read size: a regular file is read in pieces this big; a pipe or device returns what
it has, and what it had is printed before the next read waits."""


def _parse_packets(text: str) -> tuple[int, ...]:
    ids = []
    for part in text.split(","):
        part = part.strip()
        if not part.isdecimal():  # what int() reads ("²" is a digit, not a decimal)
            raise UsageError(
                f"--packets {_clip(text)}: {_clip(part)!r} is not a packet id",
                hint="for example 7,29,43",
            )
        pid = int(part) if len(part) <= 4 else -1  # int() refuses 4300 digits and more
        if not oi.is_packet_id(pid):
            raise UsageError(
                f"--packets {_clip(text)}: unknown sensor packet id {_clip(part)}",
                hint="the OI has packets 7..58 and groups 0..6, 100, 101, 106, 107",
            )
        ids.append(pid)
    problem = captures.stream_list_problem(ids)
    if problem:
        raise UsageError(
            f"--packets {_clip(text)}: {problem}",
            hint="a stream frame carries at most 255 bytes of ids and data: list the "
            "packets the Stream command asked for, e.g. 7,29,43",
        )
    return tuple(ids)


def _clip(text: str) -> str:
    return text if len(text) <= 40 else text[:37] + "..."


def _decode(args: argparse.Namespace) -> int:
    packets = _parse_packets(args.packets) if args.packets else None
    decoder = captures.CaptureDecoder(packets)
    table = _FrameWriter(sys.stdout, as_json=args.json)
    try:
        for chunk in read_input_chunks(args.capture, "capture file", READ_BYTES, args.max_bytes):
            table.write(decoder.feed(chunk))
        table.write(decoder.finish())
    except KeyboardInterrupt:
        sys.stdout.flush()
        print(_summary(decoder), file=sys.stderr)
        raise
    if decoder.total_bytes == 0:
        raise ProtocolError(f"{args.capture}: the capture is empty")
    if not table.lists_seen:
        raise UsageError(
            f"{args.capture}: no Stream command (148) in the capture to say which packets "
            "are streamed",
            hint="give the streamed packet list, e.g. --packets 7,29,43",
        )
    if not decoder.frames:
        lists = "; ".join(",".join(map(str, ids)) for ids in table.lists_seen)
        raise ProtocolError(
            f"{args.capture}: no valid stream frame for packets {lists} "
            f"in {decoder.total_bytes} bytes"
        )
    print(_summary(decoder), file=sys.stderr)
    return 0


def _summary(decoder: captures.CaptureDecoder) -> str:
    frames = decoder.frames
    return (
        f"{frames} frame{'s' if frames != 1 else ''}, {decoder.skipped_bytes} of "
        f"{decoder.total_bytes} received bytes skipped ({decoder.form.value} capture)"
    )


class _FrameWriter:
    """Prints decoder events as a table per packet list, or as JSON Lines."""

    MAX_LISTS = 10
    """Packet lists kept for the "no valid frame" message (only until a frame comes)."""

    def __init__(self, out: TextIO, as_json: bool) -> None:
        self._out = out
        self._json = as_json
        self._format: Callable[[oi.Frame], str] = _no_segment
        self.lists_seen: list[tuple[int, ...]] = []

    def write(self, events: list[captures.Event]) -> None:
        lines = []
        for event in events:
            if isinstance(event, captures.SegmentStart):
                if len(self.lists_seen) < self.MAX_LISTS:
                    self.lists_seen.append(event.packet_ids)
                if not self._json:
                    lines += _table_header(event)
                ids = event.packet_ids
                self._format = _json_line(ids) if self._json else _table_row(ids)
            else:
                lines.append(self._format(event))
        if lines:
            self._out.write("\n".join(lines) + "\n")
            self._out.flush()


def _table_header(start: captures.SegmentStart) -> list[str]:
    columns = [m for pid in start.packet_ids for m in oi.members(pid)]
    ids = ",".join(map(str, start.packet_ids))
    return [
        f"# packets {ids} from byte {start.offset}",
        "  offset " + " ".join(f"{c:>6}" for c in columns),
    ]


def _table_row(packet_ids: tuple[int, ...]) -> Callable[[oi.Frame], str]:
    columns = [m for pid in packet_ids for m in oi.members(pid)]
    row = "{:>8} " + " ".join("{:>6}" for _ in columns)

    def format_row(frame: oi.Frame) -> str:
        values = frame.values
        return row.format(frame.offset, *[values[c] for c in columns])

    return format_row


def _json_line(packet_ids: tuple[int, ...]) -> Callable[[oi.Frame], str]:
    # What json.dumps gives for the frame's {id: int} in its order, at a third of the
    # cost: a frame's keys are its list's members, first appearance first.
    keys = dict.fromkeys(m for pid in packet_ids for m in oi.members(pid))
    line = "{" + ", ".join(f'"{k}": %d' for k in keys) + "}"

    def format_line(frame: oi.Frame) -> str:
        return line % tuple(frame.values.values())

    return format_line


def _no_segment(frame: oi.Frame) -> str:
    raise AssertionError("a frame before its packet list")  # the decoder promises order

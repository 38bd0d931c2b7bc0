"""`oi decode`: the stream frames in a captured byte stream, as a table or JSON Lines."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import TextIO

from roomba_dsl.errors import ProtocolError, UsageError
from roomba_dsl.fileio import read_input_chunks
from roomba_dsl.robot import capture as captures
from roomba_dsl.robot import oi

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


def decode(args: argparse.Namespace) -> int:
    """`oi decode`: print the stream frames of a capture."""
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

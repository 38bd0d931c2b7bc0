"""Captured OI traffic decoded into stream frames: the core of `roomba-dsl oi decode`.

Stage: pure analysis. Input: the bytes of a capture file; output: a :class:`Capture`
(its stream frames, and what had to be skipped). Two capture forms are read:

- **raw bytes** as read from the port (or both directions mixed); the packet list
  comes from the caller or from Stream commands found in the bytes, each kept only if
  frames of its list follow it (a 148 inside sensor data can look like a command);
- **pyserial's spy hexdump** (``spy:///dev/ttyUSB0?file=capture.txt``: lines like
  ``000003.001 TX   0000  94 02 1D 0D ...``): received and sent bytes are apart, so
  the Stream commands are read from the sent side exactly. (pyserial's ``&raw``
  option opens its file in text mode and cannot write bytes on Python 3.)
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

from roomba_dsl.robot.oi import (
    CommandParser,
    Frame,
    Opcode,
    Stream,
    StreamParser,
    frame_length,
    is_packet_id,
)

CONFIRM_FRAMES = 16
"""A Stream command found in raw bytes counts if a frame of it follows within this many."""


@dataclass(frozen=True, slots=True)
class CaptureSegment:
    """Part of a capture's received bytes decoded with one packet list (from ``offset``)."""

    offset: int
    packet_ids: tuple[int, ...]
    frames: tuple[Frame, ...]


@dataclass(frozen=True, slots=True)
class Capture:
    """A decoded capture: its segments in order and the number of received bytes.

    ``Frame.offset`` counts in the received bytes (for a spy hexdump, the RX side).
    """

    segments: tuple[CaptureSegment, ...]
    total_bytes: int
    form: str
    """"raw" or "spy"."""

    @property
    def frames(self) -> tuple[Frame, ...]:
        return tuple(f for s in self.segments for f in s.frames)

    @property
    def frame_bytes(self) -> int:
        return sum(len(s.frames) * frame_length(s.packet_ids) for s in self.segments)

    @property
    def skipped_bytes(self) -> int:
        """Bytes that were not part of a valid frame (junk, commands, corrupt frames)."""
        return self.total_bytes - self.frame_bytes


def decode(data: bytes, packet_ids: Sequence[int] | None = None) -> Capture:
    """Decode a capture file's bytes, raw or a spy hexdump (told apart by content).

    Args:
        packet_ids: the streamed list; None to take it from the capture's Stream commands.
    Returns:
        The capture; without ``packet_ids`` and without a Stream command it has no
        segments.
    Raises:
        ValueError: an unknown packet id in ``packet_ids``.
    """
    spy = read_spy_hexdump(data)
    if spy is None:
        return decode_raw(data, packet_ids)
    received, streams = spy
    if packet_ids is not None:
        streams = [(0, tuple(packet_ids))]
    return Capture(_segments(received, streams), len(received), "spy")


def decode_raw(data: bytes, packet_ids: Sequence[int] | None = None) -> Capture:
    """Like :func:`decode` for raw bytes."""
    if packet_ids is not None:
        return Capture(_segments(data, [(0, tuple(packet_ids))]), len(data), "raw")
    confirmed: list[tuple[int, tuple[int, ...]]] = []
    for _, end, ids in find_stream_commands(data):
        # Believed when a frame of its list follows soon (other commands and frames of
        # an earlier list may come first); a 148 in sensor data rarely passes that.
        window = CONFIRM_FRAMES * frame_length(ids) + 256
        if StreamParser(ids).feed(data[end : end + window]):
            confirmed.append((end, ids))
    return Capture(_segments(data, confirmed), len(data), "raw")


def _segments(
    data: bytes, streams: Sequence[tuple[int, tuple[int, ...]]]
) -> tuple[CaptureSegment, ...]:
    out = []
    for i, (start, ids) in enumerate(streams):
        stop = streams[i + 1][0] if i + 1 < len(streams) else len(data)
        frames = StreamParser(ids, start_offset=start).feed(data[start:stop])
        out.append(CaptureSegment(start, ids, tuple(frames)))
    return tuple(out)


def find_stream_commands(data: bytes) -> list[tuple[int, int, tuple[int, ...]]]:
    """Places in ``data`` that read as a Stream command: (start, end, packet ids).

    Candidates only: 148, then n >= 1, then n known packet ids whose frame length fits
    the frame's length byte.
    """
    out = []
    pos = data.find(Opcode.STREAM)
    while pos >= 0:
        if pos + 1 < len(data):
            n = data[pos + 1]
            ids = tuple(data[pos + 2 : pos + 2 + n])
            if (
                n >= 1
                and len(ids) == n
                and all(is_packet_id(i) for i in ids)
                and frame_length(ids) - 3 <= 255
            ):
                out.append((pos, pos + 2 + n, ids))
        pos = data.find(Opcode.STREAM, pos + 1)
    return out


_SPY_LINE = re.compile(rb"^\d+\.\d{3} (RX|TX)   ([0-9A-F]{4})  (.{49})", re.MULTILINE)
_SPY_START = re.compile(rb"\A\s*\d+\.\d{3} \S")
_HEX = re.compile(rb"[0-9A-F]{2}")


def read_spy_hexdump(data: bytes) -> tuple[bytes, list[tuple[int, tuple[int, ...]]]] | None:
    """The received bytes and the Stream commands sent, from a spy hexdump; None if not one.

    Each Stream command comes with the number of bytes received before it was sent, so
    a stream list applies from there on. Control lines (RTS, flushInput ...) and
    ``RX <empty>`` lines are skipped.
    """
    if not _SPY_START.match(data):
        return None
    received = bytearray()
    streams: list[tuple[int, tuple[int, ...]]] = []
    commands = CommandParser()
    seen = False
    for match in _SPY_LINE.finditer(data):
        seen = True
        chunk = bytes(int(h, 16) for h in _HEX.findall(match.group(3)))
        if match.group(1) == b"RX":
            received += chunk
            continue
        for command in commands.feed(chunk):
            if isinstance(command, Stream) and command.packet_ids:
                ids = tuple(i for i in command.packet_ids if is_packet_id(i))
                if ids:
                    streams.append((len(received), ids))
    return (bytes(received), streams) if seen else None

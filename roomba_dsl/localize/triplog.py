"""Trip logs: JSON Lines of segments ▶ :class:`Segment` values, and back.

One record per crossroad reached::

    {"action": "forward" | "back" | "left" | "right" | null, "samples": [[t, x, y, phi], ...],
     "stripes": 2}

``samples`` is the odometry of the segment driven to reach that crossroad (seconds,
metres, radians) and ``action`` the action commanded at the crossroad where the segment
began (null for the first segment); ``stripes``, where present, the stripes of the tape
mark read just before the crossroad (0: none; absent: the robot did not read marks).
Odometry is continuous across records. Records may
carry other keys (the executor adds ``"crossroad"``, ``"event"``...); they are kept
but not interpreted, and records without ``"samples"`` (events) are not segments. The
executor ends its logs with an ``{"event": "end", ...}`` record; :class:`TripLog` says
whether a log has it. Malformed input is a :class:`~roomba_dsl.errors.TripLogError`
naming ``file:line``: a record nested too deep, a sample value that is not finite or
beyond :data:`~roomba_dsl.map.recording.MAX_ODOMETRY`, among others.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
import numpy.typing as npt

from roomba_dsl.errors import TripLogError, UsageError
from roomba_dsl.fileio import read_input_bytes, write_text_atomic
from roomba_dsl.map.model import Action
from roomba_dsl.map.recording import MAX_ODOMETRY

FloatArray = npt.NDArray[np.float64]
MAX_BYTES = 512 * 1024 * 1024
_ACTIONS = {action.word: action for action in Action}


@dataclass(frozen=True, eq=False)
class Segment:
    """One segment record of a trip log.

    Attributes:
        action: the action commanded where the segment began (None only for the first).
        samples: ``(n, 4)`` odometry rows ``t, x, y, phi``, n >= 2.
        extra: the record's other keys, as read.
        line: the line it came from (0 when made in memory).
        stripes: the tape mark read at the crossroad reached (None: not read).
    """

    action: Action | None
    samples: FloatArray
    extra: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    line: int = 0
    stripes: int | None = None


@dataclass(frozen=True, slots=True)
class TripLog:
    """A trip log as read: its segments, and whether the run that wrote it finished.

    Attributes:
        segments: the segment records, in order.
        events: how many records were events (the executor writes them; a log made
            of segments alone, as the synthetic trips of paper_run.py, has none).
        ended: whether an ``{"event": "end"}`` record is among them.
        map_file: the map file its ``{"event": "run", "map": ...}`` record names, as
            the run that wrote it was given it (None: no such record).
    """

    segments: tuple[Segment, ...]
    events: int = 0
    ended: bool = False
    map_file: str | None = None

    @property
    def unfinished(self) -> bool:
        """An executor's log without its ``end`` record: the run was killed or crashed."""
        return self.events > 0 and not self.ended


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number JSON allows")


def parse_trip_log(file: str, text: str) -> tuple[Segment, ...]:
    """The segments of a trip log's text, in order (see :func:`parse_trip`)."""
    return parse_trip(file, text).segments


def parse_trip(file: str, text: str) -> TripLog:
    """A trip log's text, read.

    Raises:
        TripLogError: a line that is not a JSON object (or is nested too deep), an
            unknown action, samples that are not rows of four finite numbers within
            ±:data:`~roomba_dsl.map.recording.MAX_ODOMETRY`, fewer than two samples,
            time going backwards, a null action after the first segment, or no
            segment at all; the message names ``file:line``.
    """
    segments: list[Segment] = []
    events = 0
    ended = False
    map_file: str | None = None
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        record = _record(file, number, line)
        if "samples" not in record:
            events += 1  # an event record, not a segment
            ended = ended or record.get("event") == "end"
            named = record.get("map")
            if record.get("event") == "run" and isinstance(named, str) and map_file is None:
                map_file = named
            continue
        segment = _segment(file, number, record)
        if segments and segment.action is None:
            raise TripLogError(
                f'{file}:{number}: "action" is null, but only the first segment may have no action'
            )
        segments.append(segment)
    if not segments:
        raise TripLogError(f'{file}: no segment records (lines with "samples")')
    return TripLog(tuple(segments), events, ended, map_file)


def _record(file: str, number: int, line: str) -> dict[str, Any]:
    try:
        record = json.loads(line, parse_constant=_reject_constant)
    except RecursionError:
        # json's decoder recurses once per level; a record is a few levels deep.
        raise TripLogError(
            f"{file}:{number}: nested too deep to be a trip log record "
            '(a record is {"action": ..., "samples": [[t, x, y, phi], ...]})'
        ) from None
    except ValueError as exc:
        raise TripLogError(f"{file}:{number}: not a JSON record: {exc}") from exc
    if not isinstance(record, dict):
        raise TripLogError(
            f"{file}:{number}: a record is a JSON object, got {type(record).__name__}"
        )
    return record


def _segment(file: str, number: int, record: dict[str, Any]) -> Segment:
    where = f"{file}:{number}"
    raw_action = record.get("action")
    action: Action | None = None
    if raw_action is not None:
        if not isinstance(raw_action, str) or raw_action not in _ACTIONS:
            raise TripLogError(
                f"{where}: action {raw_action!r} is not one of {', '.join(_ACTIONS)} or null"
            )
        action = _ACTIONS[raw_action]
    rows = record["samples"]
    if not isinstance(rows, list) or len(rows) < 2:
        raise TripLogError(f'{where}: "samples" must be a list of at least two [t, x, y, phi] rows')
    for i, row in enumerate(rows):
        if (
            not isinstance(row, list)
            or len(row) != 4
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in row)
        ):
            raise TripLogError(
                f"{where}: sample {i} is {_short(row)}; expected [t, x, y, phi] numbers"
            )
        if not all(abs(v) <= MAX_ODOMETRY for v in row):  # JSON ints may exceed any float
            raise TripLogError(
                f"{where}: sample {i} has a value that is not a finite number within "
                f"±{MAX_ODOMETRY:,.0f}; odometry is seconds, metres and radians of one drive"
            )
    samples = np.asarray(rows, dtype=float)
    backwards = np.flatnonzero(np.diff(samples[:, 0]) < 0)
    if backwards.size:
        i = int(backwards[0]) + 1
        raise TripLogError(
            f"{where}: time goes backwards at sample {i} ({samples[i, 0]} < {samples[i - 1, 0]})"
        )
    stripes = record.get("stripes")
    if stripes is not None and (
        not isinstance(stripes, int) or isinstance(stripes, bool) or not 0 <= stripes <= 99
    ):
        raise TripLogError(
            f'{where}: "stripes" is {_short(stripes)}; expected the number of stripes read '
            "(0 to 99) or null"
        )
    extra = {k: v for k, v in record.items() if k not in ("action", "samples", "stripes")}
    return Segment(action, samples, MappingProxyType(extra), number, stripes)


def read_trip_log(file: str) -> tuple[Segment, ...]:
    """The segments of a trip log file (see :func:`read_trip`)."""
    return read_trip(file).segments


def read_trip(file: str) -> TripLog:
    """Read and parse a trip log file (see :func:`parse_trip`).

    Raises:
        UsageError: the file cannot be read.
        TripLogError: it is malformed.
    """
    data = read_input_bytes(file, "trip log", limit=MAX_BYTES + 1)
    if len(data) > MAX_BYTES:
        raise UsageError(f"{file}: larger than {MAX_BYTES // (1024 * 1024)} MiB")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise TripLogError(f"{file}:{line}: not UTF-8 text") from exc
    return parse_trip(file, text)


def format_record(segment: Segment) -> str:
    """One JSON line for ``segment`` (extra keys first, then action and samples)."""
    record: dict[str, Any] = dict(segment.extra)
    record["action"] = segment.action.word if segment.action else None
    if segment.stripes is not None:
        record["stripes"] = segment.stripes
    record["samples"] = [
        [_round(v, 4) for v in row[:1]] + [_round(v, 6) for v in row[1:]]
        for row in segment.samples.tolist()
    ]
    return json.dumps(record, separators=(",", ":"), allow_nan=False)


def format_trip_log(segments: Iterable[Segment]) -> str:
    return "".join(format_record(s) + "\n" for s in segments)


def write_trip_log(file: str, segments: Iterable[Segment]) -> None:
    """Write a trip log atomically. Raises OSError for the caller to map."""
    write_text_atomic(file, format_trip_log(segments))


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _round(value: float, digits: int) -> float:
    rounded = round(value, digits)
    return 0.0 if rounded == 0 else rounded  # no "-0.0" in files

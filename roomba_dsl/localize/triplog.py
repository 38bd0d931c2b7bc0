"""Trip logs: JSON Lines of segments ▶ :class:`Segment` values, and back.

One record per crossroad reached::

    {"action": "forward" | "back" | "left" | "right" | null, "samples": [[t, x, y, phi], ...]}

``samples`` is the odometry of the segment driven to reach that crossroad (seconds,
metres, radians) and ``action`` the action commanded at the crossroad where the segment
began (null for the first segment). Odometry is continuous across records. Records may
carry other keys (the executor adds ``"crossroad"``, ``"event"``...); they are kept
but not interpreted, and records without ``"samples"`` (events) are not segments.
Malformed input is a :class:`~roomba_dsl.errors.TripLogError` naming ``file:line``.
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
    """

    action: Action | None
    samples: FloatArray
    extra: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    line: int = 0


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number JSON allows")


def parse_trip_log(file: str, text: str) -> tuple[Segment, ...]:
    """The segments of a trip log's text, in order.

    Raises:
        TripLogError: a line that is not a JSON object, an unknown action, samples that
            are not rows of four finite numbers, fewer than two samples, time going
            backwards, a null action after the first segment, or no segment at all;
            the message names ``file:line``.
    """
    segments: list[Segment] = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line, parse_constant=_reject_constant)
        except ValueError as exc:
            raise TripLogError(f"{file}:{number}: not a JSON record: {exc}") from exc
        if not isinstance(record, dict):
            raise TripLogError(
                f"{file}:{number}: a record is a JSON object, got {type(record).__name__}"
            )
        if "samples" not in record:
            continue  # an event record, not a segment
        segment = _segment(file, number, record)
        if segments and segment.action is None:
            raise TripLogError(
                f'{file}:{number}: "action" is null, but only the first segment may have no action'
            )
        segments.append(segment)
    if not segments:
        raise TripLogError(f'{file}: no segment records (lines with "samples")')
    return tuple(segments)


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
            raise TripLogError(f"{where}: sample {i} is {row!r}; expected [t, x, y, phi] numbers")
    samples = np.asarray(rows, dtype=float)
    if not np.isfinite(samples).all():
        bad = int(np.argmax(~np.isfinite(samples).all(axis=1)))
        raise TripLogError(f"{where}: sample {bad} is not finite")
    backwards = np.flatnonzero(np.diff(samples[:, 0]) < 0)
    if backwards.size:
        i = int(backwards[0]) + 1
        raise TripLogError(
            f"{where}: time goes backwards at sample {i} ({samples[i, 0]} < {samples[i - 1, 0]})"
        )
    extra = {k: v for k, v in record.items() if k not in ("action", "samples")}
    return Segment(action, samples, MappingProxyType(extra), number)


def read_trip_log(file: str) -> tuple[Segment, ...]:
    """Read and parse a trip log file (see :func:`parse_trip_log`).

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
    return parse_trip_log(file, text)


def format_record(segment: Segment) -> str:
    """One JSON line for ``segment`` (extra keys first, then action and samples)."""
    record: dict[str, Any] = dict(segment.extra)
    record["action"] = segment.action.word if segment.action else None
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


def _round(value: float, digits: int) -> float:
    rounded = round(value, digits)
    return 0.0 if rounded == 0 else rounded  # no "-0.0" in files

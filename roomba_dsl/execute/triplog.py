"""The executor's trip log: JSON Lines written as the robot drives, safe against crashes.

Each crossroad adds a segment record (the localization's trip log format, so
`roomba-dsl localize` reads executor logs as they are) followed by the executor's event
records (``{"event": "replan", ...}``). The file is written as ``FILE.partial``, flushed
and fsynced after every crossroad, so a crash loses at most the record being written;
:meth:`TripLogWriter.close` appends an ``end`` record and renames it to ``FILE``. A
``.partial`` file is therefore never mistaken for a complete log.
"""

from __future__ import annotations

import json
import os
from typing import IO, Any

import numpy as np
import numpy.typing as npt

from roomba_dsl.errors import UsageError
from roomba_dsl.localize.triplog import Segment as LogSegment
from roomba_dsl.localize.triplog import format_record
from roomba_dsl.map.model import Action


class TripLogWriter:
    """Appends trip log records to ``path`` (via ``path.partial``).

    Raises:
        UsageError: the file cannot be created.
    """

    def __init__(self, path: str) -> None:
        self.path = path
        self.partial = path + ".partial"
        try:
            self._out: IO[str] | None = open(self.partial, "w", encoding="utf-8")  # noqa: SIM115
        except OSError as exc:
            raise UsageError(f"{path}: cannot write the trip log: {exc.strerror or exc}") from exc

    def segment(
        self, action: Action | None, samples: npt.NDArray[np.float64], **extra: Any
    ) -> None:
        """A segment record: the odometry driven to reach a crossroad."""
        self._write(format_record(LogSegment(action, samples, extra)))

    def event(self, kind: str, **detail: Any) -> None:
        """An executor event record."""
        self._write(json.dumps({"event": kind, **detail}, separators=(",", ":"), default=str))

    def flush(self) -> None:
        """Make everything written so far durable (once per crossroad)."""
        if self._out is None:
            return
        self._out.flush()
        os.fsync(self._out.fileno())

    def close(self, outcome: str) -> None:
        """Write the ``end`` record and give the log its final name."""
        if self._out is None:
            return
        self.event("end", outcome=outcome)
        self.flush()
        self._out.close()
        self._out = None
        os.replace(self.partial, self.path)

    def abort(self) -> None:
        """Close without finishing: the ``.partial`` file stays, marked as incomplete."""
        if self._out is None:
            return
        self.flush()
        self._out.close()
        self._out = None

    def __enter__(self) -> TripLogWriter:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        # Only a finished run renames the log; anything else leaves FILE.partial.
        self.abort()

    def _write(self, line: str) -> None:
        if self._out is None:
            raise RuntimeError("trip log already closed")
        self._out.write(line + "\n")

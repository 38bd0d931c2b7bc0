"""The executor's trip log: JSON Lines written as the robot drives, safe against crashes.

Each crossroad adds a segment record (the localization's trip log format, so
`roomba-dsl localize` reads executor logs as they are) followed by the executor's event
records (``{"event": "replan", ...}``). The file is written as ``FILE.partial``, flushed
and fsynced after every crossroad, so a crash loses at most the record being written;
:meth:`TripLogWriter.close` appends an ``end`` record and renames it to ``FILE``. A
``.partial`` file is therefore never mistaken for a complete log.

A ``FILE.partial`` already there is the log of a run that never finished (killed, power
lost): it is kept, renamed to ``FILE.partial.1`` (or the first free ``.2``, ``.3`` ...),
and :attr:`TripLogWriter.kept_partial` says where, for the CLI to warn. The path is
checked by :func:`check_log_path` before anything drives, so a run never ends in a
rename that cannot be done.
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

MAX_KEPT_PARTIALS = 1000
"""Stale ``FILE.partial.N`` kept at most; past that a new run refuses to start."""


def check_log_path(path: str) -> str:
    """Where a trip log named ``path`` is written: ``path`` itself, or the file a symlink
    points to (so the link stays a link). Call it before driving.

    Raises:
        UsageError: ``path`` is a folder or another non-regular file (the log is
            renamed onto it at the end), or its folder is missing or not writable.
    """
    target = os.path.realpath(path)
    if os.path.isdir(target):
        raise UsageError(
            f"{path}: is a folder, not a trip log file", hint=f"e.g. --log {path}/trip.jsonl"
        )
    if os.path.exists(target) and not os.path.isfile(target):
        raise UsageError(
            f"{path}: not a regular file; a trip log is written beside it and renamed onto it",
            hint="name a file in a folder",
        )
    folder = os.path.dirname(target)
    if not os.path.isdir(folder):
        raise UsageError(f"{path}: no such folder {folder}")
    if not os.access(folder, os.W_OK):
        raise UsageError(f"{path}: cannot write in the folder {folder}")
    return target


class TripLogWriter:
    """Appends trip log records to ``path`` (via ``path.partial``); see the module
    docstring for a stale ``.partial`` and symlinks.

    Raises:
        UsageError: the path is unusable (:func:`check_log_path`) or the file cannot be
            created.
    """

    def __init__(self, path: str) -> None:
        self.path = check_log_path(path)
        self.partial = self.path + ".partial"
        self.kept_partial = _keep_stale(self.partial)
        """Where a stale ``.partial`` from an unfinished run was moved (None: none was)."""
        try:
            self._out: IO[str] | None = open(self.partial, "x", encoding="utf-8")  # noqa: SIM115
        except OSError as exc:
            raise UsageError(f"{path}: cannot write the trip log: {exc.strerror or exc}") from exc

    def segment(
        self,
        action: Action | None,
        samples: npt.NDArray[np.float64],
        stripes: int | None = None,
        **extra: Any,
    ) -> None:
        """A segment record: the odometry driven to reach a crossroad, and the tape
        mark read there (None: not read)."""
        self._write(format_record(LogSegment(action, samples, extra, stripes=stripes)))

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


def _keep_stale(partial: str) -> str | None:
    """Move a ``partial`` left by an unfinished run to the first free ``partial.N``."""
    if not os.path.lexists(partial):
        return None
    for number in range(1, MAX_KEPT_PARTIALS + 1):
        kept = f"{partial}.{number}"
        if not os.path.lexists(kept):
            try:
                os.rename(partial, kept)
            except OSError as exc:
                raise UsageError(
                    f"{partial}: left by an unfinished run, and cannot be kept as {kept}: "
                    f"{exc.strerror or exc}"
                ) from exc
            return kept
    raise UsageError(
        f"{partial}: left by an unfinished run, and {MAX_KEPT_PARTIALS} older ones are kept "
        "beside it already",
        hint=f"delete or move {partial}.*",
    )

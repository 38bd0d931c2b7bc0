"""One error family for the whole toolchain, with source locations.

Every error the library raises on purpose is a :class:`RoombaDslError`; the CLI maps
each to an exit code (``exit_code``) and renders it. Foreign exceptions (OSError,
yaml, lark, serial) are translated at the edge that calls the foreign code, with
``raise ... from exc``::

    RoombaDslError                     exit
    ├── UsageError                        2  bad arguments, missing or unreadable files
    │   └── ClusterError                     a Dask scheduler cannot be reached, has no
    │                                        workers, or its workers cannot run the trials
    ├── DiagnosticsError                  1  one or more Diagnostics with spans
    │   ├── MapError                         the map file is wrong
    │   ├── MissionSyntaxError               the mission does not parse
    │   ├── MissionError                     the mission does not fit the map
    │   ├── ScenarioError                    a virtual-robot scenario file is wrong
    │   └── ProfileError                     a robot profile file is wrong
    ├── PlanError                         1  no route (goal unreachable, avoided away)
    ├── TripLogError                      1  a trip log or recording is malformed
    └── RobotError                        1  the robot or its link failed at run time, or
        │                                    a robot was driven out of turn (perform() away
        │                                    from a crossroad, driving before connect())
        ├── LinkError                        the port vanished, or no valid frame came
        │   └── PortError                 2  the serial port cannot be opened (I/O)
        └── ProtocolError                    the OI byte stream cannot be understood
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from dataclasses import dataclass
from enum import Enum

SUGGESTION_CUTOFF = 0.6
"""How alike (difflib's ratio, 0 to 1) a known name must be to a misspelt one to be
offered: "storee" -> "store" is 0.91, "bb" -> "b" 0.67, "melt" -> "wheel_drop" 0.29."""


class Severity(Enum):
    """How bad a diagnostic is."""

    ERROR = "error"
    """The input cannot be used."""
    WARNING = "warning"
    """The input works, but probably not as meant."""


@dataclass(frozen=True, slots=True)
class Span:
    """A place in a source file; lines and columns count from 1."""

    file: str
    line: int
    column: int
    end_line: int | None = None
    end_column: int | None = None

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.column}"


@dataclass(frozen=True, slots=True)
class Diagnostic:
    """One problem found in an input file: data, rendered by the CLI."""

    code: str
    message: str
    span: Span | None = None
    hint: str | None = None
    severity: Severity = Severity.ERROR

    def render(self) -> str:
        """The one-line form `file:line:col: error[CODE]: message`."""
        where = f"{self.span}: " if self.span else ""
        return f"{where}{self.severity.value}[{self.code}]: {self.message}"

    def to_json(self) -> dict[str, object]:
        return {
            "severity": self.severity.value,
            "code": self.code,
            "message": self.message,
            "file": self.span.file if self.span else None,
            "line": self.span.line if self.span else None,
            "column": self.span.column if self.span else None,
            "hint": self.hint,
        }


def closest(name: str, options: Iterable[str]) -> str | None:
    """The known name most like ``name``, or None when none is alike enough."""
    close = difflib.get_close_matches(name, set(options), n=1, cutoff=SUGGESTION_CUTOFF)
    return close[0] if close else None


def did_you_mean(name: str, options: Iterable[str]) -> str | None:
    """The hint ``did you mean 'x'?`` for the known name most like ``name``, or None."""
    close = closest(name, options)
    return f"did you mean {close!r}?" if close is not None else None


class RoombaDslError(Exception):
    """Base of every error this package raises on purpose."""

    exit_code = 1


class UsageError(RoombaDslError):
    """Bad command-line usage or an input file that cannot be read at all."""

    exit_code = 2

    def __init__(self, message: str, hint: str | None = None) -> None:
        super().__init__(message)
        self.hint = hint


class DiagnosticsError(RoombaDslError):
    """A file was read and found wrong; carries every problem found in one pass."""

    def __init__(self, diagnostics: Iterable[Diagnostic]) -> None:
        self.diagnostics = tuple(diagnostics)
        errors = [d for d in self.diagnostics if d.severity is Severity.ERROR]
        first = (errors or self.diagnostics)[0].render() if self.diagnostics else "invalid input"
        more = len(self.diagnostics) - 1
        super().__init__(first + (f" (and {more} more)" if more > 0 else ""))


class MapError(DiagnosticsError):
    """The map file is wrong (schema or semantics)."""


class MissionSyntaxError(DiagnosticsError):
    """The mission script does not parse."""


class MissionError(DiagnosticsError):
    """The mission parses but does not fit the map."""


class ScenarioError(DiagnosticsError):
    """A scenario file for the virtual Roomba (obstacles, faults) is wrong."""


class ProfileError(DiagnosticsError):
    """A robot profile file is wrong (schema, or the packaged profile is incomplete)."""


class PlanError(RoombaDslError):
    """No route exists for a goal."""


class TripLogError(RoombaDslError):
    """A trip log or a path recording is malformed; the message names file and line."""


class ClusterError(UsageError):
    """A Dask scheduler cannot be reached or has no workers, or its workers cannot run
    the trials (roomba-dsl missing there, another version, a worker lost)."""


class RobotError(RoombaDslError):
    """The robot or its link failed while running, or was driven out of turn."""


class LinkError(RobotError):
    """The serial port cannot be opened or vanished, or the robot sent no valid frame
    for the profile's ``link.frame_timeout_s`` (silence or garbage)."""


class PortError(LinkError):
    """The serial port cannot be opened: missing, busy, refused, not a serial device."""

    exit_code = 2


class ProtocolError(RobotError):
    """The Open Interface byte stream cannot be understood."""

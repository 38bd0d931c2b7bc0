"""argparse types for the numbers on the command line, shared by every command.

Each refuses, while the arguments are parsed, what the command could not use: text
that is not a number, nan and infinities, and values outside the documented range.
argparse turns the refusal into a usage message and exit 2 before any work starts.
"""

from __future__ import annotations

import argparse
import math
import os
import re
from dataclasses import dataclass

from roomba_dsl.fileio import check_output
from roomba_dsl.sim.pace import MAX_TIME_SCALE

MAX_SEED = 2**32 - 1
"""Seeds are 0..4294967295 (the range numpy's legacy seeding takes; dry-run adds the
trial number to the seed, which stays far below 2**63)."""

_WHOLE = re.compile(r"\s*[+-]?\d[\d_]*\s*")


@dataclass(frozen=True, slots=True)
class IntRange:
    """A whole number from ``low`` to ``high``, both included."""

    low: int
    high: int
    hint: str | None = None

    def __call__(self, text: str) -> int:
        expected = f"a whole number from {self.low:,} to {self.high:,}"
        try:
            value = int(text)
        except ValueError:
            if _WHOLE.fullmatch(text):  # more digits than int() takes: far out of range
                message = f"{_short(text)} is out of range: expected {expected}"
                raise _refuse(message, self.hint) from None
            raise _refuse(f"expected {expected}, got {text!r}", self.hint) from None
        if not self.low <= value <= self.high:
            raise _refuse(f"{_short(text)} is out of range: expected {expected}", self.hint)
        return value


@dataclass(frozen=True, slots=True)
class FloatRange:
    """A finite number in ``low``..``high``; ``low`` itself only if ``low_included``."""

    low: float
    high: float
    low_included: bool = True
    hint: str | None = None

    def __call__(self, text: str) -> float:
        low, high = _number(self.low), _number(self.high)
        expected = (
            f"a number from {low} to {high}"
            if self.low_included
            else f"a number above {low}, at most {high}"
        )
        try:
            value = float(text)
        except ValueError:
            raise _refuse(f"expected {expected}, got {text!r}", self.hint) from None
        if not math.isfinite(value):
            raise _refuse(f"{text} is not a finite number: expected {expected}", self.hint)
        too_low = value < self.low or (value == self.low and not self.low_included)
        if too_low or value > self.high:
            raise _refuse(f"{_short(text)} is out of range: expected {expected}", self.hint)
        return value


@dataclass(frozen=True, slots=True)
class GridSize:
    """``ROWSxCOLS``: a grid of at least two crossroads, each side at most ``max_side``."""

    max_side: int

    def __call__(self, text: str) -> tuple[int, int]:
        limits = f"1x2 up to {self.max_side}x{self.max_side} crossroads"
        match = re.fullmatch(r"(\d{1,9})x(\d{1,9})", text.strip())
        if not match:
            raise _refuse(f"expected ROWSxCOLS ({limits}), got {text!r}", "e.g. --grid 10x10")
        rows, cols = int(match[1]), int(match[2])
        if rows * cols < 2 or rows > self.max_side or cols > self.max_side:
            raise _refuse(f"{text} is out of range: {limits}", "e.g. --grid 10x10")
        return rows, cols


@dataclass(frozen=True, slots=True)
class OutputFile:
    """A file a command will write: refused now if the write could not land there
    (a folder, a missing folder, a block device ...), before the command's work."""

    def __call__(self, text: str) -> str:
        try:
            check_output(text)
        except IsADirectoryError:
            raise _refuse(
                f"{text}: is a folder, not a file to write",
                f"name a file in it, e.g. {os.path.join(text, 'NAME')}",
            ) from None
        except FileNotFoundError as exc:
            raise _refuse(f"{text}: {exc.strerror}", "create the folder first") from None
        except OSError as exc:
            raise _refuse(f"{text}: {exc.strerror or exc}", None) from None
        return text


OUTPUT_FILE = OutputFile()
"""The type of every output file option (--out, --plot)."""
SPEED_FACTOR = FloatRange(0, MAX_TIME_SCALE, low_included=False, hint="e.g. 20; 1 is real time")
"""The type of a virtual robot's --speed: simulated time per wall time."""
SEED = IntRange(0, MAX_SEED, hint="any whole number in that range; the same seed repeats a run")
"""The type of every ``--seed``."""


def _number(value: float) -> str:
    return f"{value:,.0f}" if float(value).is_integer() and abs(value) < 1e9 else f"{value:g}"


def _short(text: str) -> str:
    text = text.strip()
    return text if len(text) <= 30 else f"{text[:12]}...{text[-12:]} ({len(text)} characters)"


def _refuse(message: str, hint: str | None) -> argparse.ArgumentTypeError:
    return argparse.ArgumentTypeError(message + (f"\nhint: {hint}" if hint else ""))

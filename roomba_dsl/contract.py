"""The Robot interface the executor drives, and what a drive returns.

A Robot is anything that can follow the line to the next crossroad, perform a turn
action there, and stop: the topological simulator, the OI robot on a virtual Roomba,
or a real Roomba 521. The executor owns every decision; a Robot only acts and reports.
The contract lives below ``execute``, ``sim`` and ``robot``, so the implementations
need not import the room that drives them.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Protocol

import numpy as np
import numpy.typing as npt

from roomba_dsl.map.model import Action, Turn


class SegmentEnd(Enum):
    """How a drive along the line ended."""

    CROSSROAD = "crossroad"
    """Reached the next crossroad; the robot has stopped there and waits for an action."""
    SENSOR_FAULT = "sensor_fault"
    """A line sensor read below the fault threshold (paper: -1); the robot stopped."""
    LINE_LOST = "line_lost"
    """The bounded search did not find the line again; the robot stopped."""
    WHEEL_DROP = "wheel_drop"
    """A wheel dropped (lifted or over an edge); the robot stopped."""
    LINK_LOST = "link_lost"
    """The serial link went away; the wheels were commanded to stop."""
    END = "end"
    """The robot was told to stop (Ctrl-C, the mission's end)."""


@dataclass(frozen=True, slots=True)
class Segment:
    """The result of one drive: odometry from the crossroad left to the one reached.

    Attributes:
        samples: ``(n, 4)`` rows of ``t, x, y, phi`` (seconds, metres, radians); odometry
            is continuous across segments, so later segments carry the drift.
        end: how the drive ended; only CROSSROAD lets the mission go on.
        obstacles: how many times an obstacle stopped the robot on the way (it waits
            until the obstacle is removed, then goes on).
        true_path: the directed path really driven, where the robot knows it (only a
            simulator does); never used for decisions, only logged and scored.
        true_turn: the turn really taken at the crossroad the segment began at (sim only).
        detail: a human-readable note on a fault.
        stripes: the stripes of the tape mark read just before the crossroad reached
            (0: none seen); None when the robot did not read marks (an old log, a
            simulator without marks): then it is no evidence.
    """

    samples: npt.NDArray[np.float64]
    end: SegmentEnd = SegmentEnd.CROSSROAD
    obstacles: int = 0
    true_path: str | None = None
    true_turn: Turn | None = None
    detail: str = ""
    stripes: int | None = None


class Robot(Protocol):
    """What the executor needs of a robot. Construction and connection are the backend's."""

    def drive_to_crossroad(self) -> Segment:
        """Follow the line to the next crossroad, stop there, return the segment driven."""
        ...

    def perform(self, action: Action) -> None:
        """Start the turn ``action`` at the crossroad the robot stands at.

        The manoeuvre ends on the new line; the next :meth:`drive_to_crossroad`
        follows it.
        """
        ...

    def wait(self, seconds: float) -> None:
        """Stand still for ``seconds`` (a mission's `wait`); simulators only count it."""
        ...

    def stop(self) -> None:
        """Stop the wheels; safe to call at any time, more than once."""
        ...

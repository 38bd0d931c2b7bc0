"""Ground truth for a virtual Roomba: which directed path it really arrived on.

Stage: scoring only. Input: the map and a callable giving the robot's true pose (the
virtual Roomba's :attr:`~roomba_dsl.sim.device.VirtualRoomba.state`); output,
at each crossroad, the directed path really driven and the turn really taken before
it. The executor logs and scores these; nothing decides on them.

A robot standing over a crossroad arrived through the branch behind it, and every
branch end holds one path (:meth:`~roomba_dsl.map.model.Map.arriving_by_branch`). That
names the path without following the whole drive, for loops too.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from roomba_dsl.map.model import Branch, Map, Turn
from roomba_dsl.sim.floor import FloorPose

NEAR_CROSSROAD_M = 0.3
"""A robot farther than this from every crossroad is not at one (the truth is None)."""


def arrived_on(the_map: Map, pose: FloorPose) -> str | None:
    """The directed path a robot standing at ``pose`` over a crossroad came in on.

    None when it is not near a crossroad, or no path arrives through the branch
    behind it.
    """
    best = min(
        the_map.crossroads.values(),
        key=lambda c: math.hypot(c.x_m - pose.x_m, c.y_m - pose.y_m),
        default=None,
    )
    if best is None or math.hypot(best.x_m - pose.x_m, best.y_m - pose.y_m) > NEAR_CROSSROAD_M:
        return None
    behind = Branch.nearest(pose.heading_rad + math.pi)
    arrived = the_map.arriving_by_branch(best.name, behind)
    return None if arrived is None else arrived.name


class FloorTruth:
    """The truth callable an :class:`~roomba_dsl.robot.oirobot.OIRobot` takes.

    Args:
        the_map: the map the virtual floor was made from.
        pose: returns the robot's true pose now.
    """

    def __init__(self, the_map: Map, pose: Callable[[], FloorPose]) -> None:
        self._world = the_map
        self._pose = pose
        self._last: str | None = None

    def __call__(self) -> tuple[str | None, Turn | None]:
        path = arrived_on(self._world, self._pose())
        turn = None
        if path is not None and self._last is not None:
            turn = self._world.turn(self._last, path)
        self._last = path
        return path, turn

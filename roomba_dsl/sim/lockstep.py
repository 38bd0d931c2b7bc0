"""An OIRobot on a virtual Roomba in the same process, in lock step: no pty, no wall clock.

For tests and benchmarks of the whole robot side (controller, OIRobot, link, codec)
against the simulated floor: the link reads a :class:`VirtualPort`, which runs one 15 ms
tick per empty read, and the link's clock is the device's, so a drive is deterministic
for a seed and takes milliseconds. ``roomba-dsl run --sim`` uses a real pty instead.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from roomba_dsl.localize.profile import RobotProfile
from roomba_dsl.map.model import Map
from roomba_dsl.robot.link import Link
from roomba_dsl.robot.oi import OIMode
from roomba_dsl.robot.oirobot import OIRobot
from roomba_dsl.sim.scenario import DEFAULT_SCENARIO, Scenario
from roomba_dsl.sim.truth import FloorTruth
from roomba_dsl.sim.virtual_roomba import VirtualPort, VirtualRoomba, build_device


def lockstep_robot(
    world: Map,
    start: str,
    profile: RobotProfile,
    scenario: Scenario = DEFAULT_SCENARIO,
    *,
    mode: OIMode = OIMode.FULL,
    port: Callable[[VirtualRoomba], VirtualPort] = VirtualPort,
    **robot_options: Any,
) -> tuple[OIRobot, VirtualRoomba]:
    """An unconnected OIRobot wired to a new virtual Roomba placed by ``start``.

    Args:
        port: makes the port from the device (tests pass a recording subclass).
        robot_options: passed to :class:`OIRobot` (``on_event``, ``max_segment_s``);
            ``truth`` defaults to the device's ground truth.
    Raises:
        UsageError: ``start`` names nothing on the map.
    """
    device = build_device(world, start, scenario, profile.odometry, profile.marks.layout)
    the_port = port(device)
    link = Link(
        "virtual", mode=mode, opener=lambda url, timeout: the_port, clock=lambda: device.time_s
    )
    robot_options.setdefault("truth", FloorTruth(world, lambda: device.state.pose))
    return OIRobot(link, profile, **robot_options), device

"""OIRobot on the virtual Roomba in lock step (VirtualPort): the Robot the executor drives.

No pty and no wall clock: the link reads the device in the same process, one 15 ms
tick per empty read, so each drive is deterministic and takes milliseconds. Every
drive is bounded by ``max_segment_s`` of robot time.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from roomba_dsl.contract import SegmentEnd
from roomba_dsl.errors import RobotError
from roomba_dsl.execute.dryrun import make_replanner
from roomba_dsl.execute.executor import execute
from roomba_dsl.execute.legs import legs_from_plan
from roomba_dsl.localize.bayes import Localizer
from roomba_dsl.localize.profile import load_profile
from roomba_dsl.localize.shape import path_length
from roomba_dsl.map.load import load_map
from roomba_dsl.map.model import Action, Map
from roomba_dsl.mission.load import compile_mission_file
from roomba_dsl.robot import oi
from roomba_dsl.robot.controller import EventKind
from roomba_dsl.robot.oi import OIMode
from roomba_dsl.robot.oirobot import OIRobot, RobotEvent
from roomba_dsl.sim.device import VirtualPort, VirtualRoomba
from roomba_dsl.sim.floor import FloorParams, Obstacle, WheelCommand
from roomba_dsl.sim.lockstep import lockstep_robot
from roomba_dsl.sim.scenario import Fault, FaultKind, Scenario
from tests.conftest import DATA, ROOT

PROFILE = load_profile()
BOUND_S = 120.0


class RecordingPort(VirtualPort):
    """A VirtualPort that remembers every write attempted, also those that fail."""

    def __init__(self, device: VirtualRoomba) -> None:
        super().__init__(device)
        self.attempts: list[bytes] = []

    def write(self, data: bytes) -> int:
        self.attempts.append(bytes(data))
        return super().write(data)


def virtual(
    world: Map,
    start: str = "d2",
    scenario: Scenario | None = None,
    *,
    mode: OIMode = OIMode.FULL,
    events: list[RobotEvent] | None = None,
    max_segment_s: float = BOUND_S,
) -> tuple[OIRobot, VirtualRoomba, RecordingPort]:
    ports: list[RecordingPort] = []

    def port(device: VirtualRoomba) -> RecordingPort:
        ports.append(RecordingPort(device))
        return ports[0]

    robot, device = lockstep_robot(
        world,
        start,
        PROFILE,
        scenario or Scenario(),
        mode=mode,
        port=port,
        on_event=events.append if events is not None else None,
        max_segment_s=max_segment_s,
    )
    return robot, device, ports[0]


def near(world: Map, device: VirtualRoomba, crossroad: str) -> float:
    c = world.crossroads[crossroad]
    pose = device.state.pose
    return math.hypot(pose.x_m - c.x_m, pose.y_m - c.y_m)


def test_a_drive_ends_standing_over_the_next_crossroad(paper_map: Map) -> None:
    robot, device, _ = virtual(paper_map, "d2")
    with robot:
        segment = robot.drive_to_crossroad()
        assert segment.end is SegmentEnd.CROSSROAD
        assert segment.true_path == "d2"
        assert near(paper_map, device, "A") < 0.03
        assert device.wheels == WheelCommand(0, 0)
    samples = segment.samples
    assert samples.shape[1] == 4
    assert np.all(samples[0] == 0.0)  # the odometry frame starts where the robot did
    assert np.allclose(np.diff(samples[:, 0]), 0.015)  # the stream is the clock
    # d2 is a 4 m loop and the robot started 0.3 m along it.
    assert path_length(samples[:, 1:3]) == pytest.approx(3.7, abs=0.1)
    assert device.mode is OIMode.PASSIVE  # close() hands the robot back


@pytest.mark.parametrize("action", list(Action))
def test_each_action_leaves_by_its_branch_with_continuous_odometry(
    paper_map: Map, action: Action
) -> None:
    robot, device, _ = virtual(paper_map, "d2")
    localizer = Localizer.build(paper_map, PROFILE)
    with robot:
        first = robot.drive_to_crossroad()
        robot.perform(action)
        second = robot.drive_to_crossroad()
    expected = paper_map.depart_for("d2", action.intended_turn)
    assert expected is not None
    assert second.end is SegmentEnd.CROSSROAD
    assert second.true_path == expected.name
    assert second.true_turn is action.intended_turn
    np.testing.assert_array_equal(second.samples[0], first.samples[-1])
    assert np.all(np.diff(second.samples[:, 0]) > 0)
    # The line follower's odometry looks like the map: the shape match picks the path.
    costs = localizer.measure(second.samples).costs_m
    assert localizer.names[int(np.argmin(costs))] in (
        expected.name,
        paper_map.reverse_of(expected.name),
    )
    assert near(paper_map, device, expected.destination) < 0.05


def test_an_obstacle_stops_the_robot_until_it_is_removed(paper_map: Map) -> None:
    a1 = paper_map.directed_paths["a1"].geometry
    x, y = a1[0][0] + 1.2, a1[0][1]
    scenario = Scenario(obstacles=(Obstacle(x, y, 0.1, 0.0, 20.0),))
    events: list[RobotEvent] = []
    robot, _, _ = virtual(paper_map, "A:E", scenario, events=events)
    with robot:
        segment = robot.drive_to_crossroad()
    assert segment.end is SegmentEnd.CROSSROAD and segment.true_path == "a1"
    assert segment.obstacles == 1
    kinds = [e.event.kind for e in events]
    assert kinds.count(EventKind.OBSTACLE) == 1 and kinds.count(EventKind.OBSTACLE_GONE) == 1
    stopped_at = next(e.time_s for e in events if e.event.kind is EventKind.OBSTACLE)
    went_on_at = next(e.time_s for e in events if e.event.kind is EventKind.OBSTACLE_GONE)
    assert went_on_at >= 20.0 > stopped_at
    # It stood still the whole time, short of the obstacle.
    t = segment.samples[:, 0]
    waiting = segment.samples[(t > stopped_at + 0.1) & (t < 20.0)]
    assert np.ptp(waiting[:, 1]) < 0.005 and np.ptp(waiting[:, 2]) < 0.005
    assert x - 0.1 - 0.17 - waiting[0, 1] > -0.01  # it never pushed into it


def test_a_sensor_fault_stops_the_wheels_and_says_which_sensor(paper_map: Map) -> None:
    fault = Fault(FaultKind.SENSOR_ZERO, 5.0, packets=(29,))
    robot, device, port = virtual(paper_map, "d2", Scenario(faults=(fault,)))
    with robot:
        segment = robot.drive_to_crossroad()
        assert segment.end is SegmentEnd.SENSOR_FAULT
        assert "front left" in segment.detail
        assert segment.samples[-1, 0] == pytest.approx(5.0, abs=0.05)
        device.tick()
        assert device.wheels == WheelCommand(0, 0)
        # A stopped robot stays stopped.
        assert robot.drive_to_crossroad().end is SegmentEnd.END
    # close(): the wheels stop, the stream pauses, Start returns the robot to Passive.
    assert oi.decode_commands(port.attempts[-1]) == [
        oi.STOP_WHEELS,
        oi.PauseResume(False),
        oi.START,
    ]


def test_a_wheel_drop_stops_the_robot(paper_map: Map) -> None:
    fault = Fault(FaultKind.WHEEL_DROP, 4.0, 6.0)
    robot, device, _ = virtual(paper_map, "d2", Scenario(faults=(fault,)))
    with robot:
        segment = robot.drive_to_crossroad()
        device.tick()
        assert device.wheels == WheelCommand(0, 0)
    assert segment.end is SegmentEnd.WHEEL_DROP


def test_a_vanished_port_ends_the_drive_after_an_attempt_to_stop(paper_map: Map) -> None:
    fault = Fault(FaultKind.CLOSE_PORT, 5.0)
    robot, _, port = virtual(paper_map, "d2", Scenario(faults=(fault,)))
    with robot:
        segment = robot.drive_to_crossroad()
        assert segment.end is SegmentEnd.LINK_LOST
        assert "vanished" in segment.detail
        assert segment.samples.shape[0] > 100  # what was driven is kept
        robot.stop()  # safe after the port vanished
    attempted = [c for data in port.attempts for c in oi.decode_commands(data)]
    stops = [i for i, c in enumerate(attempted) if c == oi.STOP_WHEELS]
    moving = [
        i for i, c in enumerate(attempted) if isinstance(c, oi.DriveDirect) and c != oi.STOP_WHEELS
    ]
    assert stops and stops[-1] > moving[-1]


def test_safe_mode_drops_to_passive_on_the_tape_and_the_robot_says_so(paper_map: Map) -> None:
    robot, device, _ = virtual(paper_map, "d2", mode=OIMode.SAFE)
    with robot:
        segment = robot.drive_to_crossroad()
    assert segment.end is SegmentEnd.LINK_LOST
    assert "Passive" in segment.detail and "Full mode" in segment.detail
    assert device.wheels == WheelCommand(0, 0)


def test_wait_stands_still_for_the_time_given(paper_map: Map) -> None:
    robot, device, _ = virtual(paper_map, "d2")
    with robot:
        robot.drive_to_crossroad()
        pose, before = device.state.pose, robot.time_s
        robot.wait(2.0)
        assert robot.time_s - before == pytest.approx(2.0, abs=0.016)
        assert device.state.pose == pose
        robot.perform(Action.FORWARD)
        segment = robot.drive_to_crossroad()
    assert segment.true_path == "a1"
    assert segment.samples[0, 0] == pytest.approx(before)


def test_a_drive_without_a_crossroad_is_bounded(paper_map: Map) -> None:
    robot, device, _ = virtual(paper_map, "d2", max_segment_s=3.0)
    with robot:
        segment = robot.drive_to_crossroad()
        device.tick()
        assert device.wheels == WheelCommand(0, 0)
    assert segment.end is SegmentEnd.LINE_LOST
    assert "3 s" in segment.detail


def test_odometry_does_not_notice_the_encoders_wrap(paper_map: Map) -> None:
    lengths = []
    for counts in ((0, 0), (65500, 65520)):
        robot, _, _ = virtual(paper_map, "A:E", Scenario(encoders=counts))
        with robot:
            lengths.append(path_length(robot.drive_to_crossroad().samples[:, 1:3]))
    assert lengths[1] == pytest.approx(lengths[0], abs=0.01)
    assert lengths[0] == pytest.approx(2.5, abs=0.05)


def test_the_robot_protocol_is_used_in_order(paper_map: Map) -> None:
    robot, _, _ = virtual(paper_map, "d2")
    with pytest.raises(RobotError, match="not connected"):
        robot.drive_to_crossroad()
    with robot:
        with pytest.raises(RobotError, match="crossroad"):
            robot.perform(Action.LEFT)
        robot.drive_to_crossroad()
        with pytest.raises(RobotError, match="perform"):
            robot.drive_to_crossroad()


def test_the_warehouse_delivery_runs_on_a_floor_with_crossroad_marks(warehouse_map: Map) -> None:
    """Dead ends, a bend and T-junctions: the marks make each one a crossing."""
    compiled = compile_mission_file(str(ROOT / "examples" / "missions" / "deliver.mission"), None)
    assert compiled.plan.start is not None
    robot, _ = lockstep_robot(warehouse_map, compiled.plan.start, PROFILE, max_segment_s=BOUND_S)
    with robot:
        result = execute(
            legs_from_plan(compiled.plan, warehouse_map),
            warehouse_map,
            robot,
            Localizer.build(warehouse_map, PROFILE),
            make_replanner(warehouse_map),
            start=compiled.plan.start,
        )
    assert result.truly_succeeded, result.detail
    assert result.localization_accuracy == 1.0
    assert result.true_paths[4] == "m1" and result.true_paths[-1] == "s2"  # W1, then the store


def test_the_robot_reads_the_tape_marks_of_a_marked_floor() -> None:
    world = load_map(str(ROOT / "maps" / "marked.yaml"))
    robot, _, _ = virtual(world, "A:E")
    read: list[tuple[str | None, int | None]] = []
    with robot:
        # a1 into B (its mark: 1), back on a2 (2), left into c1 (3), then f2 and c2.
        for action in (Action.BACK, Action.LEFT, Action.RIGHT, Action.FORWARD, Action.FORWARD):
            segment = robot.drive_to_crossroad()
            assert segment.end is SegmentEnd.CROSSROAD
            read.append((segment.true_path, segment.stripes))
            robot.perform(action)
    assert [(p, world.arrival_mark(p or "")) for p, _ in read] == read
    assert {count for _, count in read} == {0, 1, 2, 3}


@pytest.mark.parametrize("taped", [True, False], ids=["taped", "untaped"])
def test_a_mark_at_a_crossroad_the_robot_cannot_see_is_read_only_on_a_taped_floor(
    taped: bool,
) -> None:
    """What validate's W201 says: the bend E's mark (b1, 2 stripes) is read where the
    floor has E's stubs; without them the robot takes E as a corner and drives on, and
    the next crossroad it stops at (T, up its stem) reads its own mark (1), not E's."""
    world = load_map(str(DATA / "maps" / "warnings" / "W201-unseen-marks.yaml"))
    floor = FloorParams() if taped else FloorParams(mark_length_m=0.0)
    robot, _ = lockstep_robot(world, "T:E", PROFILE, Scenario(floor=floor), max_segment_s=BOUND_S)
    with robot:
        segment = robot.drive_to_crossroad()
    assert segment.end is SegmentEnd.CROSSROAD
    assert (segment.true_path, segment.stripes) == (("b1", 2) if taped else ("g1", 1))

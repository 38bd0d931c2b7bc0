"""`roomba-dsl run` end to end: the executor, OIRobot and the link over a real pty to the
virtual Roomba (50x real time), on maps/paper.yaml."""

from __future__ import annotations

import itertools
import json
import os
import select
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from roomba_dsl.localize.triplog import read_trip_log
from roomba_dsl.map.model import Map
from roomba_dsl.robot.oi import OIMode
from roomba_dsl.sim import virtual_roomba as vr
from roomba_dsl.sim.floor import WheelCommand
from roomba_dsl.sim.scenario import Fault, FaultKind, Scenario
from tests.conftest import ROOT
from tests.robot_e2e import (
    BOUND,
    CliRun,
    Tour,
    cli,
    paper_tour,
    read_until,
    write_mission,
    write_scenario,
)

__all__ = ["paper_tour"]  # the fixture, shared with test_record.py

pytestmark = pytest.mark.slow

# Going straight on at every crossroad drives every path once and comes back (Sec. 5).
TOUR_PATHS = ["d2", "a1", "e2", "b2", "f2", "c2", "d2"]


def records(log: Path) -> list[dict[str, object]]:
    return [json.loads(line) for line in log.read_text(encoding="utf-8").splitlines()]


def run_with_fault(tmp_path: Path, drive: str, fault: str, *extra: str) -> tuple[CliRun, Path]:
    """`run --sim` of ``start on d2`` + ``drive`` with one scenario fault, logged."""
    mission = write_mission(tmp_path, f"start on d2\n{drive}")
    scenario = write_scenario(tmp_path, f"faults:\n  - {fault}\n")
    log = tmp_path / "trip.jsonl"
    argv = ["run", mission, "--sim", "--scenario", scenario, "--log", str(log), *extra]
    return cli([*argv, *BOUND]), log


@pytest.fixture
def devices(monkeypatch: pytest.MonkeyPatch) -> list[vr.VirtualRoomba]:
    """The virtual Roombas `run --sim` starts, to look at after the run."""
    started: list[vr.VirtualRoomba] = []
    real = vr.start_in_thread

    def spy(device: vr.VirtualRoomba, **kw: object) -> vr.RunningRoomba:
        started.append(device)
        return real(device, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(vr, "start_in_thread", spy)
    return started


def test_the_paper_tour_drives_every_path_and_is_sure_at_every_crossroad(paper_tour: Tour) -> None:
    run = paper_tour.run
    assert run.code == 0, run.err
    result = run.json()
    assert result["outcome"] == "success"
    steps = result["steps"]
    assert [s["true_path"] for s in steps] == TOUR_PATHS
    for s in steps:
        (path, p_path), (_crossroad, p_crossroad) = s["belief"][0], s["at"][0]
        assert path == s["true_path"] and p_path >= 0.9, s
        assert p_crossroad >= 0.9, s
    assert steps[-1]["at"][0][0] == "A"  # back where it started
    assert [s["action"] for s in steps] == ["forward"] * 6 + [None]


def test_the_tour_leaves_a_complete_trip_log_that_localize_reads(paper_tour: Tour) -> None:
    log = paper_tour.log
    assert log.exists() and not Path(str(log) + ".partial").exists()
    rows = records(log)
    assert rows[0]["event"] == "run"
    assert rows[-1] == {"event": "end", "outcome": "success"}
    segments = read_trip_log(str(log))
    assert [s.extra["true_path"] for s in segments] == TOUR_PATHS
    # Odometry is continuous from one segment to the next.
    for before, after in itertools.pairwise(segments):
        assert (after.samples[0] == before.samples[-1]).all()
    again = cli(["localize", str(log), "--map", str(ROOT / "maps" / "paper.yaml"), "--json"])
    assert again.code == 0, again.err
    steps = again.json()["steps"]
    assert [s["path"] for s in steps][2:] == TOUR_PATHS[2:]  # from a uniform start


def test_an_obstacle_on_a_path_stops_the_robot_until_it_is_removed(tmp_path: Path) -> None:
    mission = write_mission(tmp_path, "start on d2\ndrive forward")
    scenario = write_scenario(
        tmp_path, "obstacles:\n  - {on: a1, at_m: 1.0, radius_m: 0.1, from_s: 0, until_s: 45}\n"
    )
    run = cli(["run", mission, "--sim", "--scenario", scenario, "--json", *BOUND])
    assert run.code == 0, run.err
    first, second = run.json()["steps"]
    assert second["true_path"] == "a1" and second["obstacles"] == 1
    # Without the obstacle a1 takes about 13 s; the robot waited for it to go.
    assert second["time_s"] > 45.0 > first["time_s"] + 13.0
    human = cli(["run", mission, "--sim", "--scenario", scenario, *BOUND])
    assert "obstacle ahead" in human.out and "the obstacle is gone" in human.out


def test_a_sensor_fault_ends_the_run_with_the_wheels_stopped_and_the_log_intact(
    tmp_path: Path, devices: list[vr.VirtualRoomba]
) -> None:
    fault = "{kind: sensor_zero, packets: [30], from_s: 30}"
    run, log = run_with_fault(tmp_path, "drive forward forward", fault, "--json")
    assert run.code == 1
    result = run.json()
    assert result["outcome"] == "robot_fault"
    assert "front right" in result["detail"]
    (device,) = devices
    assert device.wheels == WheelCommand(0, 0)
    assert device.mode is OIMode.PASSIVE  # closed properly: Start sent
    rows = records(log)
    assert [r.get("true_path") for r in rows if "samples" in r] == ["d2"]
    assert rows[-2]["event"] == "robot" and rows[-2]["end"] == "sensor_fault"
    assert rows[-1] == {"event": "end", "outcome": "robot_fault"}


def test_a_closed_port_ends_the_run_cleanly_with_the_log_intact(tmp_path: Path) -> None:
    run, log = run_with_fault(tmp_path, "drive forward forward", "{kind: close_port, at_s: 30}")
    assert run.code == 1
    assert "outcome: link_lost" in run.out and "vanished" in run.out
    assert "Traceback" not in run.err + run.out
    rows = records(log)
    assert [r.get("true_path") for r in rows if "samples" in r] == ["d2"]
    assert rows[-1] == {"event": "end", "outcome": "link_lost"}


def test_a_robot_that_starts_streaming_garbage_mid_run_ends_the_run_stopped(
    tmp_path: Path, devices: list[vr.VirtualRoomba]
) -> None:
    # Issue 10: one stop command, then an endless wait. Now the profile's 2 s (at least a
    # second of wall time with --sim) without a valid frame end the run as link_lost.
    handlers = [signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)]
    run, log = run_with_fault(tmp_path, "drive forward forward", "{kind: garbage, from_s: 30}")
    assert run.code == 1, run.err
    assert "outcome: link_lost" in run.out and "no valid stream frame" in run.out
    (device,) = devices
    assert device.wheels == WheelCommand(0, 0) and device.mode is OIMode.PASSIVE
    rows = records(log)
    assert [r.get("true_path") for r in rows if "samples" in r] == ["d2"]
    assert rows[-1] == {"event": "end", "outcome": "link_lost"}
    # The command's signal handlers are gone with it.
    assert handlers == [signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)]


def test_a_robot_that_streams_only_garbage_is_a_clear_error_and_writes_no_log(
    tmp_path: Path, devices: list[vr.VirtualRoomba]
) -> None:
    run, _ = run_with_fault(tmp_path, "drive forward", "{kind: garbage, from_s: 0}")
    assert run.code == 1
    assert "no valid stream frame for 50 s" in run.err and "Traceback" not in run.err
    (device,) = devices
    assert device.wheels == WheelCommand(0, 0) and device.mode is OIMode.PASSIVE
    assert list(tmp_path.glob("trip.jsonl*")) == []  # nothing was driven, nothing logged


def test_the_profiles_frame_timeout_reaches_a_run_on_a_port(tmp_path: Path, paper_map: Map) -> None:
    profile = tmp_path / "impatient.yaml"
    profile.write_text("link:\n  frame_timeout_s: 0.5\n", encoding="utf-8")
    faults = (Fault(FaultKind.GARBAGE, 30.0),)
    device = vr.build_device(paper_map, "d2", Scenario(faults=faults))
    mission = write_mission(tmp_path, "start on d2\ndrive forward forward")
    with vr.start_in_thread(device, speed=20) as running:
        argv = ["run", mission, "--port", running.url, "--profile", str(profile)]
        run = cli([*argv, "--json", "--max-segment-s", "90"], 60)
    assert run.code == 1, run.err
    result = run.json()
    assert result["outcome"] == "link_lost"
    assert "no valid stream frame for 0.5 s" in result["detail"]
    assert device.wheels == WheelCommand(0, 0) and device.mode is OIMode.PASSIVE


def test_run_in_its_own_process_and_ctrl_c_stops_it(tmp_path: Path) -> None:
    """The installed command: a mission runs to the end; a second one is interrupted."""
    mission = write_mission(tmp_path, "start on d2\ndrive forward")
    done = subprocess.run(
        [sys.executable, "-m", "roomba_dsl", "run", mission, "--sim", *BOUND],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert "outcome: success after 2 crossroads" in done.stdout

    log = tmp_path / "trip.jsonl"
    long = write_mission(tmp_path, "start on d2\nrepeat 10 { drive forward }", "long.mission")
    proc = subprocess.Popen(
        [sys.executable, "-m", "roomba_dsl", "run", long, "--sim", "--log", str(log), *BOUND],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        assert proc.stdout is not None
        seen = read_until(proc.stdout.fileno(), [b"forward (1)"], 30)  # the first crossroad
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    assert b"outcome: interrupted" in seen + out
    assert records(log)[-1] == {"event": "end", "outcome": "interrupted"}


def test_run_over_the_port_path_against_sim_robot_in_its_own_process(tmp_path: Path) -> None:
    """The real robot's path: `run --port URL` with no ground truth, against a
    `sim-robot --fast` (50x, as docs/oi.md suggests) in another process over TCP, as a Pi
    would reach a robot over Wi-Fi. The wait is what broke it (issue 10): a client that
    read a byte a poll fell behind the standing robot's stream and turned on old frames."""
    paper = str(ROOT / "maps" / "paper.yaml")
    serve = ["sim-robot", "--map", paper, "--tcp", "127.0.0.1:0", "--start", "d2"]
    robot = subprocess.Popen(
        [sys.executable, "-m", "roomba_dsl", *serve, "--fast", "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert robot.stdout is not None
        ready, _, _ = select.select([robot.stdout], [], [], 30)
        assert ready, "sim-robot printed no port"
        url = json.loads(robot.stdout.readline())["url"]
        text = "start on d2\ndrive forward\nwait 10 s\ndrive left forward"
        mission = write_mission(tmp_path, text)
        run = cli(["run", mission, "--port", url, "--json", "--max-segment-s", "90"], 60)
    finally:
        robot.send_signal(signal.SIGINT)
        try:
            robot.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            robot.kill()
            robot.communicate()
    assert run.code == 0, run.err
    result = run.json()
    assert result["outcome"] == "success"
    steps = result["steps"]
    # No ground truth over a port: the run knows where it is only from its belief.
    assert [s["belief"][0][0] for s in steps] == ["d2", "a1", "e1", "a2"]
    assert all(s["true_path"] is None for s in steps)
    assert robot.returncode in (0, 130)


def test_sim_only_options_need_sim() -> None:
    run = cli(
        [
            "run",
            str(ROOT / "examples" / "missions" / "paper-tour.mission"),
            "--port",
            "/dev/null-robot",
            "--scenario",
            "x.yaml",
        ]
    )
    assert run.code == 2 and "--scenario is for the virtual Roomba" in run.err


def test_run_on_a_port_lists_the_tape_marks_the_floor_needs(tmp_path: Path) -> None:
    mission = tmp_path / "m.mission"
    mission.write_text(f'map "{ROOT / "maps" / "marked.yaml"}"\nstart on d2\ndrive forward\n')
    run = cli(["run", str(mission), "--port", str(tmp_path / "ttyUSB9")])
    assert "the floor needs 3 tape marks" in run.err
    assert "  A: 2 stripes on a2\n  B: 1 stripe on a1, b1, e1, e2\n  C: 3 stripes on c1" in run.err
    assert "each stripe 2 cm along the line and 16 cm across it, 3 cm apart" in run.err
    paper = cli(["run", write_mission(tmp_path, "start on d2"), "--port", str(tmp_path / "x")])
    assert "tape mark" not in paper.err


def test_a_port_that_does_not_exist_is_a_clear_error(tmp_path: Path) -> None:
    mission = write_mission(tmp_path, "start on d2\ndrive forward")
    run = cli(["run", mission, "--port", str(tmp_path / "ttyUSB9")])
    assert run.code == 2  # an I/O error, like a missing file
    assert "cannot open the robot's port" in run.err and "Traceback" not in run.err


def test_run_warns_about_crossroads_the_line_follower_cannot_see(tmp_path: Path) -> None:
    mission = str(ROOT / "examples" / "missions" / "deliver.mission")
    run = cli(["run", mission, "--port", str(tmp_path / "ttyUSB9")])
    assert "stops at 11 crossroads of map warehouse only if the floor is marked" in run.err
    assert "ST: a dead end" in run.err and "B0: a bend" in run.err
    assert "A0: a T-junction: arriving along its bar (a2 or s1)" in run.err
    paper = cli(
        [
            "run",
            str(ROOT / "examples" / "missions" / "paper-tour.mission"),
            "--port",
            str(tmp_path / "x"),
        ]
    )
    assert "only if the floor is marked" not in paper.err

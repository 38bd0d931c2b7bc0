"""SIGTERM and SIGHUP stop a robot as Ctrl-C does (issue 10: `kill` left it driving at
200 mm/s): a real signal to `roomba-dsl run` / `record` in its own process, and the
bytes that crossed the pty to the virtual Roomba checked after the last drive command."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from roomba_dsl.map.model import Map
from roomba_dsl.robot import oi
from roomba_dsl.robot.oi import OIMode
from roomba_dsl.sim.device import build_device
from roomba_dsl.sim.floor import WheelCommand
from roomba_dsl.sim.serve import start_in_thread
from tests.conftest import ROOT
from tests.robot_e2e import BOUND, PAPER, read_until, write_mission

pytestmark = pytest.mark.slow

GOODBYE = re.compile(rb"(\x91\x00\x00\x00\x00)+\x96\x00\x80")
"""After the last drive that moves: Drive Direct 0 0 (the executor's stop, then the
link's), Pause Stream, Start (Passive). Nothing else, and nothing that moves again."""


def after_last_move(wire: bytes) -> bytes:
    """The bytes sent after the last Drive Direct with a wheel turning."""
    moving = [
        c
        for c in oi.decode_commands(wire)
        if isinstance(c, oi.DriveDirect) and (c.left_mm_s or c.right_mm_s)
    ]
    assert moving, "the robot never drove"
    return wire[wire.rindex(oi.encode(moving[-1])) + 5 :]


def stop(proc: subprocess.Popen[bytes], signum: int) -> tuple[bytes, bytes]:
    proc.send_signal(signum)
    try:
        return proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def run_sim_in_its_own_process(tmp_path: Path, **streams: int) -> subprocess.Popen[bytes]:
    """`run --sim --verbose` of ten `drive forward`, logged to trip.jsonl, with every byte
    the virtual Roomba receives in wire.bin."""
    mission = write_mission(tmp_path, "start on d2\nrepeat 10 { drive forward }")
    argv = ["run", mission, "--sim", "--verbose", "--log", str(tmp_path / "trip.jsonl")]
    return subprocess.Popen(
        [sys.executable, "-m", "tests.wire_run", str(tmp_path / "wire.bin"), *argv, *BOUND],
        cwd=ROOT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        **streams,  # type: ignore[call-overload]
    )


def assert_stopped_and_logged(tmp_path: Path) -> None:
    """The robot was told to stop and go Passive; the log ends with the outcome."""
    assert GOODBYE.fullmatch(after_last_move((tmp_path / "wire.bin").read_bytes()))
    log = tmp_path / "trip.jsonl"
    rows = [json.loads(line) for line in log.read_text(encoding="utf-8").splitlines()]
    assert rows[-1] == {"event": "end", "outcome": "interrupted"}
    assert not Path(str(log) + ".partial").exists()


# Past the first crossroad and driving on: a search spins the wheels.
DRIVING = [b"forward (1)", b"searching"]


def test_sigterm_stops_run_sim_like_ctrl_c(tmp_path: Path) -> None:
    proc = run_sim_in_its_own_process(tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None
    seen = read_until(proc.stdout.fileno(), DRIVING, 30)
    out, err = stop(proc, signal.SIGTERM)
    assert proc.returncode == 143, err
    assert b"outcome: interrupted after 1 crossroads" in seen + out
    assert b"(stopped by SIGTERM)" in out
    assert_stopped_and_logged(tmp_path)


def run_sim_on_a_terminal_then_close_it(tmp_path: Path) -> subprocess.Popen[bytes]:
    """`run --sim` writing to a pty, closed once the robot drives (writes fail with EIO)."""
    master, slave = os.openpty()
    try:
        proc = run_sim_in_its_own_process(tmp_path, stdout=slave, stderr=slave)
        read_until(master, DRIVING, 30)
    finally:
        os.close(slave)
        os.close(master)
    return proc


def test_sighup_from_a_closed_terminal_stops_run_sim(tmp_path: Path) -> None:
    # A closed SSH session: the terminal is gone, then SIGHUP.
    proc = run_sim_on_a_terminal_then_close_it(tmp_path)
    stop(proc, signal.SIGHUP)
    assert proc.returncode == 129
    assert_stopped_and_logged(tmp_path)


def finish(proc: subprocess.Popen[bytes]) -> None:
    try:
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_a_terminal_gone_before_sighup_stops_run_sim(tmp_path: Path) -> None:
    # The SSH session closed and SIGHUP is late (or never comes): the next line the run
    # writes fails with EIO, and the run stops as if hung up.
    proc = run_sim_on_a_terminal_then_close_it(tmp_path)
    finish(proc)
    assert proc.returncode == 129
    assert_stopped_and_logged(tmp_path)


def test_a_reader_that_leaves_stops_run_sim(tmp_path: Path) -> None:
    # `run ... | head`: once head has its lines, nobody sees the run; it stops (141, the
    # shell's code for SIGPIPE) rather than drive on unwatched.
    proc = run_sim_in_its_own_process(tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stderr is not None
    read_until(proc.stdout.fileno(), DRIVING, 30)
    proc.stdout.close()
    finish(proc)
    with proc.stderr:
        err = proc.stderr.read()
    assert proc.returncode == 141, err
    assert_stopped_and_logged(tmp_path)


def test_sigterm_stops_record_on_a_port(tmp_path: Path, paper_map: Map) -> None:
    """The real robot's path (--port), with the virtual Roomba in this process so that
    its state and every byte it received can be read after the signal."""
    device = build_device(paper_map, "A:E")
    wire = bytearray()
    moving = threading.Event()
    commands = oi.CommandParser()
    receive = device.receive

    def recording(data: bytes) -> bytes:
        wire.extend(data)
        for command in commands.feed(data):
            if isinstance(command, oi.DriveDirect) and command.left_mm_s:
                moving.set()
        return receive(data)

    device.receive = recording  # type: ignore[method-assign]
    out_csv = tmp_path / "a1.csv"
    with start_in_thread(device, time_scale=50) as running:
        argv = ["record", "a1", "--port", running.url, "--map", PAPER, "--out", str(out_csv)]
        proc = subprocess.Popen(
            [sys.executable, "-m", "roomba_dsl", *argv],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            cwd=ROOT,
        )
        try:
            assert moving.wait(30), "the robot never drove"
        finally:
            _, err = stop(proc, signal.SIGTERM)
        running.stop()
    assert proc.returncode == 143, err
    assert b"interrupted: stopped by SIGTERM" in err and b"Traceback" not in err
    assert device.wheels == WheelCommand(0, 0) and device.mode is OIMode.PASSIVE
    assert GOODBYE.fullmatch(after_last_move(bytes(wire)))
    assert not out_csv.exists()

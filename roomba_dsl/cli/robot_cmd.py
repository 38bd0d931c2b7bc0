"""`roomba-dsl run` (a mission on a robot) and `roomba-dsl record` (one path's odometry).

Both drive a Roomba over its Open Interface with the line-following controller: a real
one on ``--port`` (``/dev/ttyUSB0``, ``socket://host:port`` ...) or, with ``--sim``, the
virtual Roomba, started here on a fresh pty in a background thread, on a floor taped
along the map's lines and placed where the mission starts.
"""

from __future__ import annotations

import argparse
from typing import Any

from roomba_dsl.cli.args import OUTPUT_FILE, SEED, SPEED_FACTOR, FloatRange
from roomba_dsl.sim.pace import FAST_TIME_SCALE


def register(top: Any, groups: dict[str, Any]) -> None:
    """Add `run` and `record`."""
    del groups
    run = top.add_parser(
        "run",
        help="run a mission on a Roomba (--port) or the virtual Roomba (--sim)",
        description="Compile a mission and run it with the closed-loop executor on a "
        "Roomba that follows the taped lines: a real one on --port, or with --sim the "
        "virtual Roomba on a pty, placed where the mission starts. Shows each crossroad "
        "(belief, decision) as it is reached. Exit 0 when the mission succeeded, 1 when "
        "it is wrong or the run failed (robot fault, link lost, gave up), 2 for usage "
        "errors, 130 for Ctrl-C, 143 for SIGTERM, 129 for SIGHUP (each stops the wheels "
        "and returns the robot to Passive).",
    )
    run.add_argument("mission", metavar="MISSION")
    run.add_argument("--map", metavar="MAP", help="the map file (wins over the mission's)")
    _robot_arguments(run)
    run.add_argument("--log", metavar="FILE", help="write the trip log (JSONL, crash-safe)")
    run.add_argument(
        "--open-loop",
        action="store_true",
        help="take the compiled actions blind: no belief checks, no replanning",
    )
    run.add_argument("--json", action="store_true", help="print the result as JSON at the end")
    run.add_argument("--verbose", action="store_true", help="also show corners and finished turns")
    run.set_defaults(handler=_run)

    record = top.add_parser(
        "record",
        help="drive one directed path and write its odometry (CSV t,x,y,phi)",
        description="The paper's map-building drive: follow the line from the crossroad "
        "the robot stands on to the next one and write the odometry as CSV "
        "(t,x,y,phi in s, m, m, rad) named after the directed path. With --sim the "
        "virtual Roomba stands on PATH_NAME's departure crossroad, facing it. "
        "`roomba-dsl map build MAP --recordings DIR` turns a folder of them into map "
        "geometry.",
    )
    record.add_argument("path", metavar="PATH_NAME", help="the directed path driven (a1, d2 ...)")
    record.add_argument(
        "--map", metavar="MAP", help="the map (needed with --sim; checks PATH_NAME otherwise)"
    )
    _robot_arguments(record, start=False)
    record.add_argument(
        "--out", required=True, type=OUTPUT_FILE, metavar="FILE.csv", help="the CSV to write"
    )
    record.add_argument("--json", action="store_true", help="print a report as JSON")
    record.set_defaults(handler=_record)


def _robot_arguments(p: argparse.ArgumentParser, *, start: bool = True) -> None:
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument(
        "--port", metavar="URL", help="the robot's serial port: /dev/ttyUSB0, socket://HOST:PORT"
    )
    where.add_argument("--sim", action="store_true", help="start the virtual Roomba on a pty")
    if start:
        p.add_argument(
            "--start",
            metavar="SPEC",
            help="--sim: where the virtual robot stands (d1, d1@0.5, A:E); default: on the "
            "mission's `start on` path",
        )
    p.add_argument("--scenario", metavar="FILE", help="--sim: obstacles and faults (YAML)")
    p.add_argument(
        "--seed", type=SEED, metavar="N", help="--sim: random seed (overrides the scenario's)"
    )
    p.add_argument(
        "--speed",
        type=SPEED_FACTOR,
        metavar="X",
        help=f"--sim: simulated time per wall time (default {FAST_TIME_SCALE:g}; 1 is real time)",
    )
    p.add_argument(
        "--mode",
        choices=("full", "safe"),
        default="full",
        help="OI mode (default full: in safe mode tape under a cliff sensor stops the robot)",
    )
    p.add_argument("--profile", metavar="FILE", help="robot profile YAML (default Roomba 521)")
    p.add_argument(
        "--max-segment-s",
        type=FloatRange(0, 3600, low_included=False, hint="e.g. 30"),
        metavar="S",
        help="end a drive that finds no crossroad within S robot seconds (default: no limit)",
    )


def _run(args: argparse.Namespace) -> int:
    # Imported here: the robot stack (numpy, serial, planner, filter) loads only when used.
    from roomba_dsl.cli.robot_run import run_command

    return run_command(args)


def _record(args: argparse.Namespace) -> int:
    from roomba_dsl.cli.robot_run import record_command

    return record_command(args)

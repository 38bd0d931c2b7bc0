"""Helpers for the end-to-end robot tests (test_run.py, test_record.py).

The CLI runs in this process (``roomba_dsl.cli.main``), so each run starts the virtual
Roomba on a real pty in a background thread at 50x real time, as a user's ``--sim``
run does. Every run is bounded twice: in robot time (``--max-segment-s``) and in wall
time (:func:`time_limit`, a SIGALRM that raises in the test), so nothing can hang.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import select
import signal
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any

from roomba_dsl.cli import main
from tests.conftest import MAPS, ROOT

PAPER = str(MAPS / "paper.yaml")
TOUR = str(ROOT / "examples" / "missions" / "paper-tour.mission")
BOUND = ["--max-segment-s", "90", "--speed", "50"]
"""No drive on the paper map takes more than a minute of robot time. 50x real time is
the default a user gets: the virtual Roomba waits for the controller's answer to each
frame while it drives (``roomba_dsl.sim.serve.ANSWER_WAIT_S``), so a busy test machine
slows the run instead of letting the robot overshoot a tape corner."""


@contextlib.contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Raise TimeoutError in the main thread if the block runs longer than ``seconds``."""

    def expired(signum: int, frame: FrameType | None) -> None:
        del signum, frame
        raise TimeoutError(f"ran over its {seconds:g} s limit")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def read_until(out: int, markers: Sequence[bytes], limit_s: float) -> bytes:
    """Read the descriptor ``out`` (a process's stdout) until each of ``markers`` has
    appeared, in order; returns what was read. Fails the test past ``limit_s`` or when
    the output ends first."""
    deadline = time.monotonic() + limit_s
    seen = b""
    at = 0
    for marker in markers:
        while (found := seen.find(marker, at)) < 0:
            left = deadline - time.monotonic()
            assert left > 0, seen
            ready, _, _ = select.select([out], [], [], left)
            if ready:
                chunk = os.read(out, 4096)
                assert chunk, seen
                seen += chunk
        at = found + len(marker)
    return seen


@dataclass(frozen=True)
class CliRun:
    code: int
    out: str
    err: str

    def json(self) -> Any:
        return json.loads(self.out)


def cli(argv: list[str], limit_s: float = 30.0) -> CliRun:
    """``roomba-dsl ARGV`` in this process, its output captured, bounded in wall time."""
    out, err = io.StringIO(), io.StringIO()
    with time_limit(limit_s), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return CliRun(code, out.getvalue(), err.getvalue())


def write_mission(folder: Path, text: str, name: str = "m.mission") -> str:
    """A mission file on the paper map."""
    file = folder / name
    file.write_text(f'map "{PAPER}"\n{text}\n', encoding="utf-8")
    return str(file)


def write_scenario(folder: Path, text: str, name: str = "scenario.yaml") -> str:
    file = folder / name
    file.write_text(text, encoding="utf-8")
    return str(file)


@dataclass(frozen=True)
class Tour:
    """The paper's tour, run once per session on the virtual Roomba (the ``paper_tour``
    fixture in conftest.py)."""

    run: CliRun
    log: Path

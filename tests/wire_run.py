"""``python -m tests.wire_run WIRE ARGS...``: ``roomba-dsl ARGS`` in its own process, with
every byte the virtual Roomba of ``--sim`` receives appended to the file WIRE.

The signal tests (tests/test_stop_signals_e2e.py) send a real signal to this process and
then read what crossed the pty to the robot. The bytes are written unbuffered as they
arrive, so a process that dies leaves all of them.
"""

from __future__ import annotations

import sys
from typing import BinaryIO

from roomba_dsl.cli import main
from roomba_dsl.sim.device import VirtualRoomba


def record_wire(out: BinaryIO) -> None:
    """Make every VirtualRoomba write what it receives to ``out`` first."""
    receive = VirtualRoomba.receive

    def recording(self: VirtualRoomba, data: bytes) -> bytes:
        out.write(data)
        return receive(self, data)

    VirtualRoomba.receive = recording  # type: ignore[method-assign]


if __name__ == "__main__":
    with open(sys.argv[1], "ab", buffering=0) as wire:
        record_wire(wire)
        sys.exit(main(sys.argv[2:]))

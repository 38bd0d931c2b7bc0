"""SIGINT, SIGTERM and SIGHUP stop a robot the same way, for the commands that drive one.

Ctrl-C raises KeyboardInterrupt wherever the program is, and every layer that drives a
robot stops it on the way out: the executor stops the wheels and ends the run as
``interrupted``, ``Link.close`` stops them again, pauses the stream and sends Start
(Passive), the trip log gets its end record. SIGTERM (``kill``, ``timeout``, systemd)
and SIGHUP (a closed SSH session) would end Python at once by default, the wheels still
turning. Within :class:`StopSignals` all three raise the same KeyboardInterrupt (a
:class:`StopRequest` naming the signal), so the one Ctrl-C path serves them all.

Only the first signal raises: later ones, while the robot is being stopped, are ignored
(a second Ctrl-C or a second ``kill`` must not cut the goodbye short; SIGKILL still
ends the process). The previous handlers come back when the scope ends, and a signal
that was ignored before (nohup's SIGHUP) stays ignored.

A run that loses its terminal (writes fail with EIO once an SSH session closes, and may
do so before SIGHUP arrives) or its pipe (``run ... | head``) stops the same way, through
:meth:`StopSignals.trip`: an operator who cannot see the run cannot stop it either.
"""

from __future__ import annotations

import signal
import threading
from types import FrameType

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class StopRequest(KeyboardInterrupt):
    """One of :data:`STOP_SIGNALS` arrived: a Ctrl-C by its signal's name."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(f"stopped by {signal.Signals(signum).name}")

    @property
    def exit_code(self) -> int:
        """The shell's convention: 128 + the signal number (130, 143, 129)."""
        return 128 + self.signum


class StopSignals:
    """A context manager: the stop signals raise :class:`StopRequest` (once) inside it.

    Installed only in the main thread (Python delivers signals there and nowhere else);
    elsewhere it does nothing and the caller's handlers stay as they are.
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        """The first stop signal caught, if any."""
        self._armed = True
        self._previous: dict[int, signal.Handlers | object] = {}

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is not threading.main_thread():
            return self
        for signum in STOP_SIGNALS:
            if signal.getsignal(signum) is signal.SIG_IGN:
                continue  # nohup, or a shell's background job: the user chose to ignore it
            self._previous[signum] = signal.signal(signum, self._caught)
        return self

    def __exit__(self, *exc_info: object) -> None:
        for signum, previous in self._previous.items():
            signal.signal(signum, previous)  # type: ignore[arg-type]
        self._previous.clear()

    def hold(self) -> None:
        """From now on a stop signal is noted but raises nothing: the work is done and
        only its bookkeeping (the trip log's end record, closing the robot) is left."""
        self._armed = False

    @property
    def exit_code(self) -> int | None:
        """128 + the signal caught, or None when none came."""
        return None if self.signum is None else 128 + self.signum

    def trip(self, signum: int) -> None:
        """Stop as if ``signum`` had arrived: the terminal the run reports to is gone
        (SIGHUP's reason) or the pipe it writes to was closed (SIGPIPE's), and nobody is
        left watching the robot. Raises :class:`StopRequest` like a caught signal."""
        self._caught(signum, None)

    def _caught(self, signum: int, frame: FrameType | None) -> None:
        del frame
        if self.signum is not None:
            return  # already stopping
        self.signum = signum
        if self._armed:
            raise StopRequest(signum)

"""Progress on stderr: one line rewritten in place while a long command works.

Shown only when the stream is a terminal (a pipe or a log file gets none of it). The
commands hand one of the bound methods to the library as its progress callback:
:meth:`Progress.trials` (the Monte Carlo of `dry-run`), :meth:`Progress.em_step` (the
EM of `calibrate`).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

MIN_INTERVAL_S = 0.1
"""A line is redrawn at most this often (a fast loop would spend its time on the terminal)."""
BAR_WIDTH = 30


class Progress:
    """One status line on ``stream`` (default: stderr), when it is a terminal."""

    def __init__(
        self, stream: TextIO | None = None, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.enabled = self.stream.isatty()
        self.clock = clock
        self.start = clock()
        self.last = -float("inf")
        self.width = 0
        self.open = False
        """A line is shown and not yet ended."""

    def show(self, text: str, *, now: bool = False) -> None:
        """Redraw the line as ``text`` (``now``: even if it was redrawn a moment ago)."""
        if not self.enabled:
            return
        moment = self.clock()
        if not now and moment - self.last < MIN_INTERVAL_S:
            return
        self.last = moment
        # Blanks over the end of a longer line drawn before.
        self.stream.write("\r" + text.ljust(self.width))
        self.stream.flush()
        self.width = len(text)
        self.open = True

    def done(self) -> None:
        """End the line (the command's own output starts on a line of its own)."""
        if self.open:
            self.stream.write("\n")
            self.stream.flush()
            self.open = False
            self.width = 0

    def trials(self, done: int, total: int) -> None:
        """A bar of trials run, with their rate; the line ends with the last trial."""
        filled = int(BAR_WIDTH * done / total) if total else BAR_WIDTH
        rate = done / max(self.clock() - self.start, 1e-9)
        bar = "#" * filled + "." * (BAR_WIDTH - filled)
        self.show(f"[{bar}] {done}/{total} trials ({rate:.0f}/s)", now=done >= total)
        if done >= total:
            self.done()

    def em_step(self, step: int, log_likelihood: float) -> None:
        """The EM's E-steps: each is slow enough to show."""
        self.show(f"EM step {step}: log-likelihood {log_likelihood:,.1f}", now=True)

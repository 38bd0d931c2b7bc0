"""The progress line of `dry-run` and `calibrate` (cli/progress.py): on a terminal only,
redrawn in place, ended before the command's own output."""

from __future__ import annotations

import io

from roomba_dsl.cli.progress import Progress


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


class Clock:
    def __init__(self) -> None:
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


def test_nothing_is_written_to_a_pipe() -> None:
    pipe = io.StringIO()
    progress = Progress(pipe)
    progress.trials(5, 5)
    progress.em_step(1, -12.5)
    progress.done()
    assert pipe.getvalue() == ""


def test_the_trial_bar_is_redrawn_at_most_ten_times_a_second_and_ends_its_line() -> None:
    terminal, clock = Terminal(), Clock()
    progress = Progress(terminal, clock)
    clock.now_s = 1.0
    progress.trials(1, 4)
    clock.now_s = 1.05
    progress.trials(2, 4)  # too soon: not drawn
    clock.now_s = 2.0
    progress.trials(4, 4)  # the last one is always drawn
    progress.done()  # nothing more: the line has ended
    lines = terminal.getvalue().split("\r")[1:]
    assert lines[0].startswith("[#######.") and "1/4 trials (1/s)" in lines[0]
    assert lines[1] == f"[{'#' * 30}] 4/4 trials (2/s)\n"


def test_em_steps_overwrite_a_longer_line_and_done_ends_it() -> None:
    terminal, clock = Terminal(), Clock()
    progress = Progress(terminal, clock)
    progress.em_step(1, -123456.0)
    progress.em_step(2, -1.0)  # each E-step is drawn, however soon
    progress.done()
    first, second = terminal.getvalue().split("\r")[1:]
    assert first == "EM step 1: log-likelihood -123,456.0"
    assert second == "EM step 2: log-likelihood -1.0".ljust(len(first)) + "\n"

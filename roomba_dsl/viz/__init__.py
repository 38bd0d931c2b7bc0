"""Plots (matplotlib): the only package that imports matplotlib.

matplotlib is the optional ``[plot]`` extra (the robot's Pi runs headless), so commands
that draw call :func:`require_plotting` before any work: a missing matplotlib is a
usage error up front, not a crash after a thousand trials.
"""

from __future__ import annotations

import importlib.util
import os

from roomba_dsl.errors import UsageError

FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}
"""Picture formats by file extension."""


def picture_format(out: str) -> str:
    """The format of picture file ``out`` by its extension. Raises UsageError."""
    ext = os.path.splitext(out)[1].lower()
    if ext not in FORMATS:
        raise UsageError(
            f"{out}: unknown picture format {ext or '(none)'}", hint="use .png, .svg or .pdf"
        )
    return FORMATS[ext]


def require_plotting(option: str, out: str) -> None:
    """Raise UsageError unless matplotlib can be imported and ``out`` names a picture
    format: checked before a command does its work."""
    picture_format(out)
    if importlib.util.find_spec("matplotlib") is None:
        raise UsageError(
            f"{option} needs matplotlib, which is not installed",
            hint="pip install 'roomba-dsl[plot]'",
        )

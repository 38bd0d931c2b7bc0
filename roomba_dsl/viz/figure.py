"""Shared figure plumbing: a headless backend and atomic saving."""

from __future__ import annotations

import io
import os

import matplotlib

matplotlib.use("Agg")  # headless: plots are files, never windows

from matplotlib.figure import Figure

from roomba_dsl.errors import UsageError
from roomba_dsl.fileio import write_bytes_atomic

FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}


def save_figure(figure: Figure, out: str) -> None:
    """Save ``figure`` to ``out`` (.png, .svg or .pdf) atomically.

    Raises:
        UsageError: unknown extension or unwritable path.
    """
    ext = os.path.splitext(out)[1].lower()
    if ext not in FORMATS:
        raise UsageError(
            f"{out}: unknown picture format {ext or '(none)'}", hint="use .png or .svg"
        )
    buffer = io.BytesIO()
    figure.savefig(buffer, format=FORMATS[ext], dpi=150, bbox_inches="tight")
    try:
        write_bytes_atomic(out, buffer.getvalue())
    except OSError as exc:
        raise UsageError(f"{out}: cannot write: {exc.strerror or exc}") from exc

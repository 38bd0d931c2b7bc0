"""The commands in README.md and docs/, read the way a user reads them (for test_docs.py).

A document shows a command in one of four ways:

- a ```sh block: one command a line (``\\`` continues a line), run as written;
- a ```console block: ``$ command`` lines, each followed by the output it prints, which
  must match (``...`` stands for any text within a line, or any lines on a line of its
  own);
- an inline code span that starts like a command (``roomba-dsl ...``, ``.venv/bin/...``,
  ``python ...``): run like a ```sh line;
- a synopsis, with placeholders (``MISSION``, ``[--json]``, ``a | b``): not run, but
  the options it names must exist.

A command whose comment says ``# needs a robot`` is only parsed (this machine has no
Roomba on /dev/ttyUSB0), and so is one that says ``# needs a cluster`` (nor a Dask
scheduler on another machine). ``# exits N`` says the command fails on purpose, with code N.
"""

from __future__ import annotations

import re
import shlex
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

PROGRAMS = ("roomba-dsl", ".venv/bin/roomba-dsl", ".venv/bin/python -m roomba_dsl")
"""The ways a document spells the command line tool."""

_COMMAND_START = re.compile(r"^(time )?(roomba-dsl|\.venv/bin/|python3? |~/\S+/bin/)")
_FENCE = re.compile(r"^```\s*(\w*)\s*$")
_INLINE = re.compile(r"(?<!`)`([^`\n]+(?:\n[^`\n]+)?)`(?!`)")
_PLACEHOLDER = re.compile(r"^[A-Z][A-Z0-9_]*(x[A-Z]+)?(\.\w+)?(\.\.\.)?$")
_EXITS = re.compile(r"#.*\bexits (\d+)")
ROBOT_MARK = "needs a robot"
CLUSTER_MARK = "needs a cluster"


class Kind(Enum):
    """How a document shows a command."""

    RUN = "run"
    """Run it; it must succeed (or exit with its ``# exits N``)."""
    CONSOLE = "console"
    """Run it; its output must be the one shown."""
    ROBOT = "robot"
    """Needs a Roomba: parse its arguments only."""
    CLUSTER = "cluster"
    """Needs a Dask scheduler on other machines: parse its arguments only."""
    SYNOPSIS = "synopsis"
    """A usage line with placeholders: its options must exist."""


@dataclass(frozen=True, slots=True)
class DocCommand:
    """One command of a document, where it stands and what it must do."""

    doc: Path
    line: int
    text: str
    kind: Kind
    block: int
    """The line where the command's block starts: a block's commands run in order, in
    one folder (an inline command is a block of its own)."""
    output: tuple[str, ...] = ()
    exit_code: int = 0

    @property
    def where(self) -> str:
        return f"{self.doc.name}:{self.line}"


@dataclass(frozen=True, slots=True)
class Loose:
    """A command outside any ```sh or ```console block that is not a synopsis."""

    doc: Path
    line: int
    text: str


def is_synopsis(text: str) -> bool:
    """A usage line: it has a placeholder (``MAP``, ``FILE.png``, ``ROWSxCOLS``) or a
    choice (``[--json]``, ``a | b``)."""
    if "[" in text or " | " in text or "..." in text:
        return True
    return any(_PLACEHOLDER.match(word.strip("()")) for word in text.split())


def is_mention(text: str) -> bool:
    """``roomba-dsl localize`` in a sentence: the tool's name and sub-command names
    only, no arguments, so not something to run."""
    for program in PROGRAMS:
        if text.startswith(program + " "):
            words = text[len(program) :].split()
            return all(re.fullmatch(r"[a-z][a-z-]*", word) for word in words)
    return False


def _kind_of(text: str) -> tuple[Kind, int]:
    exits = _EXITS.search(text)
    code = int(exits.group(1)) if exits else 0
    if ROBOT_MARK in text:
        return Kind.ROBOT, code
    if CLUSTER_MARK in text:
        return Kind.CLUSTER, code
    return Kind.RUN, code


def _sh_block(doc: Path, first: int, lines: list[str]) -> list[DocCommand]:
    commands = []
    pending, start = "", first
    for number, raw in enumerate(lines, first):
        line = raw.rstrip()
        if not pending:
            start = number
            if not line.strip() or line.lstrip().startswith("#"):
                continue
        if line.endswith("\\"):
            pending += line[:-1].strip() + " "
            continue
        text = (pending + line.strip()).strip()
        pending = ""
        kind, code = _kind_of(text)
        commands.append(DocCommand(doc, start, text, kind, first - 1, exit_code=code))
    return commands


def _console_block(doc: Path, first: int, lines: list[str]) -> list[DocCommand]:
    commands: list[DocCommand] = []
    current: tuple[int, str] | None = None
    output: list[str] = []
    for number, line in enumerate([*lines, "$ "], first):
        if line.startswith("$ "):
            if current is not None:
                at, text = current
                kind, code = _kind_of(text)
                kind = kind if kind in (Kind.ROBOT, Kind.CLUSTER) else Kind.CONSOLE
                commands.append(DocCommand(doc, at, text, kind, first - 1, tuple(output), code))
            current, output = (number, line[2:].strip()), []
        else:
            output.append(line.rstrip())
    return commands


def read_commands(doc: Path) -> tuple[list[DocCommand], list[Loose]]:
    """Every command ``doc`` shows, in order, and the commands it shows where no test
    would find them (indented code, other fences, ``$`` prompts in prose)."""
    lines = doc.read_text("utf-8").splitlines()
    commands: list[DocCommand] = []
    loose: list[Loose] = []
    prose: list[str] = []
    fence: str | None = None
    body: list[str] = []
    body_start = 0
    for number, line in enumerate(lines, 1):
        opened = _FENCE.match(line)
        if fence is None and opened:
            fence, body, body_start = opened.group(1), [], number + 1
            prose.append("")
            continue
        if fence is not None:
            if line.strip() == "```":
                if fence == "sh":
                    commands += _sh_block(doc, body_start, body)
                elif fence == "console":
                    commands += _console_block(doc, body_start, body)
                else:
                    loose += _loose_lines(doc, body_start, body)
                fence = None
            else:
                body.append(line)
            prose.append("")
            continue
        prose.append(line)
        if line.startswith("    "):
            loose += _loose_lines(doc, number, [line])
    commands += _inline_commands(doc, prose)
    commands.sort(key=lambda c: c.line)
    return commands, loose


def _loose_lines(doc: Path, first: int, lines: list[str]) -> list[Loose]:
    found = []
    for number, line in enumerate(lines, first):
        text = line.strip().removeprefix("$ ")
        starts_like_command = line.strip().startswith("$ ") or _COMMAND_START.match(text)
        if starts_like_command and not is_synopsis(text) and not is_mention(text):
            found.append(Loose(doc, number, text))
    return found


def _inline_commands(doc: Path, prose: list[str]) -> list[DocCommand]:
    text = "\n".join(prose)
    commands = []
    for match in _INLINE.finditer(text):
        span = " ".join(match.group(1).split())
        if not _COMMAND_START.match(span) or is_mention(span):
            continue
        line = text.count("\n", 0, match.start()) + 1
        if is_synopsis(span):
            commands.append(DocCommand(doc, line, span, Kind.SYNOPSIS, line))
        else:
            kind, code = _kind_of(span)
            commands.append(DocCommand(doc, line, span, kind, line, exit_code=code))
    return commands


def tool_argv(text: str) -> list[str] | None:
    """The arguments after the tool's name (``roomba-dsl run x --sim`` -> ``["run", "x",
    "--sim"]``), or None when ``text`` runs something else."""
    words = shlex.split(text.removeprefix("time "), comments=True)
    for program in PROGRAMS:
        head = program.split()
        if words[: len(head)] == head:
            return words[len(head) :]
    return None


def output_matches(expected: tuple[str, ...], got: list[str]) -> bool:
    """``got`` is ``expected``, where ``...`` stands for any text within a line and a
    line of only ``...`` for any number of lines."""
    pattern = []
    for line in expected:
        if line.strip() == "...":
            pattern.append(r"(?:[^\n]*\n)*?")
        else:
            parts = (re.escape(part) for part in line.split("..."))
            pattern.append("[^\n]*".join(parts) + r"\n")
    return re.fullmatch("".join(pattern), "".join(f"{g}\n" for g in got)) is not None

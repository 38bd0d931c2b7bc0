"""README.md and docs/ as a new user reads them: they point only at what a user has, and
every command in them works (tests/doc_commands.py says how commands are found)."""

from __future__ import annotations

import argparse
import os
import re
import shlex
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from roomba_dsl.cli import build_parser
from tests.conftest import ROOT
from tests.doc_commands import (
    DocCommand,
    Kind,
    is_mention,
    is_synopsis,
    output_matches,
    read_commands,
    tool_argv,
)

DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
COPIED = ("maps", "examples", "benchmarks", "tests/data")
"""What a command may read, copied for each command so that what it writes goes to a
temporary folder."""

SMALLER = {
    "--trials": 20,
    "--seeds": 2,
    "--runs": 1,
    "--repeats": 1,
    "--frames": 2000,
    "--seconds": 2,
    "--steps": 5,
    "--hogs": 1,
    "--grid": 5,
    "--measure": 10,
    "--mb": 2,
}
"""Counts a test may lower (the command is otherwise the document's): a figure in the
docs comes from the full count, the test checks that the command still runs."""

SLOW_MARKS = ("benchmarks/", "--sim", "sim-robot")


def _all_commands() -> list[DocCommand]:
    return [command for doc in DOCS for command in read_commands(doc)[0]]


def _is_slow(command: DocCommand) -> bool:
    runs = command.kind in (Kind.RUN, Kind.CONSOLE)
    return runs and any(mark in command.text for mark in SLOW_MARKS)


def _param(commands: tuple[DocCommand, ...]) -> object:
    marks = [pytest.mark.slow] if any(_is_slow(c) for c in commands) else []
    return pytest.param(commands, id=commands[0].where, marks=marks)


def _blocks(kinds: tuple[Kind, ...]) -> list[object]:
    """The commands of these kinds, a test case per block."""
    blocks: dict[tuple[Path, int], list[DocCommand]] = {}
    for command in COMMANDS:
        if command.kind in kinds:
            blocks.setdefault((command.doc, command.block), []).append(command)
    return [_param(tuple(commands)) for commands in blocks.values()]


COMMANDS = _all_commands()


# --- nothing a user does not have ---------------------------------------------------

_REPO_PATH = re.compile(
    r"(?<![\w./-])((?:roomba_dsl|benchmarks|tests|maps|examples|docs)/[\w./*-]*)"
)


USER_FILES = [
    *DOCS,
    *sorted((ROOT / "maps").glob("*.yaml")),
    *sorted(ROOT.glob("examples/**/*.*")),
    *sorted(p for p in (ROOT / "roomba_dsl").rglob("*.*") if p.suffix != ".pyc"),
]
"""What a user has: the docs, the maps, the examples and the package's source and data."""


@pytest.mark.parametrize("doc", USER_FILES, ids=lambda d: str(d.relative_to(ROOT)))
def test_docs_do_not_point_at_the_developers_shared_folder(doc: Path) -> None:
    hits = [
        f"{doc.name}:{n}: {line.strip()}"
        for n, line in enumerate(doc.read_text("utf-8").splitlines(), 1)
        if re.search(r"\bshared/", line)
    ]
    assert not hits, "users have no shared/ folder; say it in docs/ instead:\n" + "\n".join(hits)


@pytest.mark.parametrize("doc", DOCS, ids=lambda d: d.name)
def test_files_the_docs_name_exist(doc: Path) -> None:
    text = doc.read_text("utf-8")
    missing = []
    for match in _REPO_PATH.finditer(text):
        name = match.group(1).rstrip(".,:;)")
        line = text.count("\n", 0, match.start()) + 1
        if not list(ROOT.glob(name)) and not (ROOT / name).exists():
            missing.append(f"{doc.name}:{line}: {name}")
    for target in re.findall(r"\]\(([^)#:]+)(?:#[^)]*)?\)", text):
        if not (doc.parent / target).exists():
            missing.append(f"{doc.name}: link to {target}")
    assert not missing, "\n".join(missing)


# --- every command works --------------------------------------------------------------


@pytest.mark.parametrize("doc", DOCS, ids=lambda d: d.name)
def test_commands_stand_where_a_test_runs_them(doc: Path) -> None:
    _, loose = read_commands(doc)
    assert not loose, "put runnable commands in a ```sh block (or ```console with output):\n" + (
        "\n".join(f"{doc.name}:{item.line}: {item.text}" for item in loose)
    )


def test_every_document_with_commands_is_read() -> None:
    # The reader must find the README's own commands, or every test below is empty.
    readme = [c for c in COMMANDS if c.doc.name == "README.md"]
    assert {c.kind for c in readme} >= {Kind.RUN, Kind.ROBOT}
    assert any("record" in c.text for c in readme if c.kind is Kind.RUN)


@pytest.fixture
def workdir(tmp_path: Path) -> Path:
    for name in COPIED:
        shutil.copytree(ROOT / name, tmp_path / name, ignore=shutil.ignore_patterns("__pycache__"))
    (tmp_path / ".venv").symlink_to(sys.prefix)
    return tmp_path


def smaller(text: str) -> str:
    """``text`` with the counts in SMALLER lowered (never raised)."""

    def lower(match: re.Match[str]) -> str:
        option, value = match.group(1), int(match.group(2))
        return f"{option} {min(value, SMALLER[option])}"

    options = "|".join(re.escape(o) for o in SMALLER)
    return re.sub(rf"({options}) (\d+)\b", lower, text)


def _setup_part(part: str) -> bool:
    """Check an install step statically (tests do not reinstall the package); True when
    ``part`` was one."""
    words = shlex.split(part, comments=True)
    if words[1:3] == ["-m", "venv"]:
        return True
    if len(words) >= 3 and words[0].endswith("/bin/pip") and words[1] == "install":
        spec = words[-1]
        extras = re.fullmatch(r"\.(?:\[([\w,]+)\])?", spec)
        assert extras, f"pip installs {spec!r}, not this checkout"
        declared = tomllib.loads((ROOT / "pyproject.toml").read_text("utf-8"))["project"]
        for extra in (extras.group(1) or "").split(","):
            assert not extra or extra in declared["optional-dependencies"], extra
        return True
    if "-m pytest" in part:
        ci = (ROOT / ".ci" / "run").read_text("utf-8")
        # Options after it (`-m "not slow"`) are a subset to run while working; the
        # command itself must be the one CI runs.
        command = part.strip().split(" -m pytest")[0] + " -m pytest"
        assert command in ci, "the documented test command is not what CI runs"
        return True
    return False


def _run(command: DocCommand, workdir: Path) -> subprocess.CompletedProcess[str]:
    parts = [p for p in smaller(command.text).split(" && ") if not _setup_part(p)]
    env = {**os.environ, "PATH": f"{Path(sys.prefix) / 'bin'}:{os.environ['PATH']}"}
    env["PYTHONUNBUFFERED"] = "1"  # stdout and stderr in the order they were written
    return subprocess.run(
        ["bash", "-c", " && ".join(parts) or "true"],
        cwd=workdir,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )


@pytest.mark.parametrize("commands", _blocks((Kind.RUN, Kind.CONSOLE)))
def test_documented_commands_run(commands: tuple[DocCommand, ...], workdir: Path) -> None:
    for command in commands:
        done = _run(command, workdir)
        said = f"{command.where}: {command.text}\nstdout:\n{done.stdout}\nstderr:\n{done.stderr}"
        assert done.returncode == command.exit_code, said
        if command.kind is Kind.CONSOLE:
            got = [line.rstrip() for line in (done.stdout + done.stderr).splitlines()]
            assert output_matches(command.output, got), said


def _parse(argv: list[str]) -> argparse.Namespace:
    try:
        return build_parser().parse_args(argv)
    except SystemExit as exc:  # argparse's way of saying "usage error"
        raise AssertionError(f"arguments {argv} do not parse") from exc


@pytest.mark.parametrize("commands", _blocks((Kind.ROBOT, Kind.CLUSTER)))
def test_robot_and_cluster_commands_parse(commands: tuple[DocCommand, ...]) -> None:
    for command in commands:
        argv = tool_argv(command.text)
        assert argv is not None, f"{command.where}: not a roomba-dsl command"
        _parse(argv)
        named = [a for a in argv if re.search(r"\.(mission|yaml|jsonl)$", a)]
        assert all((ROOT / a).exists() for a in named), f"{command.where}: {named}"


def _subparser(argv: list[str]) -> tuple[argparse.ArgumentParser, list[str]]:
    """The sub-command's parser and the words after its name."""
    parser = build_parser()
    while True:
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs or not argv or argv[0] not in subs[0].choices:
            return parser, argv
        parser, argv = subs[0].choices[argv[0]], argv[1:]


@pytest.mark.parametrize("commands", _blocks((Kind.SYNOPSIS,)))
def test_synopses_name_real_options(commands: tuple[DocCommand, ...]) -> None:
    for command in commands:
        argv = tool_argv(re.sub(r"[][|]", " ", command.text))
        if argv is None:
            continue  # a script's synopsis: its options are the script's
        parser, rest = _subparser(argv)
        known = {s for action in parser._actions for s in action.option_strings}
        options = {w.split("=")[0].strip("()") for w in rest if w.startswith("-")}
        assert options <= known, f"{command.where}: no such option {sorted(options - known)}"


def test_reader_sorts_the_kinds_of_command(tmp_path: Path) -> None:
    doc = tmp_path / "doc.md"
    doc.write_text(
        "Run `roomba-dsl validate maps/paper.yaml`; `roomba-dsl localize` reads logs.\n"
        "```sh\n"
        "roomba-dsl dry-run x.mission \\\n  --trials 1000\n"
        "roomba-dsl run x.mission --port /dev/ttyUSB0  # needs a robot\n"
        "roomba-dsl dry-run x.mission --trials 9 --cluster tcp://h:8786  # needs a cluster\n"
        "```\n"
        "```console\n$ roomba-dsl compile x.mission --actions\n1 1\n```\n"
        "    roomba-dsl compile MISSION [--json]\n"
        "    roomba-dsl compile examples/missions/deliver.mission\n",
        "utf-8",
    )
    commands, loose = read_commands(doc)
    assert [(c.line, c.kind, c.text) for c in commands] == [
        (1, Kind.RUN, "roomba-dsl validate maps/paper.yaml"),
        (3, Kind.RUN, "roomba-dsl dry-run x.mission --trials 1000"),
        (5, Kind.ROBOT, "roomba-dsl run x.mission --port /dev/ttyUSB0  # needs a robot"),
        (
            6,
            Kind.CLUSTER,
            "roomba-dsl dry-run x.mission --trials 9 --cluster tcp://h:8786  # needs a cluster",
        ),
        (9, Kind.CONSOLE, "roomba-dsl compile x.mission --actions"),
    ]
    assert commands[-1].output == ("1 1",)
    assert [(item.line, item.text) for item in loose] == [
        (13, "roomba-dsl compile examples/missions/deliver.mission")
    ]
    assert is_synopsis("roomba-dsl map generate --grid ROWSxCOLS --out FILE")
    assert is_mention("roomba-dsl map build") and not is_mention("roomba-dsl schema map > f")


def test_output_pattern() -> None:
    assert output_matches(("a ... c", "...", "z"), ["a b c", "x", "y", "z"])
    assert output_matches(("a", "...", "z"), ["a", "z"])
    assert not output_matches(("a", "z"), ["a", "b", "z"])
    assert smaller("x --trials 1000 --seed 3 --trials 5") == "x --trials 20 --seed 3 --trials 5"

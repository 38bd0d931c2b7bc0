"""Editor commands: `fmt` (the mission formatter) and `lsp` (the language server).

`roomba-dsl fmt FILE...` rewrites each mission in the canonical layout (in place, each
file replaced atomically), `--check` lists the files it would change, `--diff` prints
the change as a unified diff; neither of those two writes. `-` reads standard input
and writes the result to standard output (for editors that format through a pipe).
A file that does not parse gets the same located error as `compile` and is left as
it was. Exit 0 nothing (more) to do, 1 a file would change (`--check`, `--diff`) or
does not parse, 2 a file cannot be read or written.

`roomba-dsl lsp` runs the language server on standard input and output; it needs the
`[lsp]` extra (pygls).
"""

from __future__ import annotations

import argparse
import difflib
import importlib.util
import json
import sys
from dataclasses import dataclass
from typing import Any

from roomba_dsl.cli.render import print_diagnostics, print_error
from roomba_dsl.errors import Diagnostic, DiagnosticsError, RoombaDslError, UsageError
from roomba_dsl.fileio import write_text_atomic

STDIN = "-"


def register(top: Any, groups: dict[str, Any]) -> None:
    """Add the editor commands."""
    del groups
    p = top.add_parser(
        "fmt",
        help="format missions in the canonical layout",
        description="Format mission files in place: indented repeat blocks, one statement "
        "a line, one space between words, comments kept. Exit 0 ok, 1 a file would change "
        "(--check, --diff) or does not parse, 2 a file cannot be read or written.",
    )
    p.add_argument("files", nargs="+", metavar="FILE", help="mission files; - for stdin")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument(
        "--check", action="store_true", help="write nothing; list the files that would change"
    )
    mode.add_argument(
        "--diff", action="store_true", help="write nothing; print the changes as a diff"
    )
    p.add_argument("--json", action="store_true", help="print one result per file as JSON")
    p.set_defaults(handler=_fmt)

    p = top.add_parser(
        "lsp",
        help="run the language server (for editors) on stdin and stdout",
        description="The mission and map language server, speaking the Language Server "
        "Protocol on stdin/stdout; docs/editors.md shows how to set up an editor. Needs "
        "the [lsp] extra: pip install 'roomba-dsl[lsp]'.",
    )
    # Editors' generic clients often pass --stdio; it is the only transport.
    p.add_argument("--stdio", action="store_true", help="talk over stdin/stdout (the default)")
    p.set_defaults(handler=_lsp)


@dataclass(frozen=True, slots=True)
class _Result:
    """What `fmt` did with one file."""

    file: str
    status: str
    """unchanged, reformatted, would reformat, error."""
    diagnostics: tuple[Diagnostic, ...] = ()
    exit_code: int = 0

    def to_json(self) -> dict[str, object]:
        return {
            "file": self.file,
            "status": self.status,
            "diagnostics": [d.to_json() for d in self.diagnostics],
        }


def _fmt(args: argparse.Namespace) -> int:
    results = [_fmt_one(file, args) for file in args.files]
    if args.json:
        print(json.dumps([r.to_json() for r in results], indent=2))
    else:
        _print_summary(results, dry=args.check or args.diff)
    return max(r.exit_code for r in results)


def _fmt_one(file: str, args: argparse.Namespace) -> _Result:
    from roomba_dsl.lsp.format import format_mission  # lark: not for every command

    try:
        text = _read(file)
        formatted = format_mission(text, "<stdin>" if file == STDIN else file)
    except DiagnosticsError as exc:
        if not args.json:
            print_diagnostics(exc.diagnostics)
        return _Result(file, "error", exc.diagnostics, exc.exit_code)
    except RoombaDslError as exc:
        if not args.json:
            print_error(exc)
        return _Result(file, "error", (Diagnostic("F000", str(exc)),), exc.exit_code)
    if file == STDIN and not (args.check or args.diff):
        sys.stdout.write(formatted)
        return _Result(file, "unchanged" if formatted == text else "reformatted")
    if formatted == text:
        return _Result(file, "unchanged")
    if args.diff:
        if not args.json:
            sys.stdout.writelines(
                difflib.unified_diff(
                    text.splitlines(keepends=True),
                    formatted.splitlines(keepends=True),
                    fromfile=file,
                    tofile=file,
                )
            )
        return _Result(file, "would reformat", exit_code=1)
    if args.check:
        if not args.json:
            print(f"would reformat {file}")
        return _Result(file, "would reformat", exit_code=1)
    try:
        write_text_atomic(file, formatted)
    except OSError as exc:
        error = UsageError(f"{file}: cannot write: {exc.strerror or exc}")
        if not args.json:
            print_error(error)
        return _Result(file, "error", (Diagnostic("F000", str(error)),), error.exit_code)
    return _Result(file, "reformatted")


def _read(file: str) -> str:
    from roomba_dsl.lsp.toolchain import decode_mission
    from roomba_dsl.mission.load import read_mission_text
    from roomba_dsl.mission.parse import MAX_MISSION_BYTES

    if file != STDIN:
        return read_mission_text(file)
    data = sys.stdin.buffer.read(MAX_MISSION_BYTES + 1)
    if len(data) > MAX_MISSION_BYTES:
        raise UsageError(f"standard input: larger than {MAX_MISSION_BYTES // 1_000_000} MB")
    return decode_mission(data, "<stdin>")


def _print_summary(results: list[_Result], *, dry: bool) -> None:
    counts: dict[str, int] = {}
    for result in results:
        counts[result.status] = counts.get(result.status, 0) + 1
        if result.status == "reformatted" and result.file != STDIN:
            print(f"reformatted {result.file}", file=sys.stderr)
    if all(r.file == STDIN for r in results):
        return
    words = {
        "would reformat": "would be reformatted",
        "reformatted": "reformatted",
        "unchanged": "already formatted" if dry else "left unchanged",
        "error": "not formatted (errors above)",
    }
    parts = [
        f"{counts[status]} file{'s' if counts[status] != 1 else ''} {phrase}"
        for status, phrase in words.items()
        if counts.get(status)
    ]
    print(", ".join(parts), file=sys.stderr)


def _lsp(args: argparse.Namespace) -> int:
    del args
    if importlib.util.find_spec("pygls") is None:
        raise UsageError(
            "the language server needs pygls, which is not installed",
            hint="pip install 'roomba-dsl[lsp]'",
        )
    from roomba_dsl.lsp.server import serve

    serve()
    return 0

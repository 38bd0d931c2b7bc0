"""`roomba-dsl lsp` end to end: a real LSP client (pytest-lsp) talks to the server
process over stdio. Every example mission and map is opened, edited, completed,
hovered, followed to its definition and formatted; broken input as the user types it
always gets diagnostics, and the server keeps answering."""

from __future__ import annotations

import asyncio
import shutil
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest
import pytest_lsp
from lsprotocol import types as lsp
from pytest_lsp import ClientServerConfig, LanguageClient

from roomba_dsl.errors import DiagnosticsError
from roomba_dsl.lsp.format import format_mission
from roomba_dsl.map.load import load_map, validate_map
from roomba_dsl.mission.compile import compile_mission
from roomba_dsl.mission.load import compile_mission_file

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = sorted((ROOT / "examples" / "missions").glob("*.mission"))
MAPS = sorted((ROOT / "maps").glob("*.yaml"))
PAPER = ROOT / "maps" / "paper.yaml"
TIMEOUT_S = 60.0
"""A bound on every wait, so a silent server fails the test instead of hanging it."""

pytestmark = pytest.mark.asyncio(loop_scope="module")
REGISTERED: list[lsp.Registration] = []
"""What the server registered with the client (as VS Code would hold it)."""


class Publishes:
    """Every publishDiagnostics the client received, in order, with its version.

    pytest-lsp keeps only the latest diagnostics of a document; the tests need to know
    which version they are for. Its one-shot waiter is armed again inside its own
    callback, which runs as the notification is handled, so none is missed.
    """

    def __init__(self, client: LanguageClient) -> None:
        self.client = client
        self.seen: list[lsp.PublishDiagnosticsParams] = []
        self.arrived = asyncio.Event()
        self.arm()

    def arm(self) -> None:
        self.client.protocol.wait_for_notification(lsp.TEXT_DOCUMENT_PUBLISH_DIAGNOSTICS, self.got)

    def got(self, params: lsp.PublishDiagnosticsParams) -> None:
        self.seen.append(params)
        self.arrived.set()
        self.arm()

    def mark(self) -> int:
        return len(self.seen)

    async def wait(
        self,
        uri: str,
        after: int,
        version: int | None = None,
        ready: Callable[[Diagnostics], bool] = lambda d: True,
    ) -> list[lsp.Diagnostic]:
        """The first diagnostics of ``uri`` received after mark ``after`` (of ``version``,
        when given) for which ``ready`` holds."""
        while True:
            for params in self.seen[after:]:
                fits = params.uri == uri and version in (None, params.version)
                if fits and ready(params.diagnostics):
                    return list(params.diagnostics)
            self.arrived.clear()
            await asyncio.wait_for(self.arrived.wait(), TIMEOUT_S)


PUBLISHES: list[Publishes] = []


@pytest_lsp.fixture(
    config=ClientServerConfig(server_command=[sys.executable, "-m", "roomba_dsl", "lsp"]),
    scope="module",
)
async def client(lsp_client: LanguageClient):  # type: ignore[no-untyped-def]
    registered = asyncio.Event()

    @lsp_client.feature(lsp.CLIENT_REGISTER_CAPABILITY)
    def register(params: lsp.RegistrationParams) -> None:
        REGISTERED.extend(params.registrations)
        registered.set()

    PUBLISHES[:] = [Publishes(lsp_client)]
    await lsp_client.initialize_session(
        lsp.InitializeParams(capabilities=pytest_lsp.client_capabilities("visual-studio-code"))
    )
    # The server registers its file watchers once initialized (VS Code's client allows it).
    await asyncio.wait_for(registered.wait(), TIMEOUT_S)
    yield
    await lsp_client.shutdown_session()


# -- helpers -------------------------------------------------------------------------------

Diagnostics = Sequence[lsp.Diagnostic]


async def open_doc(client: LanguageClient, path: Path, text: str | None = None) -> Diagnostics:
    """Open ``path`` (version 1); its diagnostics."""
    uri, mark = path.as_uri(), PUBLISHES[0].mark()
    client.text_document_did_open(
        lsp.DidOpenTextDocumentParams(
            lsp.TextDocumentItem(uri, _language(path), 1, text or path.read_text("utf-8"))
        )
    )
    return await PUBLISHES[0].wait(uri, mark, version=1)


async def change(client: LanguageClient, path: Path, text: str, version: int) -> Diagnostics:
    """Replace the whole text (as ``version``); the diagnostics of that version."""
    uri, mark = path.as_uri(), PUBLISHES[0].mark()
    client.text_document_did_change(
        lsp.DidChangeTextDocumentParams(
            lsp.VersionedTextDocumentIdentifier(version=version, uri=uri),
            [lsp.TextDocumentContentChangeWholeDocument(text)],
        )
    )
    return await PUBLISHES[0].wait(uri, mark, version=version)


def close_doc(client: LanguageClient, path: Path) -> None:
    client.text_document_did_close(
        lsp.DidCloseTextDocumentParams(lsp.TextDocumentIdentifier(path.as_uri()))
    )


def _language(path: Path) -> str:
    return "roomba-mission" if path.suffix == ".mission" else "yaml"


def codes(found: Diagnostics) -> list[str]:
    return [str(d.code) for d in found]


def words(path: Path) -> list[tuple[int, int, str]]:
    """(line, column from 0, word) of the names in a mission's go statements."""
    out = []
    for number, line in enumerate(path.read_text("utf-8").splitlines()):
        code = line.split("#", 1)[0]
        if code.lstrip().startswith("go "):
            names = code.split(" optimize ")[0]  # the cost word is no map name
            for word in names.replace("->", " ").replace(",", " ").split():
                if word not in {"go", "to", "via", "avoid"}:
                    out.append((number, code.index(word), word))
    return out


@pytest.fixture
def workspace(tmp_path: Path) -> Path:
    """A folder with a copy of the paper map, for missions the tests write and edit."""
    shutil.copy(PAPER, tmp_path / "paper.yaml")
    return tmp_path


# -- every example ------------------------------------------------------------------------------


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
async def test_an_example_mission_gets_the_compilers_diagnostics(
    client: LanguageClient, path: Path
) -> None:
    found = await open_doc(client, path)
    want = compile_mission_file(str(path), None).warnings
    assert [(str(d.code), d.range.start.line + 1) for d in found] == [
        (w.code, w.span.line if w.span else 0) for w in want
    ]
    close_doc(client, path)


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
async def test_hover_definition_symbols_and_format_on_an_example(
    client: LanguageClient, path: Path
) -> None:
    text = path.read_text("utf-8")
    await open_doc(client, path)
    compiled = compile_mission_file(str(path), None)
    map_lines = Path(compiled.map_file).read_text("utf-8").splitlines()
    for line, column, word in words(path):
        shown = await client.text_document_hover_async(lsp.HoverParams(**_pos(path, line, column)))
        assert shown is not None and isinstance(shown.contents, lsp.MarkupContent)
        assert f"`{word.strip(chr(39))}`" in shown.contents.value
        target = await client.text_document_definition_async(
            lsp.DefinitionParams(**_pos(path, line, column))
        )
        assert isinstance(target, lsp.Location)
        assert target.uri == Path(compiled.map_file).resolve().as_uri()
        key = map_lines[target.range.start.line].strip()
        assert key.startswith(f"{word.strip(chr(39))}:")
    goes = [n for n, line in enumerate(text.splitlines()) if line.lstrip().startswith("go ")]
    for number in goes:
        shown = await client.text_document_hover_async(lsp.HoverParams(**_pos(path, number, 0)))
        assert shown is not None and isinstance(shown.contents, lsp.MarkupContent)
        value = shown.contents.value
        assert " steps" in value or "already where" in value
    outline = await client.text_document_document_symbol_async(
        lsp.DocumentSymbolParams(lsp.TextDocumentIdentifier(path.as_uri()))
    )
    assert outline is not None
    one_a_line = [line.split("#")[0].strip() for line in format_mission(text).splitlines()]
    statements = [line.removesuffix(" {") for line in one_a_line if line not in ("", "}")]
    assert [s.name for s in _flatten(outline)] == statements
    edits = await client.text_document_formatting_async(
        lsp.DocumentFormattingParams(
            lsp.TextDocumentIdentifier(path.as_uri()), lsp.FormattingOptions(4, True)
        )
    )
    assert _applied(text, edits or []) == format_mission(text)
    close_doc(client, path)


def _pos(path: Path, line: int, character: int) -> dict[str, object]:
    return {
        "text_document": lsp.TextDocumentIdentifier(path.as_uri()),
        "position": lsp.Position(line, character),
    }


def _flatten(symbols: Sequence[object]) -> list[lsp.DocumentSymbol]:
    out: list[lsp.DocumentSymbol] = []
    for symbol in symbols:
        assert isinstance(symbol, lsp.DocumentSymbol)
        out.append(symbol)
        out += _flatten(symbol.children or [])
    return out


def _applied(text: str, edits: Sequence[lsp.TextEdit]) -> str:
    if not edits:
        return text
    (edit,) = edits  # the server replaces the whole document
    assert edit.range.start == lsp.Position(0, 0)
    assert edit.range.end.line >= text.count("\n")
    return edit.new_text


@pytest.mark.parametrize("path", MAPS, ids=lambda p: p.name)
async def test_an_example_map_is_clean_and_its_path_ends_lead_to_crossroads(
    client: LanguageClient, path: Path
) -> None:
    # No errors; the loader's warnings as validate gives them (the stations' come after).
    assert codes(await open_doc(client, path)) == [d.code for d in validate_map(str(path))]
    lines = path.read_text("utf-8").splitlines()
    number = next(n for n, line in enumerate(lines) if "from: " in line)
    column = lines[number].index("from: ") + len("from: ")
    crossroad = lines[number][column:].split(".")[0]
    target = await client.text_document_definition_async(
        lsp.DefinitionParams(**_pos(path, number, column))
    )
    assert isinstance(target, lsp.Location) and target.uri == path.as_uri()
    assert lines[target.range.start.line].strip().startswith(f"{crossroad}:")
    close_doc(client, path)


# -- completion --------------------------------------------------------------------------------


async def test_completion_offers_the_maps_places_after_go_to(
    client: LanguageClient, workspace: Path
) -> None:
    path = workspace / "complete.mission"
    text = 'map "paper.yaml"\nstart on d2\ngo to '
    path.write_text(text, "utf-8")
    await open_doc(client, path)
    found = await client.text_document_completion_async(lsp.CompletionParams(**_pos(path, 2, 6)))
    assert isinstance(found, lsp.CompletionList)
    the_map = load_map(str(PAPER))
    assert [i.label for i in found.items] == sorted(the_map.crossroads) + sorted(the_map.stations)
    station = next(i for i in found.items if i.label == "store")
    assert station.detail == "station at crossroad A"
    assert station.kind == lsp.CompletionItemKind.Constant
    text_edit = station.text_edit
    assert isinstance(text_edit, lsp.TextEdit) and text_edit.range.start == lsp.Position(2, 6)
    after = await client.text_document_completion_async(lsp.CompletionParams(**_pos(path, 1, 0)))
    assert isinstance(after, lsp.CompletionList)
    assert "go to" in [i.label for i in after.items]
    assert all(i.insert_text_format == lsp.InsertTextFormat.Snippet for i in after.items)
    close_doc(client, path)


# -- as the user types -----------------------------------------------------------------------


BROKEN = [
    "go to",  # half a statement
    "go to 'sto",  # an unclosed quote
    "go A ->",
    "repeat 2 {\n    drive forward",  # a block not closed yet
    "go to stor",  # a name half typed
    "wait 5",
    "go A -> C avoid b, c",  # no route left
]


@pytest.mark.parametrize("line", BROKEN)
async def test_broken_input_gets_the_compilers_diagnostic_and_the_server_answers_on(
    client: LanguageClient, workspace: Path, line: str
) -> None:
    path = workspace / "typing.mission"
    head = 'map "paper.yaml"\nstart on d2\n'
    path.write_text(head, "utf-8")
    assert await open_doc(client, path) == []
    with pytest.raises(DiagnosticsError) as info:
        compile_mission(head + line, load_map(str(PAPER)), file=str(path))
    (want,) = info.value.diagnostics
    found = await change(client, path, head + line, 2)
    assert [(str(d.code), d.range.start.line + 1) for d in found] == [
        (want.code, want.span.line if want.span else 0)
    ]
    assert found[0].message.startswith(want.message)
    assert found[0].severity == lsp.DiagnosticSeverity.Error
    shown = await client.text_document_hover_async(lsp.HoverParams(**_pos(path, 1, 10)))
    symbols = await client.text_document_document_symbol_async(
        lsp.DocumentSymbolParams(lsp.TextDocumentIdentifier(path.as_uri()))
    )
    assert (shown is None) == want.code.startswith("S")  # a hover needs the text to parse
    assert symbols is not None
    assert await change(client, path, head + "stop\n", 3) == []
    close_doc(client, path)


async def test_typing_a_mission_key_by_key_always_gets_an_answer(
    client: LanguageClient, workspace: Path
) -> None:
    path = workspace / "keys.mission"
    final = 'map "paper.yaml"\nstart on d2\ngo A -> workstation via B avoid e\nwait 5 s\n'
    path.write_text("", "utf-8")
    await open_doc(client, path, "")
    uri, start = path.as_uri(), PUBLISHES[0].mark()
    for version, end in enumerate(range(1, len(final) + 1), start=2):
        # one keystroke: insert the next character at the end (incremental sync)
        before = final[: end - 1]
        line, character = before.count("\n"), len(before.rsplit("\n", 1)[-1])
        client.text_document_did_change(
            lsp.DidChangeTextDocumentParams(
                lsp.VersionedTextDocumentIdentifier(version=version, uri=uri),
                [
                    lsp.TextDocumentContentChangePartial(
                        lsp.Range(lsp.Position(line, character), lsp.Position(line, character)),
                        final[end - 1],
                    )
                ],
            )
        )
        if version % 7 == 0:  # now and then, a completion while typing
            found = await client.text_document_completion_async(
                lsp.CompletionParams(**_pos(path, line, character + 1))
            )
            assert found is not None
    # the keystrokes may be folded, but the last version always gets its diagnostics
    assert await PUBLISHES[0].wait(uri, start, version=len(final) + 1) == []
    symbols = await client.text_document_document_symbol_async(
        lsp.DocumentSymbolParams(lsp.TextDocumentIdentifier(uri))
    )
    assert symbols is not None and [s.name for s in _flatten(symbols)] == [
        'map "paper.yaml"',
        "start on d2",
        "go A -> workstation via B avoid e",
        "wait 5 s",
    ]
    close_doc(client, path)


# -- the map: missing, broken, changed on disk -------------------------------------------------


async def test_a_missing_map_then_a_broken_one_then_a_fixed_one(
    client: LanguageClient, tmp_path: Path
) -> None:
    # the server asked to be told of changed maps (the client then sends what follows)
    assert [r.method for r in REGISTERED] == [lsp.WORKSPACE_DID_CHANGE_WATCHED_FILES]
    path = tmp_path / "m.mission"
    path.write_text('map "lab.yaml"\nstart on d2\ngo to C\n', "utf-8")
    found = await open_doc(client, path)
    assert codes(found) == ["L102"] and "no such map file" in found[0].message
    lab = tmp_path / "lab.yaml"
    lab.write_text("version: 1\ncrossroads: {A: [\n", "utf-8")  # does not parse
    found = await _after_watch(client, path, lab, lambda d: codes(d) == ["L103"])
    assert "YAML syntax" in found[0].message and found[0].range.start.line == 0
    lab.write_text(PAPER.read_text("utf-8"), "utf-8")
    assert await _after_watch(client, path, lab, lambda d: not d) == []
    # renamed on disk: the mission's goal is gone
    renamed = PAPER.read_text("utf-8").replace("C:", "Z:").replace("C.", "Z.")
    lab.write_text(renamed.replace("workstation: C", "workstation: Z"), "utf-8")
    found = await _after_watch(client, path, lab, lambda d: bool(d))
    assert codes(found) == ["E201"] and found[0].range.start.line == 2
    close_doc(client, path)


async def _after_watch(
    client: LanguageClient, mission: Path, changed: Path, ready: Callable[[Diagnostics], bool]
) -> Diagnostics:
    """Tell the server ``changed`` changed on disk; the mission's next fitting diagnostics."""
    mark = PUBLISHES[0].mark()
    client.workspace_did_change_watched_files(
        lsp.DidChangeWatchedFilesParams(
            [lsp.FileEvent(changed.as_uri(), lsp.FileChangeType.Changed)]
        )
    )
    return await PUBLISHES[0].wait(mission.as_uri(), mark, ready=ready)


async def test_a_map_being_edited_gets_its_semantic_diagnostics(
    client: LanguageClient, tmp_path: Path
) -> None:
    path = tmp_path / "edited.yaml"
    text = PAPER.read_text("utf-8")
    path.write_text(text, "utf-8")
    assert await open_doc(client, path) == []
    found = await change(client, path, text.replace("to: B.W", "to: Q.W"), 2)
    assert codes(found) == ["M201"]
    number = text.splitlines().index("    to: B.W")
    assert found[0].range.start.line == number
    found = await change(client, path, text.replace("store: A", "store: Q"), 3)
    assert codes(found) == ["M210"]
    close_doc(client, path)


async def test_a_maps_stations_the_robot_may_not_confirm_are_warned_after_the_rest(
    client: LanguageClient, tmp_path: Path
) -> None:
    path = tmp_path / "lookalike.yaml"
    text = (ROOT / "maps" / "lookalike.yaml").read_text("utf-8")
    path.write_text(text, "utf-8")
    uri, mark = path.as_uri(), PUBLISHES[0].mark()
    assert await open_doc(client, path) == []  # the loader's: nothing wrong
    found = await PUBLISHES[0].wait(uri, mark, version=1, ready=lambda d: bool(d))
    assert codes(found) == ["W501"]  # then the dock, as `validate` says it
    assert found[0].severity == lsp.DiagnosticSeverity.Warning
    assert text.splitlines()[found[0].range.start.line].strip().startswith("D:")
    assert "looks like arriving at F on f1" in found[0].message
    # Lay the proposed marks in the editor: the warning goes, the marks' W201 stay.
    marked = (ROOT / "maps" / "lookalike-marked.yaml").read_text("utf-8")
    expected = [d.code for d in validate_map(str(ROOT / "maps" / "lookalike-marked.yaml"))]
    assert codes(await change(client, path, marked, 2)) == expected
    mark = PUBLISHES[0].mark()
    assert await change(client, path, text, 3) == []  # and back: W501 again, after the rest
    found = await PUBLISHES[0].wait(uri, mark, version=3, ready=lambda d: bool(d))
    assert codes(found) == ["W501"]
    close_doc(client, path)


async def test_a_file_that_is_no_map_gets_nothing(client: LanguageClient, tmp_path: Path) -> None:
    path = tmp_path / "ci.yaml"
    path.write_text("jobs: {test: {}}\n", "utf-8")
    assert await open_doc(client, path) == []
    close_doc(client, path)

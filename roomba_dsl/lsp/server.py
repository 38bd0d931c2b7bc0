"""The language server (``roomba-dsl lsp``): the only module that imports pygls.

It speaks LSP over stdin/stdout and turns the pure layers below into protocol types:
:mod:`~roomba_dsl.lsp.analysis` (diagnostics), :mod:`~roomba_dsl.lsp.complete`,
:mod:`~roomba_dsl.lsp.lookup` (hover, definition), :mod:`~roomba_dsl.lsp.symbols`,
:mod:`~roomba_dsl.lsp.format` and :mod:`~roomba_dsl.lsp.mapfile` (map files).

Checking runs off the event loop, in one worker thread, so the server keeps reading
the user's keystrokes while a big map's routes are planned: each document has at most
one check running, and edits that arrive meanwhile are folded into one more check of
the newest text. When the last plan of a document took longer than
:data:`QUICK_PLAN_S`, the parse and name checks are published first (with the planner's
diagnostics of lines the edit did not touch) and the planner's follow. Every failure
inside a check becomes a diagnostic: the server never goes silent on a document.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, TypeVar

from lsprotocol import types as lsp
from pygls.lsp.server import LanguageServer
from pygls.uris import from_fs_path, to_fs_path

from roomba_dsl import __version__
from roomba_dsl.errors import Diagnostic, MissionSyntaxError, Severity, Span
from roomba_dsl.lsp.analysis import (
    Analysis,
    carried_over,
    check_text,
    in_order,
    map_of_tokens,
    plan_checked,
)
from roomba_dsl.lsp.complete import ItemKind, complete
from roomba_dsl.lsp.describe import NameKind
from roomba_dsl.lsp.format import format_mission
from roomba_dsl.lsp.lookalikes import checks_stations, station_warnings
from roomba_dsl.lsp.lookup import definition, hover
from roomba_dsl.lsp.mapfile import MapCheck, crossroad_definition, is_map_text, map_check
from roomba_dsl.lsp.maps import MapCache
from roomba_dsl.lsp.symbols import Symbol, SymbolKind, symbols
from roomba_dsl.lsp.tokens import tokenize

QUICK_PLAN_S = 0.05
"""A plan slower than this gets the fast diagnostics published ahead of it."""

log = logging.getLogger(__name__)
T = TypeVar("T")


def serve() -> None:
    """Run the server on stdin/stdout until the client says exit."""
    build_server().start_io()


def build_server() -> LanguageServer:
    """The server with every feature registered."""
    server = LanguageServer("roomba-dsl", __version__)
    session = _Session(server)
    session.register()
    return server


@dataclass(frozen=True, slots=True)
class _Text:
    """A document's text as one version, with the lines position conversion needs."""

    uri: str
    path: str
    text: str
    version: int | None

    @property
    def lines(self) -> list[str]:
        # Split on "\n" only, as the parser counts lines (str.splitlines would also
        # split at form feeds, which the grammar takes for spaces).
        return [line + "\n" for line in self.text.split("\n")]


class _Session:
    """The server's state: open documents' analyses, the map cache, the worker."""

    def __init__(self, server: LanguageServer) -> None:
        self.server = server
        self.maps = MapCache()
        self.analyses: dict[str, Analysis] = {}
        self.plan_seconds: dict[str, float] = {}
        self.running: dict[str, asyncio.Task[None]] = {}
        self.dirty: set[str] = set()
        self.worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="roomba-dsl-check")
        self.schema_diagnostics = True
        # Per map document: the text its stations were last checked for, and the W501s.
        self.station_checks: dict[str, tuple[str, tuple[Diagnostic, ...]]] = {}

    # -- registration ----------------------------------------------------------------

    def register(self) -> None:
        # pygls marks each handler with attributes: plain functions, not bound methods.
        g = self.guarded
        features: list[tuple[str, Callable[[Any], Any], Any]] = [
            (lsp.INITIALIZE, g(self.on_initialize), None),
            (lsp.INITIALIZED, g(self.on_initialized), None),
            (lsp.TEXT_DOCUMENT_DID_OPEN, g(lambda p: self.schedule(p.text_document.uri)), None),
            (lsp.TEXT_DOCUMENT_DID_CHANGE, g(lambda p: self.schedule(p.text_document.uri)), None),
            (lsp.TEXT_DOCUMENT_DID_SAVE, g(self.on_saved), None),
            (lsp.TEXT_DOCUMENT_DID_CLOSE, g(self.on_closed), None),
            (lsp.WORKSPACE_DID_CHANGE_WATCHED_FILES, g(self.on_watched_files), None),
            (
                lsp.TEXT_DOCUMENT_COMPLETION,
                g(self.on_completion),
                lsp.CompletionOptions(trigger_characters=[" ", ","]),
            ),
            (lsp.TEXT_DOCUMENT_HOVER, g(self.on_hover), None),
            (lsp.TEXT_DOCUMENT_DEFINITION, g(self.on_definition), None),
            (lsp.TEXT_DOCUMENT_DOCUMENT_SYMBOL, g(self.on_symbols), None),
            (lsp.TEXT_DOCUMENT_FORMATTING, g(self.on_formatting), None),
        ]
        for name, handler, options in features:
            self.server.feature(name, options)(handler)

    def guarded(self, handler: Callable[[Any], T]) -> Callable[[Any], T | None]:
        """``handler``, answering None (and logging why) instead of failing a request."""

        def run(params: Any) -> T | None:
            try:
                return handler(params)
            except Exception as exc:  # a bug must not cost the user the server
                log.exception("request failed")
                self.server.window_log_message(
                    lsp.LogMessageParams(lsp.MessageType.Error, f"roomba-dsl: {exc!r}")
                )
                return None

        return run

    def on_initialize(self, params: lsp.InitializeParams) -> None:
        options = params.initialization_options
        if isinstance(options, dict) and options.get("schemaDiagnostics") is False:
            self.schema_diagnostics = False

    def on_initialized(self, params: lsp.InitializedParams) -> None:
        caps = self.server.client_capabilities.workspace
        watched = caps.did_change_watched_files if caps is not None else None
        if watched is None or not watched.dynamic_registration:
            return  # maps changed on disk are still seen at the next edit (a stat)
        watchers = [lsp.FileSystemWatcher(glob_pattern=g) for g in ("**/*.yaml", "**/*.yml")]
        registration = lsp.Registration(
            id="roomba-dsl-maps",
            method=lsp.WORKSPACE_DID_CHANGE_WATCHED_FILES,
            register_options=lsp.DidChangeWatchedFilesRegistrationOptions(watchers=watchers),
        )
        self.server.client_register_capability(lsp.RegistrationParams([registration]))

    # -- checking --------------------------------------------------------------------

    def schedule(self, uri: str) -> None:
        """Check ``uri`` soon; edits during a check fold into one more check."""
        if uri in self.running:
            self.dirty.add(uri)
            return
        self.running[uri] = asyncio.ensure_future(self.check_loop(uri))

    def on_saved(self, params: lsp.DidSaveTextDocumentParams) -> None:
        uri = params.text_document.uri
        if _kind(uri) == "map":
            self.maps.forget_stat(to_fs_path(uri) or uri)
            self.recheck_missions()
        self.schedule(uri)

    def on_closed(self, params: lsp.DidCloseTextDocumentParams) -> None:
        uri = params.text_document.uri
        self.analyses.pop(uri, None)
        self.plan_seconds.pop(uri, None)
        self.station_checks.pop(uri, None)
        self.publish(uri, None, ())

    def on_watched_files(self, params: lsp.DidChangeWatchedFilesParams) -> None:
        for change in params.changes:
            self.maps.forget_stat(to_fs_path(change.uri) or change.uri)
        self.recheck_missions()

    def recheck_missions(self) -> None:
        for uri in list(self.server.workspace.text_documents):
            if _kind(uri) == "mission":
                self.schedule(uri)

    async def check_loop(self, uri: str) -> None:
        try:
            while True:
                self.dirty.discard(uri)
                text = self.current(uri)
                if text is None:
                    return
                await self.check(text)
                if uri not in self.dirty:
                    return
        finally:
            self.running.pop(uri, None)

    async def check(self, text: _Text) -> None:
        try:
            if _kind(text.uri) == "mission":
                await self.check_mission(text)
            elif _kind(text.uri) == "map":
                await self.check_map(text)
        except Exception as exc:  # never silent: say so on the document
            log.exception("check failed")
            self.publish(text.uri, text, (_internal(text.path, exc),))

    async def check_mission(self, text: _Text) -> None:
        loop = asyncio.get_running_loop()
        first = await loop.run_in_executor(self.worker, check_text, text.text, text.path, self.maps)
        if text.uri in self.dirty:
            return  # a newer text is waiting; check that instead
        previous = self.analyses.get(text.uri)
        if self.plan_seconds.get(text.uri, 0.0) > QUICK_PLAN_S:
            early = in_order((*first.check_diagnostics, *carried_over(previous, first)))
            self.publish(text.uri, text, early)
        started = time.perf_counter()
        done = await loop.run_in_executor(self.worker, plan_checked, first)
        self.plan_seconds[text.uri] = time.perf_counter() - started
        self.analyses[text.uri] = done
        if text.uri not in self.dirty:
            self.publish(text.uri, text, done.diagnostics)

    async def check_map(self, text: _Text) -> None:
        if not is_map_text(text.text):
            self.publish(text.uri, text, ())
            return
        loop = asyncio.get_running_loop()
        found = await loop.run_in_executor(
            self.worker, _map_check, text.text, text.path, self.schema_diagnostics
        )
        if text.uri in self.dirty:
            return
        self.publish(text.uri, text, found.diagnostics)
        if found.loaded is None or not checks_stations(found.loaded):
            return
        # The stations' check costs up to a few tenths of a second: after the rest, and
        # not at all when the user typed meanwhile (the newer text gets it).
        checked = self.station_checks.get(text.uri)
        if checked is not None and checked[0] == text.text:
            stations = checked[1]
        else:
            stations = await loop.run_in_executor(
                self.worker, station_warnings, found.loaded, text.text, text.path
            )
            self.station_checks[text.uri] = (text.text, stations)
        if stations and text.uri not in self.dirty:
            self.publish(text.uri, text, (*found.diagnostics, *stations))

    def current(self, uri: str) -> _Text | None:
        if uri not in self.server.workspace.text_documents:
            return None
        doc = self.server.workspace.get_text_document(uri)
        return _Text(uri, to_fs_path(uri) or uri, doc.source, doc.version)

    def analysis(self, text: _Text) -> Analysis:
        """The analysis of ``text``: the stored one if it is of this text, else a check
        here and now (no plan; a hover on a statement's steps waits for the worker)."""
        stored = self.analyses.get(text.uri)
        if stored is not None and stored.text == text.text:
            return stored
        return check_text(text.text, text.path, self.maps)

    def publish(self, uri: str, text: _Text | None, found: Sequence[Diagnostic]) -> None:
        """Send ``found`` for ``text`` (None: clear them); nothing for a closed document."""
        if text is not None and uri not in self.server.workspace.text_documents:
            return  # closed while it was being checked
        lines = text.lines if text is not None else []
        self.server.text_document_publish_diagnostics(
            lsp.PublishDiagnosticsParams(
                uri=uri,
                version=text.version if text is not None else None,
                diagnostics=[self.diagnostic(d, lines, uri) for d in found],
            )
        )

    def diagnostic(self, diag: Diagnostic, lines: list[str], uri: str) -> lsp.Diagnostic:
        message = diag.message + (f"\nhint: {diag.hint}" if diag.hint else "")
        severity = (
            lsp.DiagnosticSeverity.Warning
            if diag.severity is Severity.WARNING
            else lsp.DiagnosticSeverity.Error
        )
        span = diag.span or Span(uri, 1, 1)
        return lsp.Diagnostic(
            range=self.range(span, lines),
            message=message,
            severity=severity,
            code=diag.code,
            source="roomba-dsl",
        )

    def range(self, span: Span, lines: list[str]) -> lsp.Range:
        """A Span (lines and columns from 1, in characters) in the client's units."""
        start = lsp.Position(span.line - 1, span.column - 1)
        end = lsp.Position(
            (span.end_line or span.line) - 1, (span.end_column or span.column + 1) - 1
        )
        if not lines:
            return lsp.Range(start, end)
        codec = self.server.workspace.position_codec
        return codec.range_to_client_units(
            lines, lsp.Range(_clamp(start, lines), _clamp(end, lines))
        )

    def position(self, text: _Text, position: lsp.Position) -> tuple[int, int]:
        """A client position ▶ (line, column) from 1, in characters."""
        codec = self.server.workspace.position_codec
        at = codec.position_from_client_units(text.lines, position)
        return at.line + 1, at.character + 1

    # -- requests --------------------------------------------------------------------

    def on_completion(self, params: lsp.CompletionParams) -> lsp.CompletionList | None:
        text = self.current(params.text_document.uri)
        if text is None or _kind(text.uri) != "mission":
            return None
        line, column = self.position(text, params.position)
        tokens = tokenize(text.text)
        found = complete(tokens, map_of_tokens(tokens, text.path, self.maps), line, column)
        replace = self.range(Span(text.path, line, found.start_column, line, column), text.lines)
        items = [
            lsp.CompletionItem(
                label=item.label,
                kind=_ITEM_KINDS.get(item.name_kind or item.kind, lsp.CompletionItemKind.Text),
                detail=item.detail,
                text_edit=lsp.TextEdit(replace, item.insert),
                insert_text_format=lsp.InsertTextFormat.Snippet
                if item.kind is ItemKind.STATEMENT
                else lsp.InsertTextFormat.PlainText,
                sort_text=f"{i:05d}",
            )
            for i, item in enumerate(found.items)
        ]
        return lsp.CompletionList(is_incomplete=found.incomplete, items=items)

    def on_hover(self, params: lsp.HoverParams) -> lsp.Hover | None:
        text = self.current(params.text_document.uri)
        if text is None or _kind(text.uri) != "mission":
            return None
        line, column = self.position(text, params.position)
        shown = hover(self.analysis(text), line, column)
        if shown is None:
            return None
        return lsp.Hover(lsp.MarkupContent(lsp.MarkupKind.Markdown, shown))

    def on_definition(self, params: lsp.DefinitionParams) -> lsp.Location | None:
        text = self.current(params.text_document.uri)
        if text is None:
            return None
        line, column = self.position(text, params.position)
        if _kind(text.uri) == "map":
            span = crossroad_definition(text.text, text.path, line, column)
            target_lines = text.lines
        elif _kind(text.uri) == "mission":
            span = definition(self.analysis(text), self.maps, line, column)
            target_lines = self.file_lines(span.file) if span is not None else []
        else:
            return None
        if span is None:
            return None
        uri = text.uri if _kind(text.uri) == "map" else _file_uri(span.file)
        return lsp.Location(uri, self.range(span, target_lines))

    def on_symbols(self, params: lsp.DocumentSymbolParams) -> list[lsp.DocumentSymbol]:
        text = self.current(params.text_document.uri)
        if text is None or _kind(text.uri) != "mission":
            return []
        found = self.analysis(text)
        if found.mission is None:
            return []
        lines = text.lines
        return [self.symbol(s, lines) for s in symbols(found.mission, found.tokens)]

    def symbol(self, symbol: Symbol, lines: list[str]) -> lsp.DocumentSymbol:
        return lsp.DocumentSymbol(
            name=symbol.name,
            kind=_SYMBOL_KINDS[symbol.kind],
            range=self.range(symbol.span, lines),
            selection_range=self.range(symbol.keyword, lines),
            children=[self.symbol(c, lines) for c in symbol.children] or None,
        )

    def on_formatting(self, params: lsp.DocumentFormattingParams) -> list[lsp.TextEdit]:
        text = self.current(params.text_document.uri)
        if text is None or _kind(text.uri) != "mission":
            return []
        try:
            formatted = format_mission(text.text, text.path)
        except MissionSyntaxError:  # its diagnostic is already shown
            return []
        if formatted == text.text:
            return []
        lines = text.lines
        end = lsp.Position(len(lines), 0)
        return [lsp.TextEdit(lsp.Range(lsp.Position(0, 0), end), formatted)]

    def file_lines(self, path: str) -> list[str]:
        """The lines of a file on disk (a map, for a definition's range)."""
        uri = _file_uri(path)
        if uri in self.server.workspace.text_documents:
            return _Text(uri, path, self.server.workspace.get_text_document(uri).source, None).lines
        try:
            with open(path, encoding="utf-8", errors="replace") as handle:
                return _Text(uri, path, handle.read(), None).lines
        except OSError:
            return []


def _map_check(text: str, path: str, schema: bool) -> MapCheck:
    return map_check(text, path, schema=schema)


def _kind(uri: str) -> str | None:
    lowered = uri.lower()
    if lowered.endswith(".mission"):
        return "mission"
    if lowered.endswith((".yaml", ".yml")):
        return "map"
    return None


def _file_uri(path: str) -> str:
    return from_fs_path(path) or path


def _clamp(position: lsp.Position, lines: list[str]) -> lsp.Position:
    line = min(max(position.line, 0), len(lines) - 1)
    width = len(lines[line].rstrip("\n"))
    return lsp.Position(line, min(max(position.character, 0), width))


def _internal(path: str, exc: Exception) -> Diagnostic:
    return Diagnostic(
        "L100",
        f"roomba-dsl could not check this file: {type(exc).__name__}: {exc}",
        Span(path, 1, 1),
        "this is a bug in roomba-dsl; please report it with the file",
    )


_ITEM_KINDS: dict[object, lsp.CompletionItemKind] = {
    ItemKind.KEYWORD: lsp.CompletionItemKind.Keyword,
    ItemKind.STATEMENT: lsp.CompletionItemKind.Snippet,
    NameKind.CROSSROAD: lsp.CompletionItemKind.Variable,
    NameKind.STATION: lsp.CompletionItemKind.Constant,
    NameKind.PATH: lsp.CompletionItemKind.Field,
    NameKind.DIRECTED_PATH: lsp.CompletionItemKind.Field,
    NameKind.ACTION: lsp.CompletionItemKind.EnumMember,
    NameKind.COST: lsp.CompletionItemKind.EnumMember,
    NameKind.UNIT: lsp.CompletionItemKind.Unit,
}
_SYMBOL_KINDS = {
    SymbolKind.HEADER: lsp.SymbolKind.Property,
    SymbolKind.MOVE: lsp.SymbolKind.Function,
    SymbolKind.BLOCK: lsp.SymbolKind.Namespace,
    SymbolKind.PAUSE: lsp.SymbolKind.Event,
}

"""A reader for the plain layout of map files: the fast half of reading YAML.

Stage: under the map loader's fast path (:mod:`roomba_dsl.map.fastpath`). Input: the
text of a map file; output: the same plain values that PyYAML gives for it
(:func:`roomba_dsl.map.yamlio.load_yaml`), or None when the text uses anything outside
the layout below. None is never an error: the caller then reads the file with PyYAML,
which gives the located diagnostics.

The layout is what ``map generate``, ``map build`` and hand-written maps use:

- block mappings (``key:`` with the value on the line or nested below it, deeper);
- block sequences (``- item``, indented or level with their key), whose items are
  scalars or one-line flow mappings;
- one-line flow mappings ``{key: value, key: value}`` of scalars and of such mappings
  (``{from: A.E, to: B.W, marks: {to: 2}}``);
- comments on their own line or after a value (`` #``), blank lines.

Scalars are read only where PyYAML's YAML 1.1 rules give an unmistakable answer:
decimal numbers without ``+``, ``_``, leading zeros or exponent-free ``e`` (``2.455``,
``-3``, ``1.0e-05``), ``null``/``~``, and text that starts with a letter or ``_`` and
is not one of YAML 1.1's words for true, false or null (``yes``, ``Off`` ...). Quotes,
tags, anchors, aliases, merge keys, multi-line scalars, flow sequences, tabs, carriage
returns, control characters, ``---`` and duplicate keys all give None, as does a
number that overflows to infinity (the exact pass names it, M106).

Measured on the generated 100x100 grid (1.16 MB): 0.12 s of CPU, where libyaml's
composer and the located values take 0.47 s (1.2 s with the cyclic collector running),
and no compiled code. yaml-rs (0.08 s) reads YAML 1.2, where ``yes``, ``012`` and
``1e3`` mean other things than in PyYAML's YAML 1.1; rapidyaml parses in 0.02 s but
leaves a tree to walk from Python, and has no armv7 wheel.
"""

from __future__ import annotations

import math
import re
from typing import Any

_LINE = re.compile(
    r"(?P<indent> *)(?:(?P<key>[A-Za-z_][A-Za-z0-9_.-]*):(?: +(?P<value>.*?))?|- +(?P<item>.*?)) *"
)
_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_.-]*")
_NUMBER = re.compile(r"(?P<int>-?(?:0|[1-9][0-9]*))|(?P<float>-?[0-9]+\.[0-9]*(?:[eE][-+][0-9]+)?)")
# Text PyYAML reads as a string, save for the reserved words below (a quote is
# special only at the start; a comma ends a scalar in a flow mapping).
_BLOCK_TEXT = re.compile(r"[A-Za-z_][^:#\[\]{}]*")
_FLOW_TEXT = re.compile(r"[A-Za-z_][^:#,\[\]{}]*")
_RESERVED = frozenset(
    w
    for word in ("yes", "no", "true", "false", "on", "off", "null")
    for w in (word, word.capitalize(), word.upper())
)
_NULL = frozenset(("null", "Null", "NULL", "~"))
_FLOW_KEYS = frozenset(("x", "y", "from", "to", "back", "left", "straight", "right"))
"""Keys of nearly every flow mapping in a map file: known good, no pattern to match."""
# PyYAML's reader refuses these characters; tabs and CR change how lines split.
# NEL and the Unicode line and paragraph separators break lines in YAML 1.1; the BOM
# is read only at the start. None of them is in a plain map.
_REFUSED = re.compile(
    r"[^\n\x20-\x7e\xa0-\u2027\u202a-\ud7ff\ue000-\ufefe\uff00-\ufffd\U00010000-\U0010ffff]"
)


class _NotPlain(Exception):
    """The text is outside the plain layout (not an error: PyYAML reads it)."""


def read_plain(text: str) -> dict[str, Any] | None:
    """The values of a map file's text in the plain layout, or None (see the module)."""
    if _REFUSED.search(text):
        return None
    try:
        return _Reader(text.split("\n")).document()
    except _NotPlain:
        return None


class _Reader:
    """One pass over the lines; each collection is read by the call that opened it."""

    def __init__(self, lines: list[str]) -> None:
        self.lines = lines
        self.i = 0
        self._seen: tuple[int, re.Match[str] | None] = (-1, None)

    def _peek(self) -> re.Match[str] | None:
        """The next content line (comments and blank lines skipped), not consumed."""
        if self._seen[0] == self.i:
            return self._seen[1]
        lines = self.lines
        while self.i < len(lines):
            line = lines[self.i]
            if "#" in line:
                line = _without_comment(line)
            if line.strip():
                match = _LINE.fullmatch(line)
                if match is None:
                    raise _NotPlain
                self._seen = (self.i, match)
                return match
            self.i += 1
        self._seen = (self.i, None)
        return None

    def document(self) -> dict[str, Any]:
        first = self._peek()
        if first is None or first["indent"] or first["key"] is None:
            raise _NotPlain
        out = self._mapping(0)
        if self._peek() is not None:
            raise _NotPlain  # a line less indented than the root: not this layout
        return out

    def _mapping(self, indent: int) -> dict[str, Any]:
        out: dict[str, Any] = {}
        while (line := self._peek()) is not None and len(line["indent"]) == indent:
            key = line["key"]
            if key is None or key in out:
                raise _NotPlain  # an item among keys, or a duplicate key (M002)
            self.i += 1
            value = line["value"]
            out[key] = self._nested(indent) if not value else _value(value, _BLOCK_TEXT)
        if line is not None and len(line["indent"]) > indent:
            raise _NotPlain  # deeper than its siblings: a continuation line
        return out

    def _nested(self, indent: int) -> Any:
        """The value of ``key:`` with nothing after it: a collection below, or null."""
        line = self._peek()
        if line is None:
            return None
        deeper = len(line["indent"])
        if line["item"] is not None and deeper >= indent:
            return self._sequence(deeper)
        if deeper > indent:
            return self._mapping(deeper)
        return None

    def _sequence(self, indent: int) -> list[Any]:
        out: list[Any] = []
        while (line := self._peek()) is not None and len(line["indent"]) == indent:
            item = line["item"]
            if item is None:
                break  # a key level with an indentless sequence ends it
            self.i += 1
            out.append(_value(item, _BLOCK_TEXT))
        if line is not None and len(line["indent"]) > indent:
            raise _NotPlain
        return out


def _without_comment(line: str) -> str:
    stripped = line.lstrip(" ")
    if stripped.startswith("#"):
        return ""
    at = line.find(" #")
    if at < 0 or "#" in line[:at]:
        raise _NotPlain  # a '#' inside a scalar
    return line[:at]


def _value(text: str, text_pattern: re.Pattern[str]) -> Any:
    if text.startswith("{"):
        if not text.endswith("}"):
            raise _NotPlain
        return _flow_mapping(text[1:-1])
    return _scalar(text, text_pattern)


def _flow_mapping(inner: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if not inner.strip():
        return out
    for part in _flow_items(inner):
        key, colon, value = part.partition(": ")
        key = key.lstrip(" ")
        if not colon or key in out or (key not in _FLOW_KEYS and not _KEY.fullmatch(key)):
            raise _NotPlain
        value = value.strip(" ")
        out[key] = _value(value, _FLOW_TEXT)
    return out


def _flow_items(inner: str) -> list[str]:
    """The ``key: value`` items of a flow mapping's inside, split at its own commas (a
    nested mapping such as ``marks: {to: 2, from: 1}`` keeps its commas)."""
    if "{" not in inner:
        return inner.split(",")
    items: list[str] = []
    depth = start = 0
    for i, char in enumerate(inner):
        if char == "{":
            depth += 1
        elif char == "}":
            depth -= 1
            if depth < 0:
                raise _NotPlain
        elif char == "," and depth == 0:
            items.append(inner[start:i])
            start = i + 1
    if depth:
        raise _NotPlain
    items.append(inner[start:])
    return items


def _scalar(text: str, text_pattern: re.Pattern[str]) -> Any:
    number = _NUMBER.fullmatch(text)
    if number is not None:
        if number.lastgroup == "int":
            return int(text)
        value = float(text)
        if not math.isfinite(value):
            raise _NotPlain
        return value
    if text in _NULL:
        return None
    if text in _RESERVED or not text_pattern.fullmatch(text):
        raise _NotPlain
    return text

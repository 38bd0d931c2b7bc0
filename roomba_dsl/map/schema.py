"""JSON Schemas of the YAML files and their check: the only module that imports jsonschema.

Maps, virtual-robot scenarios and robot profiles each ship a schema (draft 2020-12)
inside the package; editors use them for completion through a
``# yaml-language-server: $schema=...`` line, and ``roomba-dsl schema KIND`` prints
them. :func:`check_schema` turns every violation into a Diagnostic that points into
the file, in the order of the file, with the codes of the file's kind.

Besides standard keywords, a schema may carry three annotations of ours (editors
ignore them):

- ``x-hint``: the hint of each problem that subschema reports itself;
- ``x-key-name``: what an object's keys are, for "missing" and "unknown" messages
  ("action column": ``reliability: missing action columns back, left``);
- ``x-out-of-range``: the message when a bound fails, ``{value}`` for the value.

jsonschema is imported only for a document jsonschema-rs (where it is installed:
:mod:`roomba_dsl.map.schema_rs`) does not accept, which is where the
messages are needed: importing it and building its validator cost about 0.07 s of
every `compile` and `validate`, for the robot profile they read.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import cache
from importlib import resources
from typing import TYPE_CHECKING, Any

from roomba_dsl.errors import Diagnostic, Span, did_you_mean
from roomba_dsl.map import schema_rs
from roomba_dsl.map.yamlio import KeyPath, Located, number_text

if TYPE_CHECKING:
    import jsonschema


@dataclass(frozen=True, slots=True)
class SchemaCodes:
    """The diagnostic code of each kind of schema problem, for one kind of file."""

    missing: str
    unknown_key: str
    wrong_type: str
    bad_value: str
    """Out of range, not matching a pattern, too few items..."""
    unknown_name: str
    """Not one of a fixed set of words."""
    non_finite: str
    version: str


@dataclass(frozen=True, slots=True)
class Schema:
    """A kind of YAML file and the JSON Schema it is checked against."""

    name: str
    """What ``roomba-dsl schema NAME`` calls it, and the messages call the file."""
    package: str
    resource: str
    codes: SchemaCodes
    non_finite_hint: str
    """The hint for a NaN or an infinity where the schema gives none of its own."""

    def text(self) -> str:
        """The schema as JSON text."""
        return resources.files(self.package).joinpath(self.resource).read_text("utf-8")


MAP_SCHEMA = Schema(
    "map",
    "roomba_dsl.map",
    "map.schema.json",
    SchemaCodes("M101", "M102", "M103", "M104", "M104", "M106", "M105"),
    "positions are metres and probabilities 0 to 1: write a number",
)


def _finite_number(checker: Any, instance: Any) -> bool:
    # YAML's .nan and .inf are floats, and NaN passes every bound: a schema "number"
    # is a finite one here. Whole numbers are finite however long (their bounds say
    # whether they are too big).
    if isinstance(instance, float):
        return math.isfinite(instance)
    return isinstance(instance, int) and not isinstance(instance, bool)


@cache
def _validator(schema: Schema) -> jsonschema.protocols.Validator:
    import jsonschema  # only for a document with problems (see the module)

    document = json.loads(schema.text())
    base = jsonschema.validators.validator_for(document)
    base.check_schema(document)
    cls = jsonschema.validators.extend(  # type: ignore[no-untyped-call]
        base, type_checker=base.TYPE_CHECKER.redefine("number", _finite_number)
    )
    # The schemas have no recursion, so their local $refs can be inlined; resolving a
    # $ref per value is most of jsonschema's time on a 10,000-crossroad map.
    validator: jsonschema.protocols.Validator = cls(
        _inline_refs(document, document.get("$defs", {}))
    )
    return validator


def _inline_refs(node: Any, defs: dict[str, Any]) -> Any:
    if isinstance(node, dict):
        if "$ref" in node:
            target = _inline_refs(defs[node["$ref"].removeprefix("#/$defs/")], defs)
            return {**target, **{k: _inline_refs(v, defs) for k, v in node.items() if k != "$ref"}}
        return {k: _inline_refs(v, defs) for k, v in node.items() if k != "$defs"}
    if isinstance(node, list):
        return [_inline_refs(v, defs) for v in node]
    return node


def check_schema(
    located: Located, schema: Schema = MAP_SCHEMA, *, accelerated: bool = True
) -> list[Diagnostic]:
    """Every schema violation of the document, as diagnostics in the order of the file.

    A value with a problem of its own type (a NaN where a number belongs) gets that
    one diagnostic, not also the bounds it then fails.

    Args:
        accelerated: a document jsonschema-rs accepts has none (False: jsonschema
            checks every document, as where jsonschema-rs is not installed).
    """
    if accelerated and schema_rs.accepts(located.value, schema.text()):
        return []
    return [diagnostic for _, diagnostic in schema_problems(located, schema)]


def schema_problems(located: Located, schema: Schema) -> list[tuple[KeyPath, Diagnostic]]:
    """Like :func:`check_schema`, each diagnostic with the key path of the value it is
    about (so a reader can skip what the schema refused)."""
    found: list[tuple[KeyPath, Diagnostic]] = []
    typed: set[KeyPath] = set()
    said: set[tuple[KeyPath, tuple[str | int, ...]]] = set()
    errors = sorted(_validator(schema).iter_errors(located.value), key=_type_first)
    for error in errors:
        path = tuple(error.absolute_path)
        if path in typed:
            continue
        if error.validator == "type":
            typed.add(path)
        if error.validator == "required":
            # jsonschema gives one error per missing key; one diagnostic names them all.
            rule = (path, tuple(error.absolute_schema_path))
            if rule in said:
                continue
            said.add(rule)
        found.extend(_Diagnoser(located, schema, error).diagnostics())
    return sorted(found, key=lambda item: in_file_order(item[1]))


def _type_first(error: jsonschema.ValidationError) -> bool:
    return error.validator != "type"


def in_file_order(diagnostic: Diagnostic) -> tuple[int, int]:
    """Sort key: where a diagnostic is in its file (those without a place first)."""
    span = diagnostic.span
    return (span.line, span.column) if span is not None else (0, 0)


_TYPE_WORDS = {
    "object": "a mapping",
    "array": "a list",
    "string": "text",
    "number": "a number",
    "integer": "a whole number",
    "null": "nothing",
    "boolean": "true or false",
}


def describe(value: Any) -> str:
    """A value as a message names it: ``the number 3``, ``the text 'abc'``, ``a list``."""
    if isinstance(value, bool):
        return "true/false"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    if value is None:
        return "nothing"
    if isinstance(value, int | float):
        return f"the number {number_text(value)}"
    return f"the text {str(value)[:40]!r}"


def where(path: KeyPath, message: str) -> str:
    """``message`` prefixed by the dotted key path it is about (none at the top)."""
    return f"{'.'.join(map(str, path))}: {message}" if path else message


def _plural(noun: str, count: int) -> str:
    return noun if count == 1 else noun + "s"


def _bound_text(value: float) -> str:
    return str(value) if isinstance(value, int) else number_text(value)


def _range_text(sub: dict[str, Any]) -> str:
    low = (
        f"above {_bound_text(sub['exclusiveMinimum'])}"
        if "exclusiveMinimum" in sub
        else f"at least {_bound_text(sub['minimum'])}"
        if "minimum" in sub
        else None
    )
    high = (
        f"below {_bound_text(sub['exclusiveMaximum'])}"
        if "exclusiveMaximum" in sub
        else f"at most {_bound_text(sub['maximum'])}"
        if "maximum" in sub
        else None
    )
    if "minimum" in sub and "maximum" in sub:
        return f"from {_bound_text(sub['minimum'])} to {_bound_text(sub['maximum'])}"
    return " and ".join(part for part in (low, high) if part)


class _Diagnoser:
    """The diagnostics of one jsonschema error, in the words of the file's kind."""

    def __init__(self, located: Located, schema: Schema, error: jsonschema.ValidationError):
        self.located = located
        self.codes = schema.codes
        self.noun = schema.name
        self.non_finite_hint = schema.non_finite_hint
        self.error = error
        self.path: KeyPath = tuple(error.absolute_path)
        # jsonschema types these as "maybe unset"; on an error they are always set.
        self.sub: dict[str, Any] = error.schema if isinstance(error.schema, dict) else {}
        self.expected: Any = error.validator_value
        self.instance: Any = error.instance
        self.hint: str | None = self.sub.get("x-hint")

    def diagnostic(
        self,
        code: str,
        message: str,
        span: Span | None = None,
        hint: str | None = None,
        *,
        prefix: bool = True,
        about: KeyPath | None = None,
    ) -> tuple[KeyPath, Diagnostic]:
        """A diagnostic, with the key path of what it refuses (default: the value)."""
        diagnostic = Diagnostic(
            code,
            where(self.path, message) if prefix else message,
            span or self.located.span(self.path),
            hint if hint is not None else self.hint,
        )
        return (self.path if about is None else about), diagnostic

    def diagnostics(self) -> list[tuple[KeyPath, Diagnostic]]:
        by_keyword = {
            "required": self._required,
            "dependentRequired": self._dependent_required,
            "additionalProperties": self._additional_properties,
            "type": self._type,
            "enum": self._enum,
            "const": self._const,
            "pattern": self._pattern,
            "minimum": self._bound,
            "maximum": self._bound,
            "exclusiveMinimum": self._bound,
            "exclusiveMaximum": self._bound,
            "minItems": self._min_items,
            "minProperties": self._min_properties,
            "maxProperties": self._max_properties,
            "minLength": self._min_length,
        }
        handler = by_keyword.get(str(self.error.validator))
        if handler is not None:
            return handler()
        return [self.diagnostic(self.codes.bad_value, self.error.message[:200])]

    def _key_name(self) -> str:
        return str(self.sub.get("x-key-name", "key"))

    def _required(self) -> list[tuple[KeyPath, Diagnostic]]:
        instance = self.instance if isinstance(self.instance, dict) else {}
        missing = [key for key in self.expected if key not in instance]
        noun = _plural(self._key_name(), len(missing))
        return [
            self.diagnostic(
                self.codes.missing,
                f"missing {noun} {', '.join(missing)}",
                self.located.span(self.path, key=True),
            )
        ]

    def _dependent_required(self) -> list[tuple[KeyPath, Diagnostic]]:
        instance = self.instance if isinstance(self.instance, dict) else {}
        return [
            self.diagnostic(
                self.codes.missing,
                f"{key} needs {' and '.join(needs)} too",
                self.located.span((*self.path, key), key=True),
            )
            for key, needs in self.expected.items()
            if key in instance and any(need not in instance for need in needs)
        ]

    def _additional_properties(self) -> list[tuple[KeyPath, Diagnostic]]:
        if not isinstance(self.instance, dict):
            return []
        allowed = sorted(self.sub.get("properties", {}))
        name = self._key_name()
        return [
            self.diagnostic(
                self.codes.unknown_key,
                f"unknown {name} {key!r}",
                self.located.span((*self.path, key), key=True),
                did_you_mean(key, allowed) or f"known {name}s: {', '.join(allowed)}",
                about=(*self.path, key),
            )
            for key in self.instance
            if key not in allowed
        ]

    def _type(self) -> list[tuple[KeyPath, Diagnostic]]:
        instance = self.instance
        wanted = self.expected if isinstance(self.expected, list) else [self.expected]
        if (
            isinstance(instance, float)
            and not math.isfinite(instance)
            and {"number", "integer"} & set(wanted)
        ):
            return [
                self.diagnostic(
                    self.codes.non_finite,
                    f"{number_text(instance)} is not a finite number",
                    hint=self.hint or self.non_finite_hint,
                )
            ]
        words = " or ".join(_TYPE_WORDS.get(str(w), str(w)) for w in wanted)
        message = f"expected {words}, got {describe(instance)}"
        return [self.diagnostic(self.codes.wrong_type, message)]

    def _enum(self) -> list[tuple[KeyPath, Diagnostic]]:
        options = [str(option) for option in self.expected]
        title = self.sub.get("title")
        message = (
            f"unknown {str(title).lower()} {self.instance!r}"
            if title is not None
            else f"{describe(self.instance)} is not one of {', '.join(options)}"
        )
        hint = did_you_mean(str(self.instance), options) or self.hint
        if hint is None and title is not None:
            hint = f"{title}s: {', '.join(options)}"
        return [self.diagnostic(self.codes.unknown_name, message, hint=hint)]

    def _const(self) -> list[tuple[KeyPath, Diagnostic]]:
        if self.path == ("version",):
            return [
                self.diagnostic(
                    self.codes.version,
                    f"unsupported {self.noun} format version {self.instance!r}",
                    hint=f"this roomba-dsl reads `version: {self.expected}`",
                    prefix=False,
                )
            ]
        return [self.diagnostic(self.codes.bad_value, f"must be {self.expected!r}")]

    def _pattern(self) -> list[tuple[KeyPath, Diagnostic]]:
        title = str(self.sub.get("title", "name")).lower()
        value = self.instance
        span = None
        if "propertyNames" in self.error.absolute_schema_path:
            span = self.located.span((*self.path, str(value)), key=True)  # the key itself
        return [self.diagnostic(self.codes.bad_value, f"{value!r} is not a valid {title}", span)]

    def _bound(self) -> list[tuple[KeyPath, Diagnostic]]:
        value = number_text(self.instance)
        template = self.sub.get("x-out-of-range")
        if template is not None:
            return [self.diagnostic(self.codes.bad_value, str(template).format(value=value))]
        message = f"must be {_range_text(self.sub)}, not {value}"
        return [self.diagnostic(self.codes.bad_value, message)]

    def _min_items(self) -> list[tuple[KeyPath, Diagnostic]]:
        count = len(self.instance)
        return [
            self.diagnostic(
                self.codes.bad_value,
                f"needs at least {self.expected} {_plural('item', self.expected)}, has {count}",
            )
        ]

    def _min_properties(self) -> list[tuple[KeyPath, Diagnostic]]:
        noun = _plural(self._key_name(), self.expected)
        return [self.diagnostic(self.codes.bad_value, f"needs at least {self.expected} {noun}")]

    def _max_properties(self) -> list[tuple[KeyPath, Diagnostic]]:
        keys = ", ".join(self.instance)
        noun = _plural(self._key_name(), self.expected)
        return [
            self.diagnostic(
                self.codes.bad_value, f"at most {self.expected} {noun} allowed, has {keys}"
            )
        ]

    def _min_length(self) -> list[tuple[KeyPath, Diagnostic]]:
        return [self.diagnostic(self.codes.bad_value, "must not be empty")]

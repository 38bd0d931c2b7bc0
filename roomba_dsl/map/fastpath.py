"""The map loader's fast path: a valid map file's values, without YAML nodes or spans.

Stage: first try of :func:`roomba_dsl.map.load.load_map_bytes`. Input: a map file's
bytes; output: its values when they are plainly laid out
(:mod:`roomba_dsl.map.plainyaml`) and pass the map schema, else None. The loader then
runs its semantic checks on them; on any problem, or on None, it reads the file again
with the exact located pass (PyYAML nodes, jsonschema's every error, spans), so a
broken file gets the same diagnostics as ever, all at once.

The schema check is jsonschema-rs where it is installed (it is a dependency on the
platforms it has wheels for; :mod:`roomba_dsl.map.schema_rs`), else jsonschema itself
on the values. jsonschema-rs only answers "valid or not": every message still comes
from jsonschema.

Measured on the generated 100x100 grid (process CPU): jsonschema takes about 1 s,
fastjsonschema (pure Python, draft 7 only) 0.22 s, jsonschema-rs 0.02 s.
"""

from __future__ import annotations

from functools import cache
from importlib import resources
from typing import Any

from roomba_dsl.map import schema_rs
from roomba_dsl.map.plainyaml import read_plain
from roomba_dsl.map.yamlio import MAX_BYTES, Located


def fast_document(data: bytes, *, accelerated: bool = True) -> dict[str, Any] | None:
    """The values of a map file that reads plainly and passes the schema, else None.

    Args:
        accelerated: use jsonschema-rs when it is installed; False checks with
            jsonschema, as on a platform without jsonschema-rs.
    """
    if len(data) > MAX_BYTES:
        return None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        return None
    document = read_plain(text)
    if document is None or not schema_valid(document, accelerated=accelerated):
        return None
    return document


def schema_valid(document: dict[str, Any], *, accelerated: bool = True) -> bool:
    """Whether ``document`` passes the map schema (and has only finite numbers)."""
    if accelerated and schema_rs.installed():
        return schema_rs.accepts(document, _map_schema_text())
    from roomba_dsl.map.schema import check_schema  # jsonschema, on this platform

    located = Located("<fast path>", document, {}, {})
    return not check_schema(located, accelerated=False)


@cache
def _map_schema_text() -> str:
    # The packaged schema file, read here rather than through map.schema so that a
    # valid map is loaded without importing jsonschema at all.
    return resources.files("roomba_dsl.map").joinpath("map.schema.json").read_text("utf-8")


def accelerated_schema() -> bool:
    """Whether jsonschema-rs is installed and used for the fast path."""
    return schema_rs.installed()

"""jsonschema-rs, where it is installed: whether a document passes a JSON Schema, fast.

The only module that imports jsonschema_rs (a dependency on the platforms it has
wheels for). It only answers "valid or not"; every message comes from jsonschema
(:mod:`roomba_dsl.map.schema`), which is imported only for a document this does not
accept. Measured on the generated 100x100 grid (process CPU): jsonschema takes about
1 s, jsonschema-rs 0.02 s; for the small robot profile that `compile` and `validate`
read, importing jsonschema and building its validator was 0.07 s of the command.
"""

from __future__ import annotations

import json
from functools import cache
from typing import Any, Protocol


class _Validator(Protocol):
    def is_valid(self, instance: Any) -> bool: ...


def installed() -> bool:
    """Whether jsonschema-rs can be imported here."""
    return _module() is not None


def accepts(document: Any, schema_text: str) -> bool:
    """Whether jsonschema-rs is installed and finds ``document`` valid under the schema
    whose JSON text is ``schema_text`` (False: jsonschema is to decide)."""
    validator = _validator(schema_text)
    if validator is None:
        return False
    try:
        return validator.is_valid(document)
    except (ValueError, OverflowError, TypeError):
        return False  # what it cannot represent (NaN, huge whole numbers): jsonschema


@cache
def _validator(schema_text: str) -> _Validator | None:
    module = _module()
    if module is None:
        return None
    validator: _Validator = module.validator_for(json.loads(schema_text))
    return validator


@cache
def _module() -> Any:
    try:
        import jsonschema_rs
    except ImportError:
        return None
    return jsonschema_rs

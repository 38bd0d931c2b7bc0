"""JSON text with indentation, as ``json.dumps(value, indent=N)`` writes it, faster.

The standard library writes indented JSON with its pure-Python encoder (its C encoder
only writes compact text), a generator per container: 0.08 s for the 7,500 steps of a
100-goal plan on a 10,000-crossroad map, a twentieth of that compile. This writes the
same characters into one list (a test compares the two on every example plan and on
the awkward values: non-ASCII text, NaN and infinities, empty and nested containers,
tuples, non-string keys). Cycles are not looked for: the documents here are trees.
"""

from __future__ import annotations

from json.encoder import encode_basestring_ascii
from typing import Any

_float_text = float.__repr__
_int_text = int.__repr__


def dumps_indented(value: object, indent: int = 2) -> str:
    """``json.dumps(value, indent=indent)``, character for character.

    Raises:
        TypeError: a value JSON has no form for (as json.dumps does).
    """
    out: list[str] = []
    _write(value, out, "\n", " " * indent)
    return "".join(out)


def _write(value: Any, out: list[str], newline: str, step: str) -> None:
    if isinstance(value, str):
        out.append(encode_basestring_ascii(value))
    elif value is None:
        out.append("null")
    elif value is True:
        out.append("true")
    elif value is False:
        out.append("false")
    elif isinstance(value, int):
        out.append(_int_text(value))
    elif isinstance(value, float):
        out.append(_number(value))
    elif isinstance(value, dict):
        _write_dict(value, out, newline, step)
    elif isinstance(value, list | tuple):
        if not value:
            out.append("[]")
            return
        inner = newline + step
        separator = "[" + inner
        for item in value:
            out.append(separator)
            _write(item, out, inner, step)
            separator = "," + inner
        out.append(newline + "]")
    else:
        raise TypeError(f"Object of type {type(value).__name__} is not JSON serializable")


def _write_dict(value: dict[Any, Any], out: list[str], newline: str, step: str) -> None:
    if not value:
        out.append("{}")
        return
    inner = newline + step
    separator = "{" + inner
    for key, item in value.items():
        name = encode_basestring_ascii(key) if type(key) is str else _key(key)
        out.append(separator + name + ": ")
        # The common leaves without a call: most values of a plan are names and numbers.
        kind = type(item)
        if kind is str:
            out.append(encode_basestring_ascii(item))
        elif kind is int:
            out.append(_int_text(item))
        elif kind is float and item - item == 0.0:  # finite
            out.append(_float_text(item))
        else:
            _write(item, out, inner, step)
        separator = "," + inner
    out.append(newline + "}")


def _number(value: float) -> str:
    if value != value:
        return "NaN"
    if value == float("inf"):
        return "Infinity"
    if value == -float("inf"):
        return "-Infinity"
    return _float_text(value)


def _key(key: object) -> str:
    if isinstance(key, str):
        return encode_basestring_ascii(key)
    if isinstance(key, float):
        return encode_basestring_ascii(_number(key))
    if key is True:
        return '"true"'
    if key is False:
        return '"false"'
    if key is None:
        return '"null"'
    if isinstance(key, int):
        return encode_basestring_ascii(_int_text(key))
    raise TypeError(f"keys must be str, int, float, bool or None, not {type(key).__name__}")

"""The map loader's fast path gives the exact pass's Map and diagnostics, on either schema
check (jsonschema-rs, or jsonschema where it is not installed).

References: PyYAML through yamlio (the values), jsonschema (validity) and the exact
located pass (Maps and diagnostics); every map and broken map in the repository is a
case, and hypothesis writes YAML that mixes the plain layout with what YAML 1.1 reads
differently (``yes``, ``012``, ``1e3``, quotes, tags, tabs, continuation lines).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from roomba_dsl.errors import MapError
from roomba_dsl.map.fastpath import accelerated_schema, fast_document, schema_valid
from roomba_dsl.map.generate import generate_grid
from roomba_dsl.map.load import load_map_bytes, load_map_exact, map_from_document
from roomba_dsl.map.plainyaml import read_plain
from roomba_dsl.map.yamlio import dump_yaml, load_yaml
from tests.conftest import DATA, MAPS, ROOT

INVALID = sorted((DATA / "maps" / "invalid").glob("*.yaml"))
VALID = sorted(MAPS.glob("*.yaml"))
EVERY_YAML = sorted(
    {*VALID, *INVALID, *ROOT.glob("examples/**/*.yaml"), *ROOT.glob("roomba_dsl/data/**/*.yaml")}
)


def _pyyaml_values(data: bytes) -> object:
    located, _ = load_yaml("f.yaml", data)
    return None if located is None else located.value


@pytest.fixture(scope="module")
def grid_bytes() -> bytes:
    return dump_yaml(generate_grid(12, 9, seed=3)).encode()


@pytest.mark.parametrize("path", EVERY_YAML, ids=lambda p: p.name)
def test_the_plain_reader_gives_pyyamls_values_or_nothing(path: Path) -> None:
    data = path.read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        return  # the fast path does not read it either (fast_document)
    plain = read_plain(text)
    if plain is not None:
        assert plain == _pyyaml_values(data)


def test_the_plain_reader_reads_the_shipped_and_generated_layouts(grid_bytes: bytes) -> None:
    # Otherwise the fast path would be a slow path with extra steps.
    for data in (grid_bytes, *(p.read_bytes() for p in VALID)):
        assert read_plain(data.decode()) == _pyyaml_values(data)


@pytest.mark.parametrize("accelerated", [True, False], ids=["jsonschema-rs", "jsonschema"])
@pytest.mark.parametrize("path", [*VALID, "grid"], ids=lambda p: getattr(p, "name", p))
def test_valid_maps_are_the_same_map_on_every_path(
    path: Path | str, accelerated: bool, grid_bytes: bytes
) -> None:
    data = grid_bytes if path == "grid" else Path(path).read_bytes()
    file = str(path)
    document = fast_document(data, accelerated=accelerated)
    assert document is not None  # the fast path is taken
    exact = load_map_exact(file, data)
    assert map_from_document(document, file) == exact
    assert load_map_bytes(file, data) == exact


@pytest.mark.parametrize("path", INVALID, ids=lambda p: p.name)
def test_broken_maps_get_the_exact_passs_diagnostics(path: Path) -> None:
    data = path.read_bytes()
    with pytest.raises(MapError) as exact:
        load_map_exact(str(path), data)
    with pytest.raises(MapError) as loaded:
        load_map_bytes(str(path), data)
    assert loaded.value.diagnostics == exact.value.diagnostics


@pytest.mark.parametrize("path", [*INVALID, *VALID], ids=lambda p: p.name)
def test_both_schema_checks_hand_the_checks_the_same_document(path: Path) -> None:
    # What follows fast_document is one code path, so equal documents (or None from
    # both) mean equal Maps and equal diagnostics with and without jsonschema-rs.
    data = path.read_bytes()
    assert fast_document(data, accelerated=True) == fast_document(data, accelerated=False)


@pytest.mark.skipif(not accelerated_schema(), reason="jsonschema-rs is not installed here")
@pytest.mark.parametrize("path", EVERY_YAML, ids=lambda p: p.name)
def test_jsonschema_rs_and_jsonschema_agree_on_every_document(path: Path) -> None:
    values = _pyyaml_values(path.read_bytes())
    if isinstance(values, dict):
        assert schema_valid(values, accelerated=True) == schema_valid(values, accelerated=False)


def test_without_jsonschema_rs_validate_says_the_same(tmp_path: Path, grid_bytes: bytes) -> None:
    grid = tmp_path / "grid.yaml"
    grid.write_bytes(grid_bytes)
    broken = DATA / "maps" / "invalid" / "M201-unknown-crossroad.yaml"
    # A platform without its wheel: importing jsonschema_rs fails.
    blocked = "import sys; sys.modules['jsonschema_rs'] = None; "
    run = "from roomba_dsl.cli import main; raise SystemExit(main(sys.argv[1:]))"
    outputs = []
    for prefix in (blocked, "import sys; "):
        done = subprocess.run(
            [sys.executable, "-c", prefix + run, "validate", "--json", str(grid), str(broken)],
            capture_output=True,
            text=True,
            check=False,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
        )
        assert done.returncode == 1, done.stderr
        outputs.append(json.loads(done.stdout))
    assert outputs[0] == outputs[1]
    # The grid is valid (its stations may warn, W501); the broken map is M201.
    assert [d["code"] for d in outputs[0] if d["severity"] == "error"] == ["M201"]


# -- hypothesis: plain lines mixed with everything YAML 1.1 reads its own way ----------

_SCALARS = st.sampled_from(
    [
        "A", "B", "A.E", "B.W", "0", "1", "-2", "2.5", "-0.0", "1.", "1.0e-05", "1.0e+999",
        "1e3", "1.0e3", "012", "0o17", "0x1F", "1_000", "1:30", ".5", ".inf", ".nan", "~",
        "null", "yes", "No", "on", "OFF", "True", "y", "=", "<<", "'q'", '"q"', "'it''s'",
        "a b", "a, b", "a: b", "a#b", "a #b", "!!str 1", "!foo x", "&x 1", "*x", "|", ">",
        "[1, 2]", "{}", "{x: 1}", "{x: 1, y: 2}", "{x: 1,}", "{x:1}", "{x: {y: 1}}",
        "{x: 1, x: 2}", "2001-12-14", "it's", "café", "- a", "@a", "%a", "`a`",
    ]
)  # fmt: skip
_KEYS = st.sampled_from(["version", "x", "y", "a", "A", "b-1", "a.b", "yes", "1", "'k'", "? k"])
_TAILS = st.sampled_from(["", "", "", " ", "  # note", "#x", "\t"])


@st.composite
def _block(draw: st.DrawFn, indent: str, depth: int) -> list[str]:
    """A mapping (or sequence) at ``indent``: mostly the plain layout, sometimes not."""
    lines: list[str] = []
    if depth > 0 and draw(st.booleans()):
        flush = draw(st.sampled_from(["", "  "]))  # sequences may sit level with their key
        for _ in range(draw(st.integers(1, 3))):
            lines.append(f"{indent[: len(indent) - 2] if not flush else indent}- {draw(_SCALARS)}")
        return lines
    for key in draw(st.lists(_KEYS, min_size=1, max_size=4, unique=draw(st.booleans()))):
        if depth < 2 and draw(st.integers(0, 3)) == 0:
            lines.append(f"{indent}{key}:" + draw(_TAILS))
            lines.extend(draw(_block(indent + draw(st.sampled_from(["  ", "    "])), depth + 1)))
        else:
            lines.append(f"{indent}{key}: {draw(_SCALARS)}" + draw(_TAILS))
        if draw(st.integers(0, 9)) == 0:
            lines.append(draw(st.sampled_from(["", "# c", "  # c", "---", "...", " x", "\tx: 1"])))
    return lines


@settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_block("", 0))
def test_the_plain_reader_never_reads_what_pyyaml_reads_otherwise(lines: list[str]) -> None:
    text = "\n".join(lines) + "\n"
    plain = read_plain(text)
    if plain is not None:
        # Also when PyYAML refuses the text: then the reader must refuse it too.
        assert plain == _pyyaml_values(text.encode())


_PLAIN_VALUES = st.one_of(
    st.integers(-(10**20), 10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(min_size=0, max_size=8),
    st.booleans(),
    st.none(),
)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.dictionaries(
        st.text(min_size=1, max_size=6),
        st.one_of(
            _PLAIN_VALUES,
            st.dictionaries(st.text(min_size=1, max_size=4), _PLAIN_VALUES, max_size=4),
            st.lists(st.dictionaries(st.sampled_from(["x", "y"]), _PLAIN_VALUES), max_size=3),
        ),
        min_size=1,
        max_size=5,
    )
)
def test_whatever_the_dumper_writes_reads_the_same(document: dict[str, object]) -> None:
    text = dump_yaml(document)
    plain = read_plain(text)
    if plain is not None:
        assert plain == _pyyaml_values(text.encode())


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    x=st.one_of(st.floats(-2e6, 2e6), st.integers(-(10**7), 10**7), st.booleans(), st.text()),
    name=st.text(min_size=1, max_size=6),
    end=st.text(max_size=6),
    version=st.one_of(st.integers(0, 2), st.floats(0, 2), st.booleans()),
)
def test_jsonschema_rs_agrees_with_jsonschema(
    x: object, name: str, end: str, version: object
) -> None:
    if not accelerated_schema():
        pytest.skip("jsonschema-rs is not installed here")
    document = {
        "version": version,
        "crossroads": {name: {"x": x, "y": 0.0}, "B": {"x": 1.0, "y": 0.0}},
        "paths": {"a": {"from": f"{name}.E", "to": end}},
    }
    assert schema_valid(document, accelerated=True) == schema_valid(document, accelerated=False)

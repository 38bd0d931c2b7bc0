"""Start-up: a command imports only the libraries it needs, and leaves the process's
collector as it found it."""

from __future__ import annotations

import gc
import json
import os
import subprocess
import sys

import pytest

from roomba_dsl.cli import main
from roomba_dsl.cli.localize_cmd import SIMPLIFY_TOLERANCE_M
from roomba_dsl.localize import mapbuild
from roomba_dsl.map.fastpath import accelerated_schema
from tests.conftest import DATA, MAPS, ROOT

HEAVY = ("numpy", "networkx", "lark", "jsonschema", "matplotlib", "serial")


def _imported_by(*argv: str) -> set[str]:
    code = (
        "import sys, json\n"
        "from roomba_dsl.cli import main\n"
        "main(sys.argv[1:])\n"
        f"print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, *argv],
        capture_output=True,
        text=True,
        check=False,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    return set(json.loads(done.stdout.splitlines()[-1]))


def test_validate_imports_no_lark_or_networkx_and_numpy_only_for_a_valid_map() -> None:
    # numpy for the localisability check of a map that loaded; never the mission parser;
    # jsonschema only where jsonschema-rs is not installed, or for a schema's messages.
    schema_checker = set() if accelerated_schema() else {"jsonschema"}
    assert _imported_by("validate", str(MAPS / "warehouse.yaml")) <= {"numpy", *schema_checker}
    broken = DATA / "maps" / "invalid" / "M201-unknown-crossroad.yaml"
    assert _imported_by("validate", str(broken)) == schema_checker
    off_schema = DATA / "maps" / "invalid" / "M103-M104-types.yaml"
    assert _imported_by("validate", str(off_schema)) == {"jsonschema"}


@pytest.mark.parametrize(
    "argv",
    [
        ("schema", "map"),
        ("fmt", "--check", str(ROOT / "examples" / "missions" / "deliver.mission")),
    ],
    ids=["schema", "fmt"],
)
def test_commands_without_maps_import_no_numpy(argv: tuple[str, ...]) -> None:
    assert not _imported_by(*argv) & {"numpy", "networkx", "matplotlib", "serial"}


def test_compile_imports_neither_networkx_nor_jsonschema() -> None:
    mission = ROOT / "examples" / "missions" / "deliver.mission"
    unwanted = {"networkx", "matplotlib", "serial"} | (
        {"jsonschema"} if accelerated_schema() else set()
    )
    assert not _imported_by("compile", str(mission)) & unwanted


def test_main_restores_the_collectors_thresholds(capsys: pytest.CaptureFixture[str]) -> None:
    before = gc.get_threshold()
    assert main(["validate", str(MAPS / "paper.yaml")]) == 0
    assert gc.get_threshold() == before
    capsys.readouterr()


def test_map_builds_default_tolerance_is_the_builders() -> None:
    assert SIMPLIFY_TOLERANCE_M == mapbuild.SIMPLIFY_TOLERANCE_M

"""Scenario files for the virtual Roomba: seed, floor parameters, obstacles, faults.

Stage: input edge of the simulator. Input: a small YAML file (read through the map's
strict YAML reader, so the same safety rules and source spans apply) and the Map (to
place obstacles on directed paths); output: a frozen :class:`Scenario`, or a
:class:`~roomba_dsl.errors.ScenarioError` carrying every problem found in one pass, in
the order of the file.

The file is checked against ``scenario.schema.json`` (``roomba-dsl schema scenario``
prints it); the reader then checks what a schema cannot: that ``on`` names a directed
path of the map and ``at_m`` lies on it, and that a window ends after it starts. Codes:
S001 unknown key, S002 wrong type, S003 out of range, S004 unknown path or fault kind,
S005 missing key, S006 a number that is not finite, S007 a window that ends before it
starts.

An example (every key is optional)::

    seed: 7
    encoders: {left: 65500, right: 65500}   # start values, to test the 16-bit wrap
    passive_sleep_s: 300                     # Passive falls asleep after this idle; null: never
    floor: {tape_width_m: 0.05, signal_noise_sd: 40, floor_scale: 0.95}
    obstacles:
      - {x_m: 1.0, y_m: 0.0, radius_m: 0.1}
      - {on: a1, at_m: 1.5, radius_m: 0.1, from_s: 2, until_s: 10}
    faults:
      - {kind: sensor_zero, packets: [29], from_s: 2.0, until_s: 3.0}
      - {kind: drop_byte, at_s: 1.0}         # one byte of the next stream frame is lost
      - {kind: wheel_drop, from_s: 4, until_s: 5}
      - {kind: close_port, at_s: 6.0}        # the cable is pulled: the port closes
      - {kind: garbage, from_s: 3.0}         # noise instead of frames, 40 bytes a tick
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from enum import Enum
from typing import Any

from roomba_dsl.errors import Diagnostic, ScenarioError, UsageError, did_you_mean
from roomba_dsl.map.model import Map
from roomba_dsl.map.schema import Schema, SchemaCodes, in_file_order, schema_problems, where
from roomba_dsl.map.yamlio import KeyPath, Located, load_yaml, number_text
from roomba_dsl.sim.floor import FloorParams, Obstacle, point_along

MAX_SCENARIO_BYTES = 1_000_000
MAX_SEED = 2**63 - 1
"""Seeds are whole numbers from 0 to this (the schema's bound; numpy takes any)."""
SCENARIO_SCHEMA = Schema(
    "scenario",
    "roomba_dsl.sim",
    "scenario.schema.json",
    SchemaCodes("S005", "S001", "S002", "S003", "S004", "S006", "S003"),
    "times are simulated seconds and positions metres: write a number",
)
_EPS = 1e-9  # 30 ticks * 0.015 s is 0.44999999999999996 s, and that is 0.45 s


class FaultKind(Enum):
    """What can go wrong on purpose."""

    SENSOR_ZERO = "sensor_zero"
    """The listed packets read 0 (a dead sensor) during the window."""
    DROP_BYTE = "drop_byte"
    """The first stream frame sent at or after ``from_s`` loses one byte."""
    WHEEL_DROP = "wheel_drop"
    """The robot is lifted during the window: both wheel drops, cliffs read 0."""
    CLOSE_PORT = "close_port"
    """At ``from_s`` the device closes its port and stops (a pulled cable)."""
    GARBAGE = "garbage"
    """During the window the port carries random bytes instead of the robot's, 40 every
    15 ms (a wrong baud rate, another device, a broken cable); commands still arrive."""


@dataclass(frozen=True, slots=True)
class Fault:
    """One injected fault, active from ``from_s`` until ``until_s`` (simulated time)."""

    kind: FaultKind
    from_s: float
    until_s: float = math.inf
    packets: tuple[int, ...] = ()
    byte: int | None = None
    """For drop_byte: which byte of the frame is lost (None: the middle one)."""

    def started(self, time_s: float) -> bool:
        """True from ``from_s`` on (times on the 15 ms tick grid compare exactly)."""
        return self.from_s <= time_s + _EPS

    def active(self, time_s: float) -> bool:
        return self.from_s <= time_s + _EPS < self.until_s


@dataclass(frozen=True, slots=True)
class Scenario:
    """Everything about a virtual run that is not the map or the start."""

    seed: int = 0
    floor: FloorParams = field(default_factory=FloorParams)
    obstacles: tuple[Obstacle, ...] = ()
    faults: tuple[Fault, ...] = ()
    encoders: tuple[int, int] = (0, 0)
    passive_sleep_s: float | None = 300.0


DEFAULT_SCENARIO = Scenario()
"""No obstacles, no faults, seed 0."""


def load_scenario(file: str, the_map: Map) -> Scenario:
    """Read and check the scenario in ``file``; obstacles ``on`` a path are placed on ``the_map``.

    Raises:
        UsageError: the file cannot be read.
        ScenarioError: the file is wrong; carries every diagnostic found.
    """
    try:
        with open(file, "rb") as handle:
            data = handle.read(MAX_SCENARIO_BYTES + 1)
    except FileNotFoundError as exc:
        raise UsageError(f"{file}: no such scenario file") from exc
    except OSError as exc:
        raise UsageError(f"{file}: cannot read: {exc.strerror or exc}") from exc
    return scenario_from_bytes(file, data, the_map)


def scenario_for_run(file: str | None, the_map: Map, seed: int | None = None) -> Scenario:
    """The scenario of a virtual run: ``file``'s (the default without one), its seed
    replaced by ``seed`` if given (``--seed`` wins over the file's).

    Raises:
        UsageError, ScenarioError: as :func:`load_scenario`.
    """
    scenario = load_scenario(file, the_map) if file else DEFAULT_SCENARIO
    return scenario if seed is None else replace(scenario, seed=seed)


def scenario_from_bytes(file: str, data: bytes, the_map: Map) -> Scenario:
    """Like :func:`load_scenario` for bytes already read."""
    if not any(line.strip() and not line.lstrip().startswith(b"#") for line in data.splitlines()):
        return Scenario()  # an empty scenario: all defaults
    located, diagnostics = load_yaml(file, data, noun="scenario file")
    if located is None:
        raise ScenarioError(diagnostics)
    problems = schema_problems(located, SCENARIO_SCHEMA)
    reader = _Reader(located, the_map, {path for path, _ in problems})
    scenario = reader.scenario()
    found = [diagnostic for _, diagnostic in problems] + reader.diagnostics
    if found:
        raise ScenarioError(sorted(found, key=in_file_order))
    return scenario


class _Reader:
    """Builds a Scenario from schema-checked values, with the checks that need the map
    or two values at once. It reads only the parts the schema found no problem in."""

    def __init__(self, located: Located, the_map: Map, refused: set[KeyPath]) -> None:
        self.located = located
        self.the_map = the_map
        self.refused = refused
        self.diagnostics: list[Diagnostic] = []

    def error(self, code: str, message: str, path: KeyPath, hint: str | None = None) -> None:
        self.diagnostics.append(
            Diagnostic(code, where(path, message), self.located.span(path), hint)
        )

    def usable(self, path: KeyPath) -> bool:
        """True when the schema refused neither the value at ``path`` nor what holds it."""
        return not any(path[: len(refused)] == refused for refused in self.refused)

    def clean(self, path: KeyPath) -> bool:
        """True when, besides, the schema refused nothing inside the value at ``path``."""
        return self.usable(path) and not any(
            refused[: len(path)] == path for refused in self.refused
        )

    def get(self, table: dict[str, Any], path: KeyPath, default: Any) -> Any:
        """The value at ``path`` (a key of ``table``), or ``default`` if absent or refused."""
        return table[path[-1]] if path[-1] in table and self.usable(path) else default

    def scenario(self) -> Scenario:
        top = self.located.value
        if () in self.refused or not isinstance(top, dict):
            return Scenario()  # not a mapping: the schema said so
        encoders = self.get(top, ("encoders",), {})
        sleep = self.get(top, ("passive_sleep_s",), 300.0)
        return Scenario(
            seed=int(self.get(top, ("seed",), 0)),
            floor=self.floor(self.get(top, ("floor",), {})),
            obstacles=tuple(
                obstacle
                for i, item in enumerate(self.get(top, ("obstacles",), []))
                if self.clean(("obstacles", i))
                and (obstacle := self.obstacle(item, ("obstacles", i))) is not None
            ),
            faults=tuple(
                self.fault(item, ("faults", i))
                for i, item in enumerate(self.get(top, ("faults",), []))
                if self.clean(("faults", i))
            ),
            encoders=(
                int(self.get(encoders, ("encoders", "left"), 0)),
                int(self.get(encoders, ("encoders", "right"), 0)),
            ),
            passive_sleep_s=None if sleep is None else float(sleep),
        )

    def floor(self, table: dict[str, Any]) -> FloorParams:
        kinds = {f.name: f.type for f in fields(FloorParams)}  # annotations as text
        changes: dict[str, Any] = {}
        for key, value in table.items():
            if not self.usable(("floor", key)):
                continue
            if kinds[key] == "int":
                changes[key] = int(value)
            elif isinstance(value, list):
                changes[key] = tuple(float(v) for v in value)
            else:
                changes[key] = float(value)
        return replace(FloorParams(), **changes)

    def window(self, table: dict[str, Any], path: KeyPath, start_key: str) -> tuple[float, float]:
        """``from_s`` (or ``at_s``) and ``until_s``: when something starts and stops."""
        from_s = float(table.get(start_key, 0.0))
        until_s = float(table.get("until_s", math.inf))
        if until_s <= from_s:
            self.error(
                "S007",
                f"{until_s:g} is not after {start_key} {from_s:g}: it would end before it starts",
                (*path, "until_s"),
                "until_s is the simulated time it stops, after it starts",
            )
        return from_s, until_s

    def obstacle(self, table: dict[str, Any], path: KeyPath) -> Obstacle | None:
        radius = float(table.get("radius_m", 0.1))
        from_s, until_s = self.window(table, path, "from_s")
        if "on" not in table:
            return Obstacle(float(table["x_m"]), float(table["y_m"]), radius, from_s, until_s)
        name = table["on"]
        if name not in self.the_map.directed_paths:
            self.error(
                "S004",
                f"no directed path {name!r} in map {self.the_map.name!r}",
                (*path, "on"),
                did_you_mean(name, self.the_map.directed_paths),
            )
            return None
        line = self.the_map.directed_paths[name]
        at_m = float(table.get("at_m", line.length_m / 2))
        if at_m > line.length_m:
            self.error(
                "S003",
                f"must be at most {line.length_m:g}, the length of {name}, not {number_text(at_m)}",
                (*path, "at_m"),
            )
            return None
        pose = point_along(line.geometry, at_m)
        return Obstacle(pose.x_m, pose.y_m, radius, from_s, until_s)

    def fault(self, table: dict[str, Any], path: KeyPath) -> Fault:
        kind = FaultKind(table["kind"])
        from_s, until_s = self.window(table, path, "at_s" if "at_s" in table else "from_s")
        packets = (
            tuple(int(p) for p in table.get("packets", ())) if kind is FaultKind.SENSOR_ZERO else ()
        )
        byte = int(table["byte"]) if "byte" in table else None
        return Fault(kind, from_s, until_s, packets, byte)

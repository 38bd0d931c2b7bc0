"""The robot profile: every robot constant odometry, simulation, localization and control read.

Input: an optional YAML file; output: a frozen :class:`RobotProfile`. The Roomba 521
defaults ship inside the package (``roomba_dsl/data/roomba521.yaml``) and are the base
every user profile overrides key by key, so a profile file only names what differs
("my robot's wheel base is 233 mm"). Nothing downstream holds a robot constant of its
own: a second robot is a second profile file, not a code change.

A file is checked against ``profile.schema.json`` (each section's keys and ranges;
``roomba-dsl schema profile`` prints it) with located diagnostics, every problem at
once. Codes: P001 wrong type, P002 unsupported version, P003 a number that is not
finite, P004 out of range, P005 unknown section or key, P006 a key missing from the
packaged profile. A test keeps the schema's keys those of the dataclasses below.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any

from roomba_dsl.errors import Diagnostic, ProfileError, Span, UsageError
from roomba_dsl.fileio import read_input_bytes, write_text_atomic
from roomba_dsl.map.model import StripeLayout
from roomba_dsl.map.schema import Schema, SchemaCodes, check_schema
from roomba_dsl.map.yamlio import Located, load_yaml

DEFAULT_PROFILE = "roomba521.yaml"
"""The packaged profile (in ``roomba_dsl/data``) used when no file is given."""
MAX_PROFILE_BYTES = 1_000_000
PROFILE_SCHEMA = Schema(
    "profile",
    "roomba_dsl.localize",
    "profile.schema.json",
    SchemaCodes("P006", "P005", "P001", "P004", "P004", "P003", "P002"),
    "robot constants are numbers in the units their names end with",
)


@dataclass(frozen=True, slots=True)
class OdometryParams:
    """Wheel geometry and encoders."""

    wheel_base_mm: float
    wheel_diameter_mm: float
    counts_per_rev: float
    distance_per_count_mm: float
    sample_period_s: float

    @property
    def wheel_base_m(self) -> float:
        return self.wheel_base_mm / 1000.0

    @property
    def distance_per_count_m(self) -> float:
        return self.distance_per_count_mm / 1000.0


@dataclass(frozen=True, slots=True)
class ControllerParams:
    """The paper's line-following state machine (Sec. 2): thresholds, speeds, holdoff."""

    line_threshold: int
    sensor_fault_below: int
    follow_speed_mm_s: float
    correction_dv_mm_s: float
    turn_speed_mm_s: float
    max_speed_mm_s: float
    crossroad_holdoff_s: float
    crossroad_holdoff_m: float
    crossroad_approach_m: float
    turn_gate_deg: float
    corner_gate_deg: float
    turn_limit_deg: float
    line_lost_m: float
    search_deg: float
    obstacle_clear_s: float


@dataclass(frozen=True, slots=True)
class LocalizationParams:
    """Shape matching and the Bayes filter (see docs/localization.md for each one's reason)."""

    resample_points: int
    scale_min: float
    scale_max: float
    tau_m: float
    gate_m: float
    kidnap_p: float
    lost_entropy_fraction: float
    turn_spread_deg: float
    turn_floor: float


@dataclass(frozen=True, slots=True)
class LinkParams:
    """The serial link's patience with the robot (docs/robot.md, "What stops the robot")."""

    frame_timeout_s: float
    """No valid stream frame for this long (robot seconds): the robot is silent, or what
    comes is not its stream; the wheels stop and the run ends with a link error."""


@dataclass(frozen=True, slots=True)
class MarkParams:
    """Tape marks (docs/maps.md, "Tape marks"): how they are laid, and how well the
    controller reads them (the likelihood in :mod:`roomba_dsl.localize.marks`)."""

    stripe_m: float
    """Each stripe's length along the line."""
    gap_m: float
    """Bare floor between two stripes of a mark."""
    offset_m: float
    """From the crossroad's centre back to the nearest stripe."""
    across_m: float
    """Each stripe's length across the line: under both front sensors, short of the side ones."""
    max_stripes: int
    """The most stripes a mark may have (the controller's count is clipped to it)."""
    miss_p: float
    """A mark not seen at all: read as 0."""
    miscount_p: float
    """A mark read one stripe more or one fewer (half each)."""
    false_p: float
    """A 1 read where there is no mark."""

    @property
    def layout(self) -> StripeLayout:
        """The geometry the map loader checks marks against."""
        return StripeLayout(
            self.stripe_m, self.gap_m, self.offset_m, self.across_m, self.max_stripes
        )


@dataclass(frozen=True, slots=True)
class RobotProfile:
    """A robot's constants; build it with :func:`load_profile`."""

    name: str
    odometry: OdometryParams
    controller: ControllerParams
    localization: LocalizationParams
    link: LinkParams
    marks: MarkParams


_SECTIONS: dict[str, type[Any]] = {
    "odometry": OdometryParams,
    "controller": ControllerParams,
    "localization": LocalizationParams,
    "link": LinkParams,
    "marks": MarkParams,
}


def load_profile(path: str | None = None) -> RobotProfile:
    """The packaged Roomba 521 profile, overridden by the keys of ``path`` when given.

    Raises:
        UsageError: ``path`` cannot be read.
        ProfileError: the file is not valid YAML, names an unknown section or key, or
            gives a value of the wrong type or out of range (every problem at once, each
            with its line).
    """
    base = _read_located(DEFAULT_PROFILE, _packaged_bytes())
    values = _section_values(base)
    name = str(base.value.get("name", "roomba521"))
    if path is not None:
        data = read_input_bytes(path, "robot profile", limit=MAX_PROFILE_BYTES + 1)
        if len(data) > MAX_PROFILE_BYTES:
            raise UsageError(f"{path}: {len(data)} bytes is too large for a robot profile")
        user = _read_located(path, data)
        for section, overrides in _section_values(user).items():
            values[section].update(overrides)
        name = str(user.value.get("name", name))
    return _build(name, values)


@functools.cache
def packaged_profile() -> RobotProfile:
    """The packaged Roomba 521 profile, read once: the default of every simulator."""
    return load_profile()


def profile_from_values(name: str, sections: dict[str, dict[str, float]]) -> RobotProfile:
    """A profile from the packaged defaults with ``sections`` overriding them (tests, sweeps).

    Raises:
        ProfileError: a key is unknown or a value out of range.
    """
    base = _section_values(_read_located(DEFAULT_PROFILE, _packaged_bytes()))
    located = Located("<values>", {"version": 1, "name": name, **sections}, {}, {})
    for section, overrides in _section_values(located).items():
        base[section].update(overrides)
    return _build(name, base)


def profile_text(
    profile: RobotProfile,
    *,
    keep: Iterable[tuple[str, str]] = (),
    comments: Mapping[tuple[str, str], str] | None = None,
    header: Sequence[str] = (),
) -> str:
    """``profile`` as a profile file: the keys that differ from the packaged profile and
    those in ``keep`` (``(section, key)``), so the file names only what is this robot's
    own; :func:`load_profile` reads it back as ``profile`` (to 6 significant digits).

    Args:
        comments: a comment for some of the keys written, after the value.
        header: comment lines for the top of the file (without ``#``).
    """
    base, wanted, notes = packaged_profile(), set(keep), comments or {}
    lines = [f"# {line}".rstrip() for line in header]
    lines += ["version: 1", f"name: {json.dumps(profile.name)}"]
    for section in _SECTIONS:
        values, defaults = getattr(profile, section), getattr(base, section)
        rows = []
        for spec in dataclasses.fields(values):
            value = getattr(values, spec.name)
            if value == getattr(defaults, spec.name) and (section, spec.name) not in wanted:
                continue
            text = f"  {spec.name}: {_number(value)}"
            note = notes.get((section, spec.name))
            rows.append(f"{text:<34} # {note}" if note else text)
        if rows:
            lines += ["", f"{section}:", *rows]
    return "\n".join(lines) + "\n"


def write_profile(path: str, text: str) -> None:
    """Write profile ``text`` to ``path`` atomically.

    Raises:
        UsageError: the file cannot be written.
    """
    try:
        write_text_atomic(path, text)
    except OSError as exc:
        raise UsageError(f"{path}: cannot write the profile: {exc.strerror or exc}") from exc


def _number(value: float) -> str:
    """A number YAML reads back as the same number: integers as they are, floats to
    6 significant digits, never in exponent form (YAML 1.1 reads ``1e-05`` as text)."""
    if isinstance(value, int):
        return str(value)
    text = f"{value:.6g}"
    if "e" in text:
        text = f"{value:.12f}".rstrip("0")
    return text if "." in text else text + ".0"


def _packaged_bytes() -> bytes:
    return resources.files("roomba_dsl").joinpath("data", DEFAULT_PROFILE).read_bytes()


def _read_located(file: str, data: bytes) -> Located:
    located, diagnostics = load_yaml(file, data, noun="robot profile")
    if located is None:
        raise ProfileError(diagnostics)
    return located


def _section_values(located: Located) -> dict[str, dict[str, float]]:
    """The values per section of one file, checked against the schema (every problem
    raised at once)."""
    diagnostics = check_schema(located, PROFILE_SCHEMA)
    if diagnostics:
        raise ProfileError(diagnostics)
    return {name: dict(located.value.get(name, {})) for name in _SECTIONS}


def _build(name: str, values: dict[str, dict[str, float]]) -> RobotProfile:
    sections: dict[str, Any] = {}
    for section, kind in _SECTIONS.items():
        fields = dataclasses.fields(kind)
        missing = [f.name for f in fields if f.name not in values[section]]
        if missing:  # only a broken package can get here: the packaged file is complete
            raise ProfileError(
                [
                    Diagnostic(
                        "P006",
                        f"{section}: missing {', '.join(missing)}",
                        Span(DEFAULT_PROFILE, 1, 1),
                    )
                ]
            )
        sections[section] = kind(
            **{
                # f.type is the annotation's text (postponed annotations): "int" or "float"
                f.name: (int if f.type == "int" else float)(values[section][f.name])
                for f in fields
            }
        )
    # scale_min <= 1 <= scale_max by their ranges, so the pair needs no check of its own.
    return RobotProfile(name=name, **sections)

"""Map commands: `validate`, `schema KIND`, `map transitions`, `map plot`, `map generate`."""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING, Any

from roomba_dsl.cli.args import OUTPUT_FILE, SEED, GridSize
from roomba_dsl.cli.render import print_diagnostics
from roomba_dsl.errors import Diagnostic, MapError, Severity, UsageError
from roomba_dsl.fileio import read_input_bytes, write_text_atomic
from roomba_dsl.map.load import load_map, load_map_with_warnings
from roomba_dsl.map.model import Turn
from roomba_dsl.map.yamlio import MAX_BYTES, dump_yaml

if TYPE_CHECKING:  # numpy behind it: loaded only for --lookalikes
    from roomba_dsl.cli.lookalike_list import Listing

MAX_GRID_SIDE = 1000
"""The most rows, and columns, `map generate` makes."""


def register(top: Any, groups: dict[str, Any]) -> None:
    """Add the map commands."""
    p = top.add_parser(
        "validate",
        help="check map files and report every problem",
        description="Check map files (schema and semantics); report every problem with "
        "file:line:column. Exit 0 valid, 1 invalid, 2 unreadable.",
    )
    p.add_argument("maps", nargs="+", metavar="MAP", help="map YAML files")
    p.add_argument("--json", action="store_true", help="print the diagnostics as JSON")
    p.add_argument(
        "--strict",
        action="store_true",
        help="report places the robot may not confirm on arrival (W501) as errors",
    )
    p.add_argument(
        "--propose-marks",
        action="store_true",
        help="print the fewest tape marks that make every station (or, with --mission, "
        "every crossroad it must confirm) confirmable, as YAML to paste into the map",
    )
    p.add_argument(
        "--mission",
        metavar="MISSION",
        help="check the crossroads this mission must confirm instead of the stations",
    )
    p.add_argument(
        "--lookalikes",
        action="store_true",
        help="list the classes of directed paths no history of 5 segments tells apart, and "
        "warn (W503) where no history however long does",
    )
    p.add_argument("--profile", metavar="FILE", help="robot profile YAML (default Roomba 521)")
    p.set_defaults(handler=_validate)

    for kind, what in _SCHEMAS.items():
        p = groups["schema"].add_parser(kind, help=f"print the JSON Schema of {what}")
        p.set_defaults(handler=_schema, schema=kind)

    p = groups["map"].add_parser(
        "transitions", help="print the reverse-transition table (paper Table 2)"
    )
    p.add_argument("map", metavar="MAP")
    p.add_argument("--json", action="store_true", help="print {turn: {directed path: arrived on}}")
    p.set_defaults(handler=_transitions)

    p = groups["map"].add_parser("plot", help="draw the map to a PNG or SVG file")
    p.add_argument("map", metavar="MAP")
    p.add_argument(
        "--out", required=True, type=OUTPUT_FILE, metavar="FILE", help="FILE.png or FILE.svg"
    )
    p.set_defaults(handler=_plot)

    p = groups["map"].add_parser("generate", help="write a synthetic warehouse grid map")
    p.add_argument(
        "--grid",
        required=True,
        type=GridSize(MAX_GRID_SIDE),
        metavar="ROWSxCOLS",
        help=f"e.g. 10x10 (1x2 up to {MAX_GRID_SIDE}x{MAX_GRID_SIDE})",
    )
    p.add_argument(
        "--seed", type=SEED, default=0, metavar="N", help="seed for the spacings (default 0)"
    )
    p.add_argument(
        "--out", required=True, type=OUTPUT_FILE, metavar="FILE", help="the map YAML file to write"
    )
    p.set_defaults(handler=_generate)


def _validate(args: argparse.Namespace) -> int:
    every: list[Diagnostic] = []
    listings: list[dict[str, Any]] = []
    proposals: list[dict[str, str]] = []
    unreadable = False
    for file in args.maps:
        try:
            diags, proposal, listing = _validate_one(file, args)
        except UsageError as exc:
            unreadable = True
            diags, proposal, listing = [Diagnostic("M000", str(exc))], None, None
        every.extend(diags)
        if listing is not None:
            listings.append(listing.to_json())
        if proposal is not None:
            proposals.append({"file": file, "yaml": proposal})
        if not args.json:
            if diags:
                print_diagnostics(diags)
            if not any(d.severity is Severity.ERROR for d in diags):
                print(f"{file}: ok" + (f" ({len(diags)} warning(s))" if diags else ""))
            if proposal is not None:
                sys.stdout.write(proposal)
            if listing is not None:
                sys.stdout.write(listing.text())
    if args.json:
        found = [d.to_json() for d in every]
        # With --lookalikes or --propose-marks what they give rides along: an object,
        # not the plain list.
        shown: object = found
        if args.lookalikes or args.propose_marks:
            extra = {"lookalikes": listings} if args.lookalikes else {}
            extra |= {"proposed_marks": proposals} if args.propose_marks else {}
            shown = {"diagnostics": found, **extra}
        print(json.dumps(shown, indent=2))
    if unreadable:
        return 2
    errors = [d for d in every if d.severity is Severity.ERROR]
    if errors:
        if not args.json:
            files = len({d.span.file for d in errors if d.span})
            print(f"{len(errors)} problem(s) in {files} file(s)", file=sys.stderr)
        return 1
    return 0


def _validate_one(
    file: str, args: argparse.Namespace
) -> tuple[list[Diagnostic], str | None, Listing | None]:
    """The diagnostics of one map file: its problems, or, for a valid map, the places
    the robot may not confirm (W501); the proposed marks and the lookalike paths when
    asked for."""
    from roomba_dsl.localize.profile import load_profile

    profile = load_profile(args.profile)
    data = read_input_bytes(file, "map file", limit=MAX_BYTES + 1)
    try:
        the_map, warnings = load_map_with_warnings(file, data, profile.marks.layout)
    except MapError as exc:
        return list(exc.diagnostics), None, None
    # numpy, the filter and the mission compiler only once there is a map to check.
    from roomba_dsl.cli.lookalikes import (
        check_lookalikes,
        mission_needs,
        mission_span,
        station_needs,
        strictly,
    )

    needs, span = station_needs(the_map), None
    if args.mission:
        from roomba_dsl.mission.load import compile_mission_file

        plan = compile_mission_file(args.mission, file).plan
        needs, span = mission_needs(plan), mission_span(plan)
    lookalikes, proposal = check_lookalikes(
        file,
        data,
        the_map,
        profile,
        needs,
        strict=args.strict,
        anywhere_span=span,
        propose=args.propose_marks,
        mission=bool(args.mission),
    )
    diags = [*warnings, *lookalikes]
    listing = None
    if args.lookalikes:
        from roomba_dsl.cli.lookalike_list import lookalike_listing

        listing = lookalike_listing(file, data, the_map, profile)
        diags += strictly(listing.warnings) if args.strict else listing.warnings
    return diags, proposal, listing


_SCHEMAS = {
    "map": "map files",
    "scenario": "virtual-robot scenario files (sim-robot, run --sim)",
    "profile": "robot profiles (--profile)",
}


def _schema(args: argparse.Namespace) -> int:
    # Only the module that owns the asked-for kind: the simulator (numpy) is not loaded
    # to print a map's or a profile's schema.
    if args.schema == "scenario":
        from roomba_dsl.sim.scenario import SCENARIO_SCHEMA as schema
    elif args.schema == "profile":
        from roomba_dsl.localize.profile import PROFILE_SCHEMA as schema
    else:
        from roomba_dsl.map.schema import MAP_SCHEMA as schema
    sys.stdout.write(schema.text())
    return 0


def _transitions(args: argparse.Namespace) -> int:
    the_map = load_map(args.map)
    table = the_map.reverse_transitions()
    if args.json:
        print(json.dumps({turn.value: col for turn, col in table.items()}, indent=2))
        return 0
    names = sorted(the_map.directed_paths, key=lambda n: (the_map.directed_paths[n].direction, n))
    labels = {
        Turn.BACK: "S1 (back)",
        Turn.LEFT: "S2 (left)",
        Turn.STRAIGHT: "S3 (straight)",
        Turn.RIGHT: "S4 (right)",
    }
    width = max(3, *(len(n) for n in names)) + 1
    first = max(len(v) for v in labels.values()) + 1
    print(" " * first + "".join(n.rjust(width) for n in names))
    for turn in Turn:
        cells = "".join((table[turn][n] or "-").rjust(width) for n in names)
        print(labels[turn].ljust(first) + cells)
    return 0


def _plot(args: argparse.Namespace) -> int:
    from roomba_dsl.viz import require_plotting

    require_plotting("map plot", args.out)
    from roomba_dsl.viz.map_plot import plot_map

    the_map = load_map(args.map)
    plot_map(the_map, args.out)
    print(f"wrote {args.out}")
    return 0


def _generate(args: argparse.Namespace) -> int:
    rows, cols = args.grid
    _check_grid_size(rows, cols)
    from roomba_dsl.map.generate import generate_grid  # numpy: not for every command

    header = (
        "# yaml-language-server: $schema=map.schema.json\n"
        f"# Generated by `roomba-dsl map generate --grid {rows}x{cols} --seed {args.seed}`.\n"
    )
    text = dump_yaml(generate_grid(rows, cols, seed=args.seed), header=header)
    try:
        write_text_atomic(args.out, text)
    except OSError as exc:
        raise UsageError(f"{args.out}: cannot write: {exc.strerror or exc}") from exc
    print(f"wrote {args.out} ({rows * cols} crossroads)")
    return 0


def _check_grid_size(rows: int, cols: int) -> None:
    """Refuse, before building it, a grid whose file the map loader would refuse."""
    from roomba_dsl.map.generate import estimate_yaml_bytes, largest_side

    size = estimate_yaml_bytes(rows, cols)
    if size <= MAX_BYTES:
        return
    square = largest_side(MAX_BYTES)
    wide = largest_side(MAX_BYTES, rows)
    with_rows = f"; with {rows} rows, at most {wide} columns" if wide >= 1 else ""
    raise UsageError(
        f"--grid {rows}x{cols}: the map would be about {size / 2**20:.0f} MiB, and map files "
        f"are limited to {MAX_BYTES // (1024 * 1024)} MiB",
        hint=f"the largest square grid is {square}x{square}{with_rows}",
    )

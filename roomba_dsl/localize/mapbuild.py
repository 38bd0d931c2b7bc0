"""Map building (paper Sec. 3): a map's topology + recordings ▶ the map with recorded geometry.

Input: a map file (its crossroads, branches, reliability, stations are kept as they
are) and a folder with one recording per directed path, named after it (``a1.csv``,
``a2.csv``, ...; CSV ``t,x,y,phi`` as :mod:`roomba_dsl.map.recording` reads it). Both
directions of every path must be recorded, as the paper does (its Fig. 5).

Each recording is in the odometry frame of the drive that made it; it is moved
rigidly to start at its departure crossroad and rotated about that point to fit the
map's present geometry of the directed path best (least squares over 50 arc-length
samples, a proper rotation, no scale: the measured length stays). The whole path sets
the orientation, not its first few centimetres: the robot leaves a crossroad a few
degrees off the line and steers back, so a heading taken over the first 0.2 m (the
loader's rule for ``recordings:`` geometry) can be 3 degrees off, 0.2 m at the end of a
4 m path. The result is optionally bent
so that its end lands on the arrival crossroad (``close_ends``, the default: the
misclosure is spread along the path in proportion to arc length; the map format allows
a directed path's end 0.3 m from its crossroad, and a segment's drift is often more),
and simplified to the points that
matter (Douglas-Peucker, 1 cm tolerance by default: a taped square keeps its corners,
a 15 ms recording of 1,500 rows becomes a few dozen points).

Output: the map document as Python values with ``geometry: {directed: {a1: [...],
a2: [...]}}`` per path, checked by the map loader before anything is written.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from roomba_dsl.errors import Diagnostic, MapError, RoombaDslError, Span, UsageError, closest
from roomba_dsl.fileio import read_input_bytes, write_text_atomic
from roomba_dsl.localize.shape import resample
from roomba_dsl.map.load import load_map_bytes, map_from_document
from roomba_dsl.map.model import Map
from roomba_dsl.map.recording import read_recording
from roomba_dsl.map.yamlio import MAX_BYTES, dump_yaml, load_yaml

FloatArray = npt.NDArray[np.float64]

SIMPLIFY_TOLERANCE_M = 0.01
"""Largest distance a dropped recorded point may lie from the simplified polyline."""
COORDINATE_DECIMALS = 4
"""Coordinates are written to 0.1 mm."""


@dataclass(frozen=True, slots=True)
class PathReport:
    """What became of one recording."""

    directed_path: str
    file: str
    rows: int
    points: int
    length_m: float
    reference_length_m: float
    """Length of the geometry the input map had for it (straight or given)."""
    end_error_m: float
    """How far the placed recording ends from its arrival crossroad (before closing)."""


@dataclass(frozen=True, slots=True)
class BuildResult:
    """The new map document and a report per directed path."""

    document: dict[str, Any]
    paths: tuple[PathReport, ...]


def simplify(xy: FloatArray, tolerance_m: float) -> FloatArray:
    """Douglas-Peucker: the fewest points of ``xy`` within ``tolerance_m`` of it (ends kept)."""
    n = xy.shape[0]
    if n <= 2:
        return xy
    keep = np.zeros(n, dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, n - 1)]
    while stack:
        first, last = stack.pop()
        if last - first < 2:
            continue
        a, b = xy[first], xy[last]
        inner = xy[first + 1 : last]
        chord = b - a
        length = math.hypot(chord[0], chord[1])
        if length < 1e-12:
            distance = np.hypot(inner[:, 0] - a[0], inner[:, 1] - a[1])
        else:
            distance = (
                np.abs(chord[0] * (inner[:, 1] - a[1]) - chord[1] * (inner[:, 0] - a[0])) / length
            )
        worst = int(np.argmax(distance))
        if distance[worst] > tolerance_m:
            split = first + 1 + worst
            keep[split] = True
            stack.extend(((first, split), (split, last)))
    return xy[keep]


def place_on(xy: npt.ArrayLike, reference: npt.ArrayLike, points: int = 50) -> FloatArray:
    """Move a recorded polyline to start where ``reference`` starts, rotated about that
    point to fit ``reference`` best (least squares over ``points`` arc-length samples).
    """
    recorded = np.asarray(xy, dtype=float)
    ref = np.asarray(reference, dtype=float)
    z = resample(recorded, points) - recorded[0]
    r = resample(ref, points) - ref[0]
    # 2-D closed form of the best proper rotation taking z onto r.
    angle = math.atan2(float(np.sum(z[:, 0] * r[:, 1] - z[:, 1] * r[:, 0])), float(np.sum(z * r)))
    c, s = math.cos(angle), math.sin(angle)
    moved: FloatArray = (recorded - recorded[0]) @ np.array([[c, s], [-s, c]]) + ref[0]
    return moved


def close_end(xy: FloatArray, target: tuple[float, float]) -> FloatArray:
    """Spread the misclosure ``target - xy[-1]`` along the polyline by arc length."""
    steps = np.hypot(*np.diff(xy, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(steps)])
    share = arc / arc[-1] if arc[-1] > 0 else np.linspace(0.0, 1.0, xy.shape[0])
    out: FloatArray = xy + share[:, None] * (np.asarray(target) - xy[-1])
    return out


def build_map_document(
    source_file: str,
    recordings_dir: str,
    *,
    close_ends: bool = True,
    tolerance_m: float = SIMPLIFY_TOLERANCE_M,
) -> BuildResult:
    """The map in ``source_file`` with the geometry recorded in ``recordings_dir``.

    Raises:
        UsageError: the map or the folder cannot be read.
        MapError: the map is wrong; or recordings are missing, malformed, named after
            no directed path, or place a path's end too far from its crossroad (every
            problem at once, code M212, each naming its file and line).
    """
    data = read_input_bytes(source_file, "map file", limit=MAX_BYTES + 1)
    the_map = load_map_bytes(source_file, data)
    located, diagnostics = load_yaml(source_file, data)
    if located is None:  # pragma: no cover - load_map_bytes has already raised
        raise MapError(diagnostics)
    if not os.path.isdir(recordings_dir):
        raise UsageError(f"{recordings_dir}: no such folder of recordings")
    problems: list[Diagnostic] = _unknown_files(the_map, recordings_dir)
    lines: dict[str, FloatArray] = {}
    reports: list[PathReport] = []
    for name, dp in the_map.directed_paths.items():
        file = os.path.join(recordings_dir, f"{name}.csv")
        if not os.path.isfile(file):
            problems.append(
                Diagnostic(
                    "M212",
                    f"{file}: no recording of {name} ({dp.origin} -> {dp.destination})",
                    Span(file, 1, 1),
                    "record both directions of every path (the paper's Fig. 5)",
                )
            )
            continue
        try:
            samples = read_recording(file)
        except RoombaDslError as exc:
            problems.append(Diagnostic("M212", str(exc), None, "record it again"))
            continue
        placed = place_on(samples[:, 1:3], dp.geometry)
        arrival = the_map.crossroads[dp.destination].position
        end_error = math.dist(placed[-1], arrival)
        if close_ends:
            placed = close_end(placed, arrival)
        line = simplify(_dedupe(placed), tolerance_m)
        lines[name] = line
        reports.append(
            PathReport(
                directed_path=name,
                file=file,
                rows=int(samples.shape[0]),
                points=int(line.shape[0]),
                length_m=float(np.hypot(*np.diff(line, axis=0).T).sum()),
                reference_length_m=dp.length_m,
                end_error_m=end_error,
            )
        )
    if problems:
        raise MapError(problems)
    document = _with_geometry(located.value, the_map, lines)
    _check(document, source_file, close_ends)
    return BuildResult(document, tuple(reports))


def write_built_map(result: BuildResult, out_file: str, recordings_dir: str) -> None:
    """Write the built map as YAML, atomically.

    Raises:
        UsageError: the file cannot be written.
    """
    header = (
        "# yaml-language-server: $schema=map.schema.json\n"
        f"# Geometry recorded by odometry ({recordings_dir}); written by `roomba-dsl map build`.\n"
    )
    try:
        write_text_atomic(out_file, dump_yaml(result.document, header))
    except OSError as exc:
        raise UsageError(f"{out_file}: cannot write: {exc.strerror or exc}") from exc


def _unknown_files(the_map: Map, folder: str) -> list[Diagnostic]:
    out = []
    for entry in sorted(os.listdir(folder)):
        stem, ext = os.path.splitext(entry)
        if ext.lower() != ".csv" or stem in the_map.directed_paths:
            continue
        close = closest(stem, the_map.directed_paths)
        out.append(
            Diagnostic(
                "M212",
                f"{os.path.join(folder, entry)}: {stem!r} is not a directed path "
                f"of map {the_map.name!r}",
                None,
                f"did you mean {close}.csv?"
                if close is not None
                else "name recordings after directed paths: a1.csv, a2.csv",
            )
        )
    return out


def _dedupe(xy: FloatArray) -> FloatArray:
    if xy.shape[0] < 2:
        return xy
    moved = np.concatenate([[True], np.hypot(*np.diff(xy, axis=0).T) > 1e-9])
    out: FloatArray = xy[moved]
    return out if out.shape[0] >= 2 else xy[[0, -1]]


def _with_geometry(
    source: Mapping[str, Any], the_map: Map, lines: Mapping[str, FloatArray]
) -> dict[str, Any]:
    document = dict(source)
    paths: dict[str, Any] = {}
    for name, raw in source["paths"].items():
        entry = {k: v for k, v in raw.items() if k != "geometry"}
        entry["geometry"] = {
            "directed": {
                dname: [{"x": _round(float(x)), "y": _round(float(y))} for x, y in lines[dname]]
                for dname in (f"{name}1", f"{name}2")
            }
        }
        paths[name] = entry
    document["paths"] = paths
    return document


def _round(value: float) -> float:
    rounded = round(value, COORDINATE_DECIMALS)
    return 0.0 if rounded == 0 else rounded


def _check(document: Mapping[str, Any], file: str, close_ends: bool) -> None:
    try:
        map_from_document(document, file)
    except MapError as exc:
        hint = (
            None
            if close_ends
            else "the odometry drifted; without --raw-ends each recording is bent onto its "
            "end crossroad"
        )
        raise MapError(
            [
                Diagnostic(d.code, f"built map: {d.message}", None, d.hint if close_ends else hint)
                for d in exc.diagnostics
            ]
        ) from exc

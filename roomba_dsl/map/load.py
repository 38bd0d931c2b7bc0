"""Loading map files: bytes ▶ YAML values ▶ schema ▶ semantic checks ▶ :class:`Map`.

Every problem of a stage is collected in one pass and raised together as a
:class:`~roomba_dsl.errors.MapError` whose diagnostics point into the YAML. A stage
that fails stops the later ones (semantic checks need well-typed values).

Semantic codes:
    M201 unknown crossroad          M202 branch used twice
    M203 reverse-transition cell disagrees with the topology
    M204 reliability column does not sum to 1 (negatives are M104 from the schema)
    M206 geometry end far from its crossroad
    M207 geometry heading disagrees with its branch
    M208 crossroad unreachable from the others
    M209 duplicate or clashing names  M210 station on an unknown crossroad
    M211 geometry cannot be derived   M212 recording missing or malformed
    M213 reverse-transition table names an unknown directed path
    M214 two crossroads at one position
    M215 a tape mark of more stripes than the robot reads (the profile's marks.max_stripes)
    M216 a crossroad mark and a path-end mark on the same arrival
    M217 the marks at the two ends of a path overlap (the path is too short for both)
    M218 a mark needs more room than its path has (its stripes, and clear floor before them)

Warnings (the map loads; :func:`validate_map` reports them):
    W201 a tape mark on an arrival the line follower does not stop at without crossroad
         stubs (a dead end, a bend, a straight crossroad, a T-junction met along its bar)

A mark is checked against a :class:`~roomba_dsl.map.model.StripeLayout` (the profile's
``marks`` geometry; by default the packaged Roomba 521's).
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from roomba_dsl.errors import Diagnostic, MapError, RoombaDslError, Severity, Span, did_you_mean
from roomba_dsl.fileio import read_input_bytes
from roomba_dsl.map.fastpath import fast_document
from roomba_dsl.map.model import (
    DEFAULT_STRIPES,
    PAPER_RELIABILITY,
    Action,
    Branch,
    BranchEnd,
    Crossroad,
    Map,
    Path,
    Point,
    ReliabilityTable,
    StripeLayout,
    Turn,
    freeze_table,
)
from roomba_dsl.map.yamlio import MAX_BYTES, KeyPath, Located, load_yaml

if TYPE_CHECKING:  # numpy is imported where recordings are read: `validate` starts without it
    import numpy as np

END_TOLERANCE_M = 0.3
"""How far a geometry end may lie from its crossroad (tape, placement)."""
RECORDED_END_TOLERANCE = 0.15
"""Recorded paths drift: their end may be off by this fraction of their length too."""
HEADING_TOLERANCE_DEG = 30.0
"""How far the first/last heading of a geometry may turn from its branch."""
HEADING_PROBE_M = 0.2
"""Headings are measured over this much of the polyline at each end."""
SUM_TOLERANCE = 1e-6


def load_map(file: str, stripes: StripeLayout = DEFAULT_STRIPES) -> Map:
    """Read, check and build the map in ``file`` (its marks against ``stripes``).

    Raises:
        UsageError: the file cannot be read.
        MapError: the map is wrong; carries every diagnostic found.
    """
    data = read_input_bytes(file, "map file", limit=MAX_BYTES + 1)
    return load_map_bytes(file, data, stripes)


def load_map_bytes(file: str, data: bytes, stripes: StripeLayout = DEFAULT_STRIPES) -> Map:
    """Like :func:`load_map` for bytes already read (``file`` names them in diagnostics)."""
    return load_map_with_warnings(file, data, stripes)[0]


def load_map_with_warnings(
    file: str, data: bytes, stripes: StripeLayout
) -> tuple[Map, tuple[Diagnostic, ...]]:
    """The map and its warnings. The fast path reads a plainly laid out, schema-valid
    file without YAML nodes; any problem it or the checks meet (a warning too) is found
    again, with spans, by the exact pass."""
    document = fast_document(data)
    if document is not None:
        checker = _Checker(Located(file, document, {}, {}), stripes)
        try:
            built = checker.build()
        except MapError:
            pass
        else:
            if not checker.warnings:
                return built, ()
    return _exact(file, data, stripes)


def load_map_exact(file: str, data: bytes, stripes: StripeLayout = DEFAULT_STRIPES) -> Map:
    """The exact located pass alone: what the fast path falls back to (same Map, and
    the diagnostics, with spans). For tests and benchmarks."""
    return _exact(file, data, stripes)[0]


def _exact(file: str, data: bytes, stripes: StripeLayout) -> tuple[Map, tuple[Diagnostic, ...]]:
    from roomba_dsl.map.schema import check_schema  # jsonschema: the fast path needs none

    located, diagnostics = load_yaml(file, data)
    if located is None:
        raise MapError(diagnostics)
    diagnostics = check_schema(located)
    if diagnostics:
        raise MapError(diagnostics)
    checker = _Checker(located, stripes)
    return checker.build(), tuple(checker.warnings)


def map_from_document(
    document: Mapping[str, Any], file: str = "<generated>", stripes: StripeLayout = DEFAULT_STRIPES
) -> Map:
    """Build a map from an in-memory document (generated maps); same checks, no spans."""
    from roomba_dsl.map.schema import check_schema

    located = Located(file, dict(document), {}, {})
    diagnostics = check_schema(located)
    if diagnostics:
        raise MapError(diagnostics)
    return _Checker(located, stripes).build()


def validate_map(file: str, stripes: StripeLayout = DEFAULT_STRIPES) -> list[Diagnostic]:
    """Every problem of the map file as diagnostics (empty when it is valid): its
    errors, or, where it loads, its warnings.

    Raises:
        UsageError: the file cannot be read at all.
    """
    data = read_input_bytes(file, "map file", limit=MAX_BYTES + 1)
    try:
        return list(load_map_with_warnings(file, data, stripes)[1])
    except MapError as exc:
        return list(exc.diagnostics)


class _Checker:
    """Semantic checks over schema-valid values; collects diagnostics as it goes."""

    def __init__(self, located: Located, stripes: StripeLayout) -> None:
        self.loc = located
        self.stripes = stripes
        self.doc: dict[str, Any] = located.value
        self.diags: list[Diagnostic] = []
        self.warnings: list[Diagnostic] = []
        """Found once the map is built (it answers what they ask); they do not stop it."""
        self.mark_spots: dict[str, KeyPath] = {}
        """Where each marked directed path's mark is written."""
        self.links: list[tuple[str, str]] = []
        """The two crossroads of each path whose ends name known crossroads, kept even
        when a branch is taken twice (M202): they still say what is joined."""

    def error(
        self, code: str, message: str, path: KeyPath, hint: str | None = None, *, key: bool = False
    ) -> None:
        self.diags.append(Diagnostic(code, message, self.loc.span(path, key=key), hint))

    def build(self) -> Map:
        crossroads = {
            name: Crossroad(name, float(c["x"]), float(c["y"]))
            for name, c in self.doc["crossroads"].items()
        }
        self._same_place(crossroads)
        paths = self._paths(crossroads)
        self._names(crossroads, paths)
        stations = self._stations(crossroads)
        reliability = (
            self._reliability(self.doc.get("reliability"), ("reliability",)) or PAPER_RELIABILITY
        )
        overrides = self._overrides(reliability)
        geometry = self._geometry(crossroads, paths)
        marks = self._marks(paths, geometry)
        self._reachable(crossroads)
        if self.diags:
            raise MapError(self.diags)
        try:
            built = Map.build(
                name=str(
                    self.doc.get("name", os.path.splitext(os.path.basename(self.loc.file))[0])
                ),
                crossroads=crossroads,
                paths=paths,
                geometry=geometry,
                reliability=reliability,
                reliability_overrides=overrides,
                stations=stations,
                arrival_marks=marks,
            )
        except ValueError as exc:  # guarded by the checks above; kept as a clear error
            raise MapError([Diagnostic("M202", str(exc), Span(self.loc.file, 1, 1))]) from exc
        self._reverse_transitions(built)
        if self.diags:
            raise MapError(self.diags)
        self._unseen_marks(built)
        return built

    # -- topology ----------------------------------------------------------------

    def _same_place(self, crossroads: Mapping[str, Crossroad]) -> None:
        first: dict[Point, str] = {}
        for name, crossroad in crossroads.items():
            other = first.setdefault(crossroad.position, name)
            if other != name:
                self.error(
                    "M214",
                    f"crossroad {name!r} is at the position of crossroad {other!r} "
                    f"({crossroad.x_m:g}, {crossroad.y_m:g})",
                    ("crossroads", name),
                    "each crossroad is a place of its own on the floor: move one, or make "
                    "them one crossroad",
                    key=True,
                )

    def _paths(self, crossroads: Mapping[str, Crossroad]) -> dict[str, Path]:
        used: dict[tuple[str, str], str] = {}
        paths: dict[str, Path] = {}
        for name, raw in self.doc["paths"].items():
            ends: list[BranchEnd] = []
            joined: list[str] = []  # the known crossroads of its ends
            for side in ("from", "to"):
                crossroad, _, branch = str(raw[side]).rpartition(".")
                if crossroad not in crossroads:
                    where: KeyPath = ("paths", name, side)
                    self.error(
                        "M201",
                        f"path {name!r}: unknown crossroad {crossroad!r} in {side}: {raw[side]}",
                        where,
                        did_you_mean(crossroad, crossroads)
                        or f"crossroads are: {', '.join(sorted(crossroads)[:20])}",
                    )
                    continue
                # The crossroad's own name object, not the copy `rpartition` made: one
                # string a crossroad rather than one a branch end (160,000 on 200x200).
                crossroad = crossroads[crossroad].name
                joined.append(crossroad)
                key = (crossroad, branch)
                if key in used:
                    self.error(
                        "M202",
                        f"path {name!r}: branch {branch} of crossroad {crossroad} is already used "
                        f"by path {used[key]!r}",
                        ("paths", name, side),
                        "each branch of a crossroad holds one path end; pick a free branch",
                    )
                    continue
                used[key] = name
                ends.append(BranchEnd(crossroad, _BRANCH_BY_NAME[branch]))
            if len(ends) == 2:
                paths[name] = Path(name, ends[0], ends[1])
            if len(joined) == 2:
                self.links.append((joined[0], joined[1]))
        return paths

    def _names(self, crossroads: Mapping[str, Crossroad], paths: Mapping[str, Path]) -> None:
        stations = self.doc.get("stations", {})
        directed = [f"{name}{direction}" for name in paths for direction in (1, 2)]
        every = {*crossroads, *self.doc["paths"], *directed, *stations}
        if len(every) == len(crossroads) + len(self.doc["paths"]) + len(directed) + len(stations):
            return  # no two alike (the usual case): no table of owners to build
        owners: dict[str, tuple[str, KeyPath]] = {}
        for name in crossroads:
            owners[name] = ("crossroad", ("crossroads", name))
        for name in self.doc["paths"]:
            # In document order, so a clash points at the later of the two names.
            where: KeyPath = ("paths", name)  # one tuple for the path and its directions
            self._claim(owners, name, "path", where)
            if name in paths:
                for direction in (1, 2):
                    self._claim(owners, f"{name}{direction}", _DIRECTED, where)
        for name in self.doc.get("stations", {}):
            self._claim(owners, name, "station", ("stations", name))

    def _claim(
        self, owners: dict[str, tuple[str, KeyPath]], name: str, kind: str, where: KeyPath
    ) -> None:
        if name in owners:
            other_kind, other_where = owners[name]
            kind, other_kind = _kind_text(kind, where), _kind_text(other_kind, other_where)
            line = self.loc.span(other_where, key=True).line
            self.error(
                "M209",
                f"the name {name!r} of a {kind} is already that of a {other_kind} (line {line})",
                where,
                "missions refer to crossroads, paths, directed paths and stations by name; "
                "names must be unique",
                key=True,
            )
        else:
            owners[name] = (kind, where)

    def _stations(self, crossroads: Mapping[str, Crossroad]) -> dict[str, str]:
        stations: dict[str, str] = {}
        for name, crossroad in self.doc.get("stations", {}).items():
            if crossroad not in crossroads:
                self.error(
                    "M210",
                    f"station {name!r} is on unknown crossroad {crossroad!r}",
                    ("stations", name),
                    did_you_mean(crossroad, crossroads),
                )
            else:
                stations[name] = crossroad
        return stations

    # -- reliability -------------------------------------------------------------

    def _reliability(
        self, raw: Mapping[str, Any] | None, where: KeyPath
    ) -> ReliabilityTable | None:
        if raw is None:
            return None
        table: dict[Action, dict[Turn, float]] = {}
        for action_word, column in raw.items():
            total = sum(float(v) for v in column.values())
            if abs(total - 1.0) > SUM_TOLERANCE:
                self.error(
                    "M204",
                    f"{'.'.join(map(str, where))}.{action_word}: "
                    f"probabilities sum to {total:.6g}, not 1",
                    (*where, action_word),
                    "p(back) + p(left) + p(straight) + p(right) must be 1 for each action",
                )
            table[Action.from_word(action_word)] = {Turn(t): float(p) for t, p in column.items()}
        return freeze_table(table)

    def _overrides(self, base: ReliabilityTable) -> dict[str, ReliabilityTable]:
        overrides: dict[str, ReliabilityTable] = {}
        for name, raw in self.doc["crossroads"].items():
            if "reliability" not in raw:
                continue
            partial = self._reliability(raw["reliability"], ("crossroads", name, "reliability"))
            if partial is not None:
                overrides[name] = freeze_table({**base, **partial})
        return overrides

    # -- geometry ----------------------------------------------------------------

    def _geometry(
        self, crossroads: Mapping[str, Crossroad], paths: Mapping[str, Path]
    ) -> dict[str, tuple[Point, ...]]:
        geometry: dict[str, tuple[Point, ...]] = {}
        # One point tuple a crossroad, shared by the derived lines that end there.
        positions = {name: crossroad.position for name, crossroad in crossroads.items()}
        for name, path in paths.items():
            raw = self.doc["paths"][name].get("geometry")
            where: KeyPath = ("paths", name, "geometry") if raw else ("paths", name)
            lines: dict[int, tuple[Point, ...]] = {}
            recorded = False
            if raw is None:
                derived = _derive(positions, path)
                if derived is None and _same_position(crossroads, path):
                    continue  # M214 says why, at the crossroad
                if derived is None:
                    self.error(
                        "M211",
                        f"path {name!r}: its geometry cannot be derived"
                        + (
                            " (a loop)"
                            if path.is_loop
                            else ": the two branches do not point at each other"
                        ),
                        ("paths", name),
                        "give `geometry: {points: [...]}` from the `from` to the `to` crossroad",
                        key=True,
                    )
                    continue
                lines[1] = derived
            elif "points" in raw:
                lines[1] = tuple((float(p["x"]), float(p["y"])) for p in raw["points"])
            elif "directed" in raw:
                lines.update(self._directed(name, raw["directed"], where))
            else:
                recorded = True
                lines.update(self._recordings(name, path, crossroads, raw["recordings"], where))
            if not lines:
                continue
            if 1 not in lines:
                lines[1] = lines[2][::-1]
            if 2 not in lines:
                lines[2] = lines[1][::-1]
            shared = raw is None or "points" in raw  # direction 2 is direction 1 reversed
            for direction, dep, arr in ((1, path.start, path.end), (2, path.end, path.start)):
                dname = f"{name}{direction}"
                line = _dedupe(lines[direction])
                if len(line) < 2:
                    self.error("M211", f"{dname}: geometry has no length", where)
                    continue
                geometry[dname] = line
                if shared and direction == 2:
                    continue
                self._check_line(
                    dname,
                    line,
                    crossroads[dep.crossroad],
                    dep.branch,
                    crossroads[arr.crossroad],
                    arr.branch,
                    where,
                    recorded,
                )
        return geometry

    def _directed(
        self, name: str, raw: Mapping[str, Any], where: KeyPath
    ) -> dict[int, tuple[Point, ...]]:
        out: dict[int, tuple[Point, ...]] = {}
        for dname, points in raw.items():
            direction = _direction(name, dname)
            if direction is None:
                self.error(
                    "M213",
                    f"path {name!r}: {dname!r} is not one of its directed paths",
                    (*where, "directed", dname),
                    f"use {name}1 (from -> to) or {name}2 (to -> from)",
                    key=True,
                )
                continue
            out[direction] = tuple((float(p["x"]), float(p["y"])) for p in points)
        return out

    def _recordings(
        self,
        name: str,
        path: Path,
        crossroads: Mapping[str, Crossroad],
        raw: Mapping[str, str],
        where: KeyPath,
    ) -> dict[int, tuple[Point, ...]]:
        base = os.path.dirname(os.path.abspath(self.loc.file))
        out: dict[int, tuple[Point, ...]] = {}
        for dname, rel in raw.items():
            direction = _direction(name, dname)
            if direction is None:
                self.error(
                    "M213",
                    f"path {name!r}: {dname!r} is not one of its directed paths",
                    (*where, "recordings", dname),
                    f"use {name}1 (from -> to) or {name}2 (to -> from)",
                    key=True,
                )
                continue
            csv_file = rel if os.path.isabs(rel) else os.path.relpath(os.path.join(base, rel))
            from roomba_dsl.map.recording import read_recording  # numpy

            try:
                samples = read_recording(csv_file)
            except RoombaDslError as exc:
                self.error(
                    "M212",
                    f"recording of {dname}: {exc}",
                    (*where, "recordings", dname),
                    "record it again with `roomba-dsl record`",
                )
                continue
            dep, arr = (path.start, path.end) if direction == 1 else (path.end, path.start)
            out[direction] = place_recording(
                samples[:, 1:3], crossroads[dep.crossroad], dep.branch, crossroads[arr.crossroad]
            )
        return out

    def _check_line(
        self,
        dname: str,
        line: tuple[Point, ...],
        dep: Crossroad,
        dep_branch: Branch,
        arr: Crossroad,
        arr_branch: Branch,
        where: KeyPath,
        recorded: bool,
    ) -> None:
        end_tolerance_m = END_TOLERANCE_M + (
            RECORDED_END_TOLERANCE * _length_m(line) if recorded else 0
        )
        start = _heading(line, from_end=False)
        end = _heading(line, from_end=True)
        # The same tests as the reports below, without building them: this runs for
        # every directed path of a large map, and nearly always passes.
        if (
            math.dist(line[0], dep.position) <= END_TOLERANCE_M
            and math.dist(line[-1], arr.position) <= end_tolerance_m
            and math.degrees(_angle_off(start, dep_branch.heading_rad)) <= HEADING_TOLERANCE_DEG
            and math.degrees(_angle_off(end, arr_branch.heading_rad + math.pi))
            <= HEADING_TOLERANCE_DEG
        ):
            return
        for label, point, crossroad, tol in (
            ("starts", line[0], dep, END_TOLERANCE_M),
            ("ends", line[-1], arr, end_tolerance_m),
        ):
            off = math.dist(point, crossroad.position)
            if off > tol:
                self.error(
                    "M206",
                    f"{dname} {label} {off:.2f} m from crossroad {crossroad.name} "
                    f"(at {crossroad.x_m:g}, {crossroad.y_m:g}); at most {tol:.2f} m allowed",
                    where,
                    "a directed path's geometry runs from its departure to its arrival crossroad",
                )
        for label, got, want, branch, at in (
            ("leaves", start, dep_branch.heading_rad, dep_branch, dep.name),
            ("arrives", end, arr_branch.heading_rad + math.pi, arr_branch, arr.name),
        ):
            if math.degrees(_angle_off(got, want)) > HEADING_TOLERANCE_DEG:
                self.error(
                    "M207",
                    f"{dname} {label} {at} heading {math.degrees(got) % 360:.0f} deg, "
                    f"but its "
                    f"branch {branch.name} means {math.degrees(want) % 360:.0f} deg",
                    where,
                    "E is 0 deg (+x), N 90, W 180, S 270; check the branch or the points' order",
                )

    # -- tape marks --------------------------------------------------------------

    def _marks(
        self, paths: Mapping[str, Path], geometry: Mapping[str, tuple[Point, ...]]
    ) -> dict[str, int]:
        """Stripes per marked directed path, from crossroad marks and path-end marks."""
        by_crossroad: dict[str, int] = {}
        for name, raw in self.doc["crossroads"].items():
            spot: KeyPath = ("crossroads", name, "mark")
            if "mark" in raw and self._readable(f"crossroad {name!r}", int(raw["mark"]), spot):
                by_crossroad[name] = int(raw["mark"])
        marks: dict[str, int] = {}
        where: dict[str, KeyPath] = {}
        for name, path in paths.items():
            raw = self.doc["paths"][name].get("marks", {})
            # `to`: before the `to` end, seen driving x1; `from`: seen driving x2.
            for side, direction, end in (("to", 1, path.end), ("from", 2, path.start)):
                dname = f"{name}{direction}"
                here = by_crossroad.get(end.crossroad)
                if here is not None:
                    marks[dname] = here
                    where[dname] = ("crossroads", end.crossroad, "mark")
                if side not in raw:
                    continue
                at: KeyPath = ("paths", name, "marks", side)
                if here is not None:
                    self.error(
                        "M216",
                        f"path {name!r}: its `{side}` end at {end.crossroad} is marked twice: "
                        f"crossroad {end.crossroad} has a mark of its own ({here} stripes)",
                        at,
                        "a robot reads one mark before a crossroad: keep the crossroad's mark "
                        "or this one",
                    )
                elif self._readable(f"path {name!r}", int(raw[side]), at):
                    marks[dname] = int(raw[side])
                    where[dname] = at
        self._mark_room(paths, geometry, marks, where)
        self.mark_spots = where
        return marks

    def _unseen_marks(self, built: Map) -> None:
        """W201: a mark where the robot does not stop (on an untaped floor) is never read."""
        for dname, count in sorted(built.arrival_marks.items()):
            if built.arrival_seen(dname):
                continue
            end = built.directed_paths[dname].arrives
            shape = built.crossroad_shape(end.crossroad)
            where = shape.kind.value + (" met along its bar" if shape.stem else "")
            self.warnings.append(
                Diagnostic(
                    "W201",
                    f"{dname}: the line follower does not stop at {end.crossroad} ({where}) "
                    "unless the floor there is taped with crossroad stubs, so this mark of "
                    f"{count} stripe{'' if count == 1 else 's'} is read only on a taped floor",
                    self.loc.span(self.mark_spots[dname]),
                    f"tape the stubs at {end.crossroad} (docs/robot.md, crossroad marks), "
                    "or lay the mark before a crossroad the robot stops at",
                    Severity.WARNING,
                )
            )

    def _readable(self, owner: str, count: int, at: KeyPath) -> bool:
        most = self.stripes.max_stripes
        if count <= most:
            return True
        self.error(
            "M215",
            f"{owner}: a mark of {count} stripes, but the robot counts at most {most}",
            at,
            f"use 1 to {most} stripes (the robot profile's marks.max_stripes)",
        )
        return False

    def _mark_room(
        self,
        paths: Mapping[str, Path],
        geometry: Mapping[str, tuple[Point, ...]],
        marks: Mapping[str, int],
        where: Mapping[str, KeyPath],
    ) -> None:
        """Each mark fits on its path (M218), and the two ends' marks apart (M217)."""
        layout = self.stripes
        for name in paths:
            zones: list[float] = []
            for dname in (f"{name}1", f"{name}2"):
                if dname not in marks or dname not in geometry:
                    continue
                length = _length_m(geometry[dname])
                room = layout.room_m(marks[dname])
                if room > length:
                    self.error(
                        "M218",
                        f"{dname}: its mark of {marks[dname]} stripes needs a path of "
                        f"{room:.2f} m (the stripes and {2 * layout.offset_m:.2f} m clear "
                        f"before them), but it is {length:.2f} m long",
                        where[dname],
                        "use fewer stripes, or mark a longer path",
                    )
                else:
                    zones.append(layout.zone_m(marks[dname]))
            if len(zones) == 2:
                length = _length_m(geometry[f"{name}1"])
                # The gap keeps the two stripe groups apart for the controller's count.
                room = zones[0] + zones[1] + layout.offset_m
                if room > length:
                    self.error(
                        "M217",
                        f"path {name!r}: the marks at its two ends need {room:.2f} m "
                        f"(with {layout.offset_m:.2f} m between them), but it is "
                        f"{length:.2f} m long",
                        where[f"{name}1"],
                        "a robot would count the two marks as one: use fewer stripes, or "
                        "mark only one end",
                    )

    def _reachable(self, crossroads: Mapping[str, Crossroad]) -> None:
        if len(crossroads) < 2 or any(d.code == "M201" for d in self.diags):
            return  # a path with an unknown (misspelt?) crossroad would cascade into M208s
        neighbours: dict[str, set[str]] = {c: set() for c in crossroads}
        for start, end in self.links:
            neighbours[start].add(end)
            neighbours[end].add(start)
        components: list[set[str]] = []
        seen: set[str] = set()
        for root in crossroads:
            if root in seen:
                continue
            component = {root}
            stack = [root]
            while stack:
                for nxt in neighbours[stack.pop()]:
                    if nxt not in component:
                        component.add(nxt)
                        stack.append(nxt)
            seen |= component
            components.append(component)
        if len(components) == 1:
            return
        main = max(components, key=len)
        for component in components:
            if component is main:
                continue
            for name in sorted(component):
                self.error(
                    "M208",
                    f"crossroad {name!r} cannot be reached from crossroad {min(main)!r}",
                    ("crossroads", name),
                    "join it to the rest with a path, or remove it",
                    key=True,
                )

    # -- reverse transitions -----------------------------------------------------

    def _reverse_transitions(self, built: Map) -> None:
        declared = self.doc.get("reverse_transitions")
        if not declared:
            return
        derived = built.reverse_transitions()
        for turn_word, column in declared.items():
            turn = Turn(turn_word)
            for dname, arrived in column.items():
                where = ("reverse_transitions", turn_word, dname)
                if dname not in built.directed_paths:
                    self.error(
                        "M213",
                        f"reverse_transitions.{turn_word}: unknown directed path {dname!r}",
                        where,
                        did_you_mean(dname, built.directed_paths),
                        key=True,
                    )
                    continue
                want = derived[turn][dname]
                if arrived != want:
                    shown = "no path" if want is None else repr(want)
                    self.error(
                        "M203",
                        f"reverse_transitions.{turn_word}.{dname} is {arrived!r}, but the "
                        f"topology gives {shown}",
                        where,
                        f"to depart on {dname} after turning {turn_word}, the robot arrives on "
                        f"{shown}; fix the cell or the branches",
                    )


_BRANCH_BY_NAME = {branch.name: branch for branch in Branch}
"""``Branch[name]`` as a dictionary: Enum's look-up is a Python call, once per path end."""

_DIRECTED = "directed path"
"""The kind of a directed path's name in :meth:`_Checker._names`; its message names the
path (``directed path of 'a'``), formatted only for a clash: 160,000 on a 200x200 grid."""


def _kind_text(kind: str, where: KeyPath) -> str:
    return f"directed path of {where[1]!r}" if kind == _DIRECTED else kind


def _direction(path: str, directed: str) -> int | None:
    if directed == f"{path}1":
        return 1
    if directed == f"{path}2":
        return 2
    return None


def _angle_off(got: float, want: float) -> float:
    """How far heading ``got`` turns from ``want``, in radians (0 to pi)."""
    return abs((got - want + math.pi) % (2 * math.pi) - math.pi)


def _length_m(line: tuple[Point, ...]) -> float:
    return sum(math.dist(a, b) for a, b in itertools.pairwise(line))


def _same_position(crossroads: Mapping[str, Crossroad], path: Path) -> bool:
    start, end = crossroads[path.start.crossroad], crossroads[path.end.crossroad]
    return not path.is_loop and start.position == end.position


def _dedupe(line: tuple[Point, ...]) -> tuple[Point, ...]:
    """``line`` without repeated points (itself when it has none: no copy to keep)."""
    if len(line) == 2 and math.dist(line[0], line[1]) > 1e-9:
        return line  # most lines: two points apart
    out: list[Point] = []
    for point in line:
        if not out or math.dist(out[-1], point) > 1e-9:
            out.append(point)
    return line if len(out) == len(line) else tuple(out)


def _heading(line: tuple[Point, ...], *, from_end: bool, probe_m: float = HEADING_PROBE_M) -> float:
    """Heading (radians) over the first (or last) ``probe_m`` of a polyline."""
    if len(line) == 2:  # most lines: the probe runs to the far end, whatever its length
        (ax, ay), (bx, by) = line[::-1] if from_end else line
        heading = math.atan2(by - ay, bx - ax)
        return heading + math.pi if from_end else heading
    points = line[::-1] if from_end else line
    anchor = points[0]
    target = points[1]
    travelled = 0.0
    for a, b in itertools.pairwise(points):
        travelled += math.dist(a, b)
        target = b
        if travelled >= probe_m:
            break
    dx, dy = target[0] - anchor[0], target[1] - anchor[1]
    heading = math.atan2(dy, dx)
    return heading + math.pi if from_end else heading


def _derive(positions: Mapping[str, Point], path: Path) -> tuple[Point, ...] | None:
    """Straight line, or one right-angle corner, from the branches; None if neither fits.

    Plain floats, not numpy: this runs once per path of a 10,000-crossroad map. The
    ends are the crossroads' own point tuples from ``positions``.
    """
    if path.is_loop:
        return None
    start, end = positions[path.start.crossroad], positions[path.end.crossroad]
    (x0, y0), (x1, y1) = start, end
    ux, uy = path.start.branch.unit
    wx, wy = path.end.branch.unit
    dx, dy = x1 - x0, y1 - y0
    if ux * wx + uy * wy < -0.5:  # branches face each other: one straight line
        along = dx * ux + dy * uy
        across = abs(ux * dy - uy * dx)
        return (start, end) if along > 0 and across < 1e-6 else None
    # (x0, y0) + s*u == (x1, y1) + t*w with s, t > 0 (perpendicular branches)
    det = -ux * wy + uy * wx
    if abs(det) < 1e-9:
        return None
    s = (-dx * wy + dy * wx) / det
    t = (ux * dy - uy * dx) / det
    if s <= 0 or t <= 0:
        return None
    return (start, (x0 + s * ux, y0 + s * uy), end)


def place_recording(
    xy: np.ndarray, crossroad: Crossroad, branch: Branch, arrival: Crossroad | None = None
) -> tuple[Point, ...]:
    """Move a recorded polyline rigidly to start at ``crossroad``.

    Recordings are in the odometry frame of the drive that made them. The rotation puts
    the recording's chord (start to end) on the chord between the two crossroads when
    they are apart; the first 0.2 m wobble as the line follower re-acquires the tape,
    so a heading taken there would tilt the far end by decimetres. For a loop (or
    crossroads closer than 0.5 m) the chord says nothing, and the heading over the
    first 0.5 m is put on the branch's.
    """
    points = xy - xy[0]
    line = _dedupe(tuple((float(x), float(y)) for x, y in points))
    if len(line) < 2:
        angle = 0.0
    elif arrival is not None and math.dist(crossroad.position, arrival.position) > 0.5:
        want = math.atan2(arrival.y_m - crossroad.y_m, arrival.x_m - crossroad.x_m)
        got = math.atan2(line[-1][1], line[-1][0])
        angle = want - got
    else:
        angle = branch.heading_rad - _heading(line, from_end=False, probe_m=0.5)
    import numpy as np

    c, s = math.cos(angle), math.sin(angle)
    rotated = points @ np.array([[c, s], [-s, c]])
    placed = rotated + np.array(crossroad.position)
    return tuple((float(x), float(y)) for x, y in placed)

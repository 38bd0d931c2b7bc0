"""Checking missions against a map: AST ▶ :class:`CheckedMission` (stage 2 of 3).

Resolves every name (stations to their crossroads, paths to both directed paths,
action, cost and unit words), checks what does not depend on where the robot is
(``follow`` chains connect, counts and durations make sense, headers come once and
first), and unrolls ``repeat`` into the flat task list of the plan model. Problems are
collected, never raised one by one: the compiler reports them together with the
planner's (which need the robot's state) in one pass.

A statement with an error produces no task; the planner is told what is still known
of the robot's state there (``unknown_before``: at the goal of a broken ``go`` whose
goal is known, else nowhere), so one mistake does not cascade into more.

Codes (errors E2xx, warnings W4xx):
    E201 unknown crossroad or station     E202 unknown directed path
    E203 unknown name in `avoid`          E204 `follow` chain does not connect
    E205 unknown action                   E206 unknown cost
    E207 unknown unit                     E208 said twice (`start`, `map`, a clause ...)
    E209 header statement out of place    E210 repeat count not a whole number 1..100,000
    E211 wait not a duration in (0, 24 h] E212 goal or via point avoided
    E213 mission too long once unrolled   E214 repeats nested too deep
    E215 more than 1,000 via points in one `go`
    W403 statements after `stop` never run
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

from roomba_dsl.errors import Diagnostic, Severity, Span, did_you_mean
from roomba_dsl.map.model import Action, Map
from roomba_dsl.mission import ast
from roomba_dsl.mission.model import (
    DEFAULT_COST,
    AvoidSet,
    Cost,
    DriveTask,
    FollowTask,
    Goal,
    GoTask,
    LocalizeTask,
    StopTask,
    Task,
    WaitTask,
)

MAX_TASKS = 200_000
"""Tasks after unrolling every `repeat`; more is refused (E213)."""
MAX_DEPTH = 32
"""Nesting depth of `repeat` blocks (E214)."""
MAX_REPEAT = 100_000
"""The largest repeat count (E210); an empty block repeated a trillion times is a hang."""
MAX_WAIT_S = 24 * 3600.0
"""The longest `wait` (E211): a robot left standing longer is a typo, not a plan."""
MAX_VIA = 1_000
"""Via points of one `go` (E215); each step carries the via points still ahead."""
MAX_SUGGESTIONS = 50
"""Unknown names that get a "did you mean" (each search is over the whole map)."""
UNITS = {"s": 1.0, "ms": 0.001, "min": 60.0}
"""Units of `wait`, in seconds."""
_MOVES = (ast.Go, ast.Follow, ast.Drive, ast.Repeat)


@dataclass(frozen=True, slots=True)
class CheckedMission:
    """A mission resolved against a map; ``errors`` empty means it can be planned.

    ``unknown_before`` maps a task index to what is known of the robot before it,
    where a statement with an error produced no task: the crossroad it is at, or None.
    """

    tasks: tuple[Task, ...]
    start: str | None
    start_unknown: bool
    cost: Cost
    map_file: str | None
    errors: tuple[Diagnostic, ...] = ()
    warnings: tuple[Diagnostic, ...] = ()
    unknown_before: Mapping[int, str | None] = field(default_factory=dict)


def check_mission(mission: ast.Mission, the_map: Map) -> CheckedMission:
    """Resolve and check ``mission`` against ``the_map``; never raises for a bad mission."""
    return _Checker(the_map).check(mission)


class _Checker:
    def __init__(self, the_map: Map) -> None:
        self.map = the_map
        self.errors: list[Diagnostic] = []
        self.warnings: list[Diagnostic] = []
        self._suggestions = 0
        self.cost = DEFAULT_COST

    # -- reporting ---------------------------------------------------------------------

    def error(self, code: str, message: str, span: Span, hint: str | None = None) -> None:
        self.errors.append(Diagnostic(code, message, span, hint))

    def warn(self, code: str, message: str, span: Span, hint: str | None = None) -> None:
        self.warnings.append(Diagnostic(code, message, span, hint, Severity.WARNING))

    def did_you_mean(self, text: str, options: Iterable[str]) -> str | None:
        if self._suggestions >= MAX_SUGGESTIONS:
            return None
        self._suggestions += 1
        return did_you_mean(text, options)

    # -- names -------------------------------------------------------------------------

    def crossroad(self, word: ast.Word) -> str | None:
        found = self.map.resolve_crossroad(word.text)
        if found is not None:
            return found
        hint: str | None
        if word.text in self.map.paths or word.text in self.map.directed_paths:
            hint = f"{word.text!r} is a path; name a crossroad or station (via takes crossroads)"
        else:
            hint = self.did_you_mean(word.text, [*self.map.crossroads, *self.map.stations])
        self.error(
            "E201",
            f"no crossroad or station {word.text!r} on map {self.map.name!r}",
            word.span,
            hint,
        )
        return None

    def directed(self, word: ast.Word) -> str | None:
        if word.text in self.map.directed_paths:
            return word.text
        hint: str | None
        crossroad = self.map.resolve_crossroad(word.text)
        if word.text in self.map.paths:
            hint = f"say which way: {word.text}1 or {word.text}2"
        elif crossroad is not None:
            arriving = ", ".join(d.name for d in self.map.arriving(crossroad))
            hint = f"{word.text!r} is a crossroad; name a directed path (into it: {arriving})"
        else:
            hint = self.did_you_mean(word.text, self.map.directed_paths)
        self.error(
            "E202", f"no directed path {word.text!r} on map {self.map.name!r}", word.span, hint
        )
        return None

    def avoid(self, words: Sequence[ast.Word]) -> AvoidSet | None:
        paths: set[str] = set()
        crossroads: set[str] = set()
        ok = True
        for word in words:
            text = word.text
            if text in self.map.directed_paths:
                paths.add(text)
            elif text in self.map.paths:
                paths.update(f"{text}1 {text}2".split())
            elif (crossroad := self.map.resolve_crossroad(text)) is not None:
                crossroads.add(crossroad)
            else:
                options = [
                    *self.map.crossroads,
                    *self.map.stations,
                    *self.map.paths,
                    *self.map.directed_paths,
                ]
                self.error(
                    "E203",
                    f"nothing called {text!r} on map {self.map.name!r} to avoid",
                    word.span,
                    self.did_you_mean(text, options),
                )
                ok = False
        return AvoidSet(frozenset(paths), frozenset(crossroads)) if ok else None

    def cost_word(self, word: ast.Word) -> Cost | None:
        try:
            return Cost(word.text)
        except ValueError:
            self.error(
                "E206",
                f"unknown cost {word.text!r}",
                word.span,
                self.did_you_mean(word.text, [c.value for c in Cost])
                or "distance, reliability or turns",
            )
            return None

    # -- statements --------------------------------------------------------------------

    def check(self, mission: ast.Mission) -> CheckedMission:
        start: str | None = None
        start_unknown = False
        map_file: str | None = None
        seen: dict[type, Span] = {}
        moved = False
        start_ok = True
        for stmt in mission.statements:
            if isinstance(stmt, (ast.StartOn, ast.StartUnknown, ast.MapStmt, ast.Optimize)):
                kind = ast.StartOn if isinstance(stmt, ast.StartUnknown) else type(stmt)
                if kind in seen:
                    first = seen[kind]
                    self.error("E208", f"said twice: the first is on line {first.line}", stmt.span)
                    continue
                seen[kind] = stmt.span
                if moved and not isinstance(stmt, ast.MapStmt):
                    self.error(
                        "E209",
                        f"`{_keyword(stmt)}` must come before the robot moves",
                        stmt.span,
                        "move it to the top of the mission",
                    )
                    start_ok = start_ok and not isinstance(stmt, (ast.StartOn, ast.StartUnknown))
                    continue
                match stmt:
                    case ast.StartOn(path=word):
                        start = self.directed(word)
                        start_ok = start is not None
                    case ast.StartUnknown():
                        start_unknown = True
                    case ast.MapStmt(path=path):
                        map_file = path
                    case ast.Optimize(cost=word):
                        self.cost = self.cost_word(word) or self.cost
            elif isinstance(stmt, _MOVES):
                moved = True
        out = _Output()
        if start_unknown:
            out.tasks.append(LocalizeTask(seen[ast.StartOn]))
        if not start_ok:
            out.unknown_before[0] = None
        total = sum(_size(s) for s in mission.statements)
        if total > MAX_TASKS:
            biggest = max(
                (s for s in mission.statements if isinstance(s, ast.Repeat)),
                key=_size,
                default=mission.statements[0],
            )
            self.error(
                "E213",
                f"the mission unrolls to {_count(total)} tasks, more than {MAX_TASKS:,}",
                biggest.span,
                "fewer repeats, or split the mission",
            )
            self.block(mission.statements, _Output(unroll=False), top=True)  # check only
        else:
            self.block(mission.statements, out, top=True)
        return CheckedMission(
            tasks=tuple(out.tasks),
            start=start,
            start_unknown=start_unknown,
            cost=self.cost,
            map_file=map_file,
            errors=tuple(self.errors),
            warnings=tuple(self.warnings),
            unknown_before=dict(out.unknown_before),
        )

    def block(self, statements: Sequence[ast.Statement], out: _Output, *, top: bool) -> None:
        stopped: Span | None = None
        for stmt in statements:
            if stopped is not None:
                self.warn(
                    "W403",
                    f"never runs: the mission stops on line {stopped.line}",
                    stmt.span,
                    "delete it, or the `stop`",
                )
                return
            if not top and isinstance(
                stmt, (ast.StartOn, ast.StartUnknown, ast.MapStmt, ast.Optimize)
            ):
                self.error("E209", f"`{_keyword(stmt)}` cannot be inside a `repeat`", stmt.span)
                continue
            self.statement(stmt, out)
            if isinstance(stmt, ast.Stop):
                stopped = stmt.span

    def statement(self, stmt: ast.Statement, out: _Output) -> None:
        match stmt:
            case ast.Go():
                task = self.go(stmt)
                goal = self.map.resolve_crossroad(stmt.goal.text)
                out.add(task, at=goal)
            case ast.Follow():
                out.add(self.follow(stmt))
            case ast.Drive():
                out.add(self.drive(stmt))
            case ast.Wait():
                wait = self.wait(stmt)
                if wait is not None:
                    out.tasks.append(wait)
            case ast.Stop():
                out.tasks.append(StopTask(stmt.span))
            case ast.Repeat():
                self.repeat(stmt, out)
            case _:
                pass  # headers, handled in `check`

    def go(self, stmt: ast.Go) -> GoTask | None:
        origin = self.crossroad(stmt.origin) if stmt.origin is not None else None
        goal = self.crossroad(stmt.goal)
        via: tuple[str | None, ...] = ()
        avoid: AvoidSet | None = AvoidSet()
        cost: Cost | None = self.cost
        ok = goal is not None and (stmt.origin is None or origin is not None)
        seen: dict[type, Span] = {}
        for clause in stmt.clauses:
            if type(clause) in seen:
                self.error("E208", f"`{_keyword(clause)}` said twice in one `go`", clause.span)
                ok = False
                continue
            seen[type(clause)] = clause.span
            match clause:
                case ast.Via(names=names):
                    via = tuple(self.crossroad(n) for n in names)
                    if len(names) > MAX_VIA:
                        self.error(
                            "E215",
                            f"{len(names):,} via points, more than {MAX_VIA:,}",
                            clause.span,
                            "split the `go` into several, each with fewer via points",
                        )
                        ok = False
                case ast.Avoid(names=names):
                    avoid = self.avoid(names)
                case ast.OptimizeClause(cost=word):
                    cost = self.cost_word(word)
        if avoid is None or cost is None or None in via:
            ok = False
        if not ok or goal is None or avoid is None or cost is None:
            return None
        resolved_via = tuple(v for v in via if v is not None)
        for name, word in ((goal, stmt.goal), *zip(resolved_via, _via_words(stmt), strict=True)):
            if name in avoid.crossroads:
                self.error(
                    "E212",
                    f"{word.text!r} is a goal of this `go` and in its `avoid` list",
                    word.span,
                    f"take {word.text} out of the `avoid` list",
                )
                ok = False
        if not ok:
            return None
        return GoTask(origin, Goal(goal, resolved_via, avoid, cost), stmt.span)

    def follow(self, stmt: ast.Follow) -> FollowTask | None:
        paths = [self.directed(w) for w in stmt.paths]
        if None in paths:
            return None
        names = [p for p in paths if p is not None]
        ok = True
        for (a, b), word in zip(itertools.pairwise(names), stmt.paths[1:], strict=True):
            end = self.map.directed_path(a).destination
            start = self.map.directed_path(b).origin
            if end != start:
                leaving = ", ".join(d.name for d in self.map.departing(end))
                self.error(
                    "E204",
                    f"{a} ends at {end}, but {b} starts at {start}: the chain does not connect",
                    word.span,
                    f"directed paths leaving {end}: {leaving}",
                )
                ok = False
        return FollowTask(tuple(names), stmt.span) if ok else None

    def drive(self, stmt: ast.Drive) -> DriveTask | None:
        actions: list[Action] = []
        for word in stmt.actions:
            try:
                actions.append(Action.from_word(word.text))
            except KeyError:
                self.error(
                    "E205",
                    f"unknown action {word.text!r}",
                    word.span,
                    self.did_you_mean(word.text, [a.word for a in Action])
                    or "actions: forward, back, left, right",
                )
        if len(actions) != len(stmt.actions):
            return None
        return DriveTask(tuple(actions), stmt.span)

    def wait(self, stmt: ast.Wait) -> WaitTask | None:
        factor = UNITS.get(stmt.unit.text)
        if factor is None:
            self.error(
                "E207",
                f"unknown unit {stmt.unit.text!r}",
                stmt.unit.span,
                self.did_you_mean(stmt.unit.text, UNITS) or "units: s, ms, min",
            )
            return None
        seconds = stmt.amount.value * factor
        if not 0 < seconds <= MAX_WAIT_S:  # also false for inf
            self.error(
                "E211",
                f"a wait must be a positive duration of at most 24 h, not "
                f"{stmt.amount.text} {stmt.unit.text}",
                stmt.span,
                "for a longer pause, end the mission and start another" if seconds > 0 else None,
            )
            return None
        return WaitTask(seconds, stmt.span)

    def repeat(self, stmt: ast.Repeat, out: _Output) -> None:
        count = stmt.count.value
        if stmt.depth > MAX_DEPTH:
            self.error(
                "E214", f"repeats nested {stmt.depth} deep, more than {MAX_DEPTH}", stmt.span
            )
            return
        if not _valid_count(count):
            self.error(
                "E210",
                f"repeat count must be a whole number from 1 to {MAX_REPEAT:,}, "
                f"not {stmt.count.text}",
                stmt.count.span,
                "to skip a block, comment it out with `#`" if count == 0 else None,
            )
            self.block(stmt.body, _Output(unroll=False), top=False)  # still check the body
            out.unknown_before[len(out.tasks)] = None
            return
        body = _Output(unroll=out.unroll)
        self.block(stmt.body, body, top=False)
        if not out.unroll:
            return
        for _ in range(int(count)):
            base = len(out.tasks)
            out.tasks.extend(body.tasks)
            out.unknown_before.update({base + i: x for i, x in body.unknown_before.items()})


class _Output:
    """Tasks being collected, and where a broken statement left the state unknown."""

    def __init__(self, *, unroll: bool = True) -> None:
        self.tasks: list[Task] = []
        self.unknown_before: dict[int, str | None] = {}
        self.unroll = unroll

    def add(self, task: Task | None, at: str | None = None) -> None:
        """Add ``task``; None for a broken statement (after which the robot is ``at``)."""
        if task is None:
            self.unknown_before[len(self.tasks)] = at
        else:
            self.tasks.append(task)


def _size(stmt: ast.Statement) -> float:
    """Tasks ``stmt`` unrolls to (bottom-up through repeats; a float, as it can be huge).

    A repeat whose count is refused (E210) or nested too deep (E214) unrolls to
    nothing: it has its own error.
    """
    if isinstance(stmt, ast.Repeat):
        if stmt.depth > MAX_DEPTH or not _valid_count(stmt.count.value):
            return 0.0
        return stmt.count.value * sum(_size(s) for s in stmt.body)
    return 1.0 if isinstance(stmt, (ast.Go, ast.Follow, ast.Drive, ast.Wait, ast.Stop)) else 0.0


def _valid_count(count: float) -> bool:
    return 1 <= count <= MAX_REPEAT and count == int(count)


def _count(total: float) -> str:
    return f"{total:,.0f}" if total < 1e15 else f"about {total:.2g}"


def _keyword(node: object) -> str:
    return {
        ast.StartOn: "start",
        ast.StartUnknown: "start",
        ast.MapStmt: "map",
        ast.Optimize: "optimize",
        ast.Via: "via",
        ast.Avoid: "avoid",
        ast.OptimizeClause: "optimize",
    }.get(type(node), "statement")


def _via_words(stmt: ast.Go) -> tuple[ast.Word, ...]:
    for clause in stmt.clauses:
        if isinstance(clause, ast.Via):
            return clause.names
    return ()

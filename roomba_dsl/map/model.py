"""The map model: crossroads, branches, paths, directed paths, reliability, stations.

This is the one place that answers topology questions: which directed paths leave or
arrive at a crossroad, the relative turn from an arriving to a departing directed path,
the departing path for an arriving path and a turn, where a commanded action really
takes the robot (with its probabilities), and the reverse-transition table (paper
Table 2). Everything else asks the :class:`Map`; nobody recomputes turns.

Conventions:
- Lengths in metres, positions ``(x_m, y_m)`` in a right-handed floor frame.
- Branches are compass directions numbered counter-clockwise: E=0, N=1, W=2, S=3.
- A robot *arrives* at a crossroad through a branch (it comes in along that branch)
  and *departs* through a branch. The relative turn is
  ``(depart.index - arrive.index) mod 4``: 0 back, 1 right, 2 straight, 3 left.
- Path ``x`` joins branch end ``start`` to branch end ``end``; its directed path
  ``x1`` runs start -> end and ``x2`` end -> start.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import Enum
from types import MappingProxyType

Point = tuple[float, float]


class Branch(Enum):
    """A compass direction out of a crossroad; counter-clockwise order E, N, W, S."""

    E = 0
    """East, +x."""
    N = 1
    """North, +y."""
    W = 2
    """West, -x."""
    S = 3
    """South, -y."""

    @property
    def index(self) -> int:
        return self.value

    @property
    def heading_rad(self) -> float:
        """Heading of a robot leaving the crossroad through this branch."""
        return self.value * math.pi / 2

    @property
    def unit(self) -> Point:
        return ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))[self.value]


class Turn(Enum):
    """The relative exit the robot really takes at a crossroad."""

    BACK = "back"
    """Leave through the branch it came in by (a U-turn)."""
    LEFT = "left"
    """Leave through the branch counter-clockwise next to straight on."""
    STRAIGHT = "straight"
    """Leave through the opposite branch."""
    RIGHT = "right"
    """Leave through the branch clockwise next to straight on."""


# (depart.index - arrive.index) mod 4 -> turn
_TURN_BY_OFFSET = (Turn.BACK, Turn.RIGHT, Turn.STRAIGHT, Turn.LEFT)
_OFFSET_BY_TURN = {turn: offset for offset, turn in enumerate(_TURN_BY_OFFSET)}


class Action(Enum):
    """What the robot is commanded to do at a crossroad; values are the paper's codes."""

    FORWARD = 1
    """Go straight on (code 1)."""
    BACK = 2
    """Turn around and leave the way it came (code 2)."""
    LEFT = 3
    """Turn left (code 3)."""
    RIGHT = 4
    """Turn right (code 4)."""

    @property
    def code(self) -> int:
        return self.value

    @property
    def word(self) -> str:
        return self.name.lower()

    @property
    def intended_turn(self) -> Turn:
        return _INTENDED[self]

    @classmethod
    def for_turn(cls, turn: Turn) -> Action:
        return _ACTION_FOR_TURN[turn]

    @classmethod
    def from_word(cls, word: str) -> Action:
        return cls[word.upper()]


_INTENDED = {
    Action.FORWARD: Turn.STRAIGHT,
    Action.BACK: Turn.BACK,
    Action.LEFT: Turn.LEFT,
    Action.RIGHT: Turn.RIGHT,
}
_ACTION_FOR_TURN = {turn: action for action, turn in _INTENDED.items()}


@dataclass(frozen=True, slots=True)
class Crossroad:
    """A place where taped lines meet (or bend, or end)."""

    name: str
    x_m: float
    y_m: float

    @property
    def position(self) -> Point:
        return (self.x_m, self.y_m)


@dataclass(frozen=True, slots=True)
class BranchEnd:
    """One end of a path: a crossroad and the branch the path uses there."""

    crossroad: str
    branch: Branch

    def __str__(self) -> str:
        return f"{self.crossroad}.{self.branch.name}"


@dataclass(frozen=True, slots=True)
class Path:
    """An undirected taped line between two branch ends (possibly of one crossroad)."""

    name: str
    start: BranchEnd
    end: BranchEnd

    @property
    def is_loop(self) -> bool:
        return self.start.crossroad == self.end.crossroad


@dataclass(frozen=True, slots=True)
class DirectedPath:
    """A path driven in one direction: ``x1`` start -> end, ``x2`` end -> start.

    ``geometry`` is the reference polyline in metres from the departure crossroad to
    the arrival one (at least two points).
    """

    name: str
    path: str
    direction: int
    departs: BranchEnd
    arrives: BranchEnd
    geometry: tuple[Point, ...]

    @property
    def origin(self) -> str:
        return self.departs.crossroad

    @property
    def destination(self) -> str:
        return self.arrives.crossroad

    @property
    def length_m(self) -> float:
        return sum(math.dist(a, b) for a, b in zip(self.geometry, self.geometry[1:], strict=False))


# Reliability: p(turn | action), one column (a mapping turn -> p) per action.
ReliabilityTable = Mapping[Action, Mapping[Turn, float]]


def freeze_table(table: Mapping[Action, Mapping[Turn, float]]) -> ReliabilityTable:
    return MappingProxyType(
        {action: MappingProxyType(dict(column)) for action, column in table.items()}
    )


# The paper's Table 1 (shared/paper/tables.yaml); the default for maps that omit one.
PAPER_RELIABILITY: ReliabilityTable = freeze_table(
    {
        Action.FORWARD: {Turn.BACK: 0.05, Turn.LEFT: 0.10, Turn.STRAIGHT: 0.75, Turn.RIGHT: 0.10},
        Action.BACK: {Turn.BACK: 0.70, Turn.LEFT: 0.10, Turn.STRAIGHT: 0.10, Turn.RIGHT: 0.10},
        Action.LEFT: {Turn.BACK: 0.10, Turn.LEFT: 0.70, Turn.STRAIGHT: 0.15, Turn.RIGHT: 0.05},
        Action.RIGHT: {Turn.BACK: 0.10, Turn.LEFT: 0.05, Turn.STRAIGHT: 0.15, Turn.RIGHT: 0.70},
    }
)


@dataclass(frozen=True, slots=True)
class Exit:
    """One way the robot can really leave a crossroad after a commanded action."""

    turn: Turn
    depart_on: DirectedPath
    p: float
    spread: bool
    """True when ``p`` includes probability of turns that have no branch here."""


@dataclass(frozen=True)
class Map:
    """The whole map: one frozen model read by every stage.

    Build it with :func:`Map.build` (the loader does); lookups are precomputed.
    """

    name: str
    crossroads: Mapping[str, Crossroad]
    paths: Mapping[str, Path]
    directed_paths: Mapping[str, DirectedPath]
    reliability: ReliabilityTable
    reliability_overrides: Mapping[str, ReliabilityTable]
    stations: Mapping[str, str]
    _departing: Mapping[str, tuple[DirectedPath, ...]] = field(repr=False)
    _arriving: Mapping[str, tuple[DirectedPath, ...]] = field(repr=False)
    _by_branch: Mapping[tuple[str, Branch], DirectedPath] = field(repr=False)
    # Memo of exits(): simulators and filters ask the same questions millions of times.
    _exits_memo: dict[tuple[str, Action], tuple[Exit, ...]] = field(
        default_factory=dict, repr=False, compare=False
    )

    @classmethod
    def build(
        cls,
        *,
        name: str,
        crossroads: Mapping[str, Crossroad],
        paths: Mapping[str, Path],
        geometry: Mapping[str, tuple[Point, ...]],
        reliability: ReliabilityTable = PAPER_RELIABILITY,
        reliability_overrides: Mapping[str, ReliabilityTable] | None = None,
        stations: Mapping[str, str] | None = None,
    ) -> Map:
        """Assemble a map from checked parts.

        Args:
            geometry: reference polyline per directed path name (``a1``, ``a2``...).
        Raises:
            ValueError: a branch end is used twice or geometry is missing; the
                loader checks these first and reports them as diagnostics.
        """
        directed: dict[str, DirectedPath] = {}
        for path in paths.values():
            for direction, (dep, arr) in ((1, (path.start, path.end)), (2, (path.end, path.start))):
                dname = f"{path.name}{direction}"
                directed[dname] = DirectedPath(
                    dname, path.name, direction, dep, arr, tuple(geometry[dname])
                )
        by_branch: dict[tuple[str, Branch], DirectedPath] = {}
        departing: dict[str, list[DirectedPath]] = {c: [] for c in crossroads}
        arriving: dict[str, list[DirectedPath]] = {c: [] for c in crossroads}
        for dp in directed.values():
            key = (dp.departs.crossroad, dp.departs.branch)
            if key in by_branch:
                raise ValueError(f"branch {dp.departs} is used twice")
            by_branch[key] = dp
            departing[dp.origin].append(dp)
            arriving[dp.destination].append(dp)
        return cls(
            name=name,
            crossroads=MappingProxyType(dict(crossroads)),
            paths=MappingProxyType(dict(paths)),
            directed_paths=MappingProxyType(directed),
            reliability=reliability,
            reliability_overrides=MappingProxyType(dict(reliability_overrides or {})),
            stations=MappingProxyType(dict(stations or {})),
            _departing=MappingProxyType(
                {
                    c: tuple(sorted(v, key=lambda d: d.departs.branch.index))
                    for c, v in departing.items()
                }
            ),
            _arriving=MappingProxyType(
                {c: tuple(sorted(v, key=lambda d: d.name)) for c, v in arriving.items()}
            ),
            _by_branch=MappingProxyType(by_branch),
        )

    # -- lookups ---------------------------------------------------------------

    def directed_path(self, name: str) -> DirectedPath:
        """The directed path called ``name``; KeyError if there is none."""
        return self.directed_paths[name]

    def departing(self, crossroad: str) -> tuple[DirectedPath, ...]:
        """Directed paths that leave ``crossroad``, in branch order E, N, W, S."""
        return self._departing[crossroad]

    def arriving(self, crossroad: str) -> tuple[DirectedPath, ...]:
        """Directed paths that end at ``crossroad``, by name."""
        return self._arriving[crossroad]

    def branches(self, crossroad: str) -> tuple[Branch, ...]:
        """The branches of ``crossroad`` that have a path, E, N, W, S order."""
        return tuple(dp.departs.branch for dp in self._departing[crossroad])

    def departing_by_branch(self, crossroad: str, branch: Branch) -> DirectedPath | None:
        return self._by_branch.get((crossroad, branch))

    def resolve_crossroad(self, name: str) -> str | None:
        """A crossroad name, or a station's crossroad; None when neither."""
        if name in self.crossroads:
            return name
        return self.stations.get(name)

    # -- topology --------------------------------------------------------------

    def turn(self, arrive_on: str, depart_on: str) -> Turn | None:
        """The relative turn from arriving on ``arrive_on`` to departing on ``depart_on``.

        None when ``depart_on`` does not leave the crossroad ``arrive_on`` ends at.
        """
        arr = self.directed_paths[arrive_on]
        dep = self.directed_paths[depart_on]
        if dep.origin != arr.destination:
            return None
        offset = (dep.departs.branch.index - arr.arrives.branch.index) % 4
        return _TURN_BY_OFFSET[offset]

    def depart_for(self, arrive_on: str, turn: Turn) -> DirectedPath | None:
        """The directed path a ``turn`` leads onto after arriving on ``arrive_on``."""
        arr = self.directed_paths[arrive_on]
        branch = Branch((arr.arrives.branch.index + _OFFSET_BY_TURN[turn]) % 4)
        return self._by_branch.get((arr.destination, branch))

    def reliability_at(self, crossroad: str) -> ReliabilityTable:
        """p(turn | action) at ``crossroad``: its override where it has one."""
        return self.reliability_overrides.get(crossroad, self.reliability)

    def exits(self, arrive_on: str, action: Action) -> tuple[Exit, ...]:
        """Where ``action`` really takes a robot arriving on ``arrive_on``.

        A turn that has no branch at this crossroad (bends, T-junctions, dead ends)
        cannot happen; its probability is spread over the existing exits in
        proportion to theirs (uniformly if those are all zero). The result is in
        branch order and its probabilities sum to 1.
        """
        key = (arrive_on, action)
        memo = self._exits_memo.get(key)
        if memo is None:
            memo = self._exits_memo[key] = self._exits(arrive_on, action)
        return memo

    def _exits(self, arrive_on: str, action: Action) -> tuple[Exit, ...]:
        arrived = self.directed_paths[arrive_on]
        crossroad = arrived.destination
        column = self.reliability_at(crossroad)[action]
        options: list[tuple[Turn, DirectedPath]] = []
        for dep in self._departing[crossroad]:
            offset = (dep.departs.branch.index - arrived.arrives.branch.index) % 4
            options.append((_TURN_BY_OFFSET[offset], dep))
        present = sum(column[t] for t, _ in options)
        spread = len(options) < 4
        if present > 0:
            return tuple(Exit(t, d, column[t] / present, spread) for t, d in options)
        return tuple(Exit(t, d, 1.0 / len(options), True) for t, d in options)

    def p_turn(self, arrive_on: str, action: Action, depart_on: str) -> float:
        """p(the robot departs on ``depart_on`` | it arrived on ``arrive_on``, ``action``)."""
        for ex in self.exits(arrive_on, action):
            if ex.depart_on.name == depart_on:
                return ex.p
        return 0.0

    def reverse_transitions(self) -> dict[Turn, dict[str, str | None]]:
        """Paper Table 2: for each turn and directed path, the path one must have arrived on.

        ``table[turn][q]`` is the directed path ``p`` with ``turn(p, q) == turn``
        (None where no branch gives that turn).
        """
        table: dict[Turn, dict[str, str | None]] = {t: {} for t in Turn}
        for dep in self.directed_paths.values():
            for turn in Turn:
                # Arrive through branch b with (dep.branch - b) mod 4 == offset(turn).
                branch = Branch((dep.departs.branch.index - _OFFSET_BY_TURN[turn]) % 4)
                arr = self._arriving_by_branch(dep.origin, branch)
                table[turn][dep.name] = arr.name if arr else None
        return table

    def _arriving_by_branch(self, crossroad: str, branch: Branch) -> DirectedPath | None:
        # The path that departs through a branch is the reverse of the one arriving there.
        dep = self._by_branch.get((crossroad, branch))
        if dep is None:
            return None
        other = 2 if dep.direction == 1 else 1
        return self.directed_paths[f"{dep.path}{other}"]

    def reverse_of(self, directed: str) -> str:
        """``a1`` -> ``a2`` and back."""
        dp = self.directed_paths[directed]
        return f"{dp.path}{2 if dp.direction == 1 else 1}"

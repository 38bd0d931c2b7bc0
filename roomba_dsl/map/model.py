"""The map model: crossroads, branches, paths, directed paths, reliability, stations.

This is the one place that answers topology questions: which directed paths leave or
arrive at a crossroad, the relative turn from an arriving to a departing directed path,
the departing path for an arriving path and a turn, what kind of crossroad a place is
(dead end, bend, T-junction and its stem...), where a commanded action really takes the
robot (with its probabilities, and the hashable shape they depend on), and the
reverse-transition table (paper Table 2). Everything else asks the :class:`Map` (or a
:class:`Branch`); nobody recomputes turns, kinds or opposite branches.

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

import itertools
import math
import operator
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import Enum
from types import MappingProxyType

Point = tuple[float, float]

NAME_PATTERN = r"[A-Za-z_](?:[A-Za-z0-9_]|-(?!>))*"
"""A crossroad, path or station id: letters, digits, ``_`` and ``-``, starting with a
letter or ``_`` (``dock-1``). Written so that a ``-`` before a ``>`` ends the name, which
lets a mission's tokenizer read ``A->B`` as an arrow; a whole name matches it exactly
when it matches ``[A-Za-z_][A-Za-z0-9_-]*``. The map schema's id patterns and the
mission grammar's NAME terminal hold this text (tests compare them)."""


# _IDENTITY_HASH: members are singletons compared by identity, so hashing them by
# identity is the same contract; Enum's own hash is a Python-level call on the name,
# and these are dictionary keys millions of times (exits, tables, branches of a
# 40,000-path map): a third of the time of such a look-up.


class Branch(Enum):
    """A compass direction out of a crossroad; counter-clockwise order E, N, W, S."""

    __hash__ = object.__hash__  # see _IDENTITY_HASH

    E = 0
    """East, +x."""
    N = 1
    """North, +y."""
    W = 2
    """West, -x."""
    S = 3
    """South, -y."""

    # Enum's ``.value`` is a descriptor call; these are asked for every directed path
    # of a large map, so the members' stored ``_value_`` is read directly.

    @property
    def index(self) -> int:
        return self._value_

    @property
    def heading_rad(self) -> float:
        """Heading of a robot leaving the crossroad through this branch."""
        return self._value_ * math.pi / 2

    @property
    def unit(self) -> Point:
        return ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))[self._value_]

    @property
    def opposite(self) -> Branch:
        """The branch across the crossroad: E and W, N and S."""
        return _BRANCHES[(self._value_ + 2) % 4]

    @property
    def beside(self) -> tuple[Branch, Branch]:
        """The two branches at right angles to this one, counter-clockwise first."""
        return (_BRANCHES[(self._value_ + 1) % 4], _BRANCHES[(self._value_ + 3) % 4])

    @classmethod
    def nearest(cls, heading_rad: float) -> Branch:
        """The branch whose heading is closest to ``heading_rad`` (the first of a tie)."""
        return min(cls, key=lambda b: abs(math.remainder(heading_rad - b.heading_rad, math.tau)))


_BRANCHES = tuple(Branch)


class Turn(Enum):
    """The relative exit the robot really takes at a crossroad."""

    __hash__ = object.__hash__  # see _IDENTITY_HASH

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


def _turn_between(arrive: Branch, depart: Branch) -> Turn:
    return _TURN_BY_OFFSET[(depart._value_ - arrive._value_) % 4]


class CrossroadKind(Enum):
    """How the lines meet at a crossroad: its number of branches and how they lie."""

    ISOLATED = "isolated"
    """No path at all (a map built by hand; the loader rejects one)."""
    DEAD_END = "dead end"
    """One branch: the end of a line."""
    STRAIGHT = "straight"
    """Two opposite branches: a crossroad on a straight line."""
    BEND = "bend"
    """Two branches at right angles: a corner of the line."""
    T_JUNCTION = "T-junction"
    """Three branches: a bar and a stem (the branch opposite the missing one)."""
    FOUR_WAY = "four-way"
    """All four branches: a crossing."""


@dataclass(frozen=True, slots=True)
class CrossroadShape:
    """Which branches of a crossroad hold a path, and the kind of place that makes."""

    kind: CrossroadKind
    branches: tuple[Branch, ...]
    """The branches with a path, in order E, N, W, S."""
    stem: Branch | None
    """A T-junction's stem (opposite its missing branch); None for other kinds."""
    _turns: tuple[tuple[Turn, ...], ...] = field(repr=False, compare=False)
    # By arrival branch: asked for every directed path of a large map, so made once.

    @staticmethod
    def of(branches: tuple[Branch, ...]) -> CrossroadShape:
        """The shape of a crossroad whose paths use ``branches`` (E, N, W, S order)."""
        return _SHAPES[branches]

    @property
    def missing(self) -> tuple[Branch, ...]:
        """The branches without a path, in order E, N, W, S."""
        return tuple(b for b in Branch if b not in self.branches)

    def turns_from(self, came: Branch) -> tuple[Turn, ...]:
        """The turn each branch gives a robot that came in through ``came``, in order."""
        return self._turns[came._value_]

    def seen_arriving_by(self, came: Branch) -> bool:
        """Whether the paper's line follower stops here arriving through ``came`` on a
        floor without crossroad stubs: it stops where both side sensors cross a line,
        which a crossing gives from every side and a T-junction from its stem only
        (along its bar it is a corner; a bend is a corner; a straight crossroad has
        nothing across it; a dead end reads as a lost line)."""
        if self.kind is CrossroadKind.FOUR_WAY:
            return True
        return self.kind is CrossroadKind.T_JUNCTION and came is self.stem


def _shape(branches: tuple[Branch, ...]) -> CrossroadShape:
    kind = _KIND_BY_COUNT[len(branches)]
    if kind is CrossroadKind.BEND and branches[0].opposite is branches[1]:
        kind = CrossroadKind.STRAIGHT
    stem = None
    if kind is CrossroadKind.T_JUNCTION:
        (missing,) = set(Branch) - set(branches)
        stem = missing.opposite
    turns = tuple(tuple(_turn_between(came, b) for b in branches) for came in Branch)
    return CrossroadShape(kind, branches, stem, turns)


_KIND_BY_COUNT = (
    CrossroadKind.ISOLATED,
    CrossroadKind.DEAD_END,
    CrossroadKind.BEND,  # or STRAIGHT: told apart by the two branches' directions
    CrossroadKind.T_JUNCTION,
    CrossroadKind.FOUR_WAY,
)
# Every set of branches a crossroad can have (16), so shapes are shared, not rebuilt.
_SHAPES = {
    branches: _shape(branches)
    for n in range(5)
    for branches in itertools.combinations(tuple(Branch), n)
}


class Action(Enum):
    """What the robot is commanded to do at a crossroad; values are the paper's codes."""

    __hash__ = object.__hash__  # see _IDENTITY_HASH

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
        line = self.geometry
        if len(line) == 2:  # most paths: the same sum, without its generator
            return math.dist(line[0], line[1])
        return sum(math.dist(a, b) for a, b in itertools.pairwise(line))


_NAME_OF = operator.attrgetter("name")
"""A directed path's name, as a sort key without a Python call (10,000 sorts a map)."""


# Reliability: p(turn | action), one column (a mapping turn -> p) per action.
ReliabilityTable = Mapping[Action, Mapping[Turn, float]]


def freeze_table(table: Mapping[Action, Mapping[Turn, float]]) -> ReliabilityTable:
    return MappingProxyType(
        {action: MappingProxyType(dict(column)) for action, column in table.items()}
    )


# A reliability table by value: rows in Action order, p(turn) in Turn order.
ReliabilityKey = tuple[tuple[float, ...], ...]


def reliability_key(table: ReliabilityTable) -> ReliabilityKey:
    """``table`` as a hashable value: equal tables give equal keys."""
    return tuple(tuple(table[action][turn] for turn in Turn) for action in Action)


# The paper's Table 1 (docs/paper.md); the default for maps that omit one.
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


@dataclass(frozen=True, slots=True)
class ExitShape:
    """Everything :meth:`Map.exits` depends on at one arrival, as a hashable value.

    Two arrivals with equal shapes have the same exit probabilities, turn for turn, so
    a planner or filter over a large map asks :meth:`Map.exits` once per shape (a grid
    has a handful) and carries the answer to every arrival of that shape.
    """

    reliability: ReliabilityKey
    """The crossroad's p(turn | action), by value (see :func:`reliability_key`)."""
    turns: tuple[Turn, ...]
    """The turn each departing path gives, in the departing paths' branch order."""


@dataclass(frozen=True, slots=True)
class StripeLayout:
    """How tape marks are laid: the robot profile's ``marks`` geometry (defaults: the
    packaged Roomba 521 profile's, which a test keeps equal).

    A mark of ``n`` stripes lies on the arriving line, its nearest stripe ``offset_m``
    before the crossroad's centre; each stripe is ``stripe_m`` along the line and
    ``across_m`` across it, ``gap_m`` apart.
    """

    stripe_m: float = 0.02
    gap_m: float = 0.03
    offset_m: float = 0.20
    across_m: float = 0.16
    max_stripes: int = 4
    """The most stripes the controller reads; a larger count is an error (M215)."""

    def zone_m(self, stripes: int) -> float:
        """How far before the crossroad's centre a mark of ``stripes`` begins."""
        return self.offset_m + stripes * self.stripe_m + (stripes - 1) * self.gap_m

    def room_m(self, stripes: int) -> float:
        """The length a path needs for a mark of ``stripes`` at one end: the stripes, and
        twice ``offset_m`` clear before them, so that the controller does not read the
        mark just behind it (of the other direction) as the one ahead."""
        return self.zone_m(stripes) + 2 * self.offset_m

    def stripe_spans_m(self, stripes: int) -> tuple[tuple[float, float], ...]:
        """Each stripe's (far, near) distance before the crossroad centre, nearest last."""
        pitch = self.stripe_m + self.gap_m
        return tuple(
            (self.offset_m + i * pitch + self.stripe_m, self.offset_m + i * pitch)
            for i in reversed(range(stripes))
        )


DEFAULT_STRIPES = StripeLayout()
"""The packaged profile's mark layout: what a map is checked against by default."""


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
    _by_branch: Mapping[str, tuple[DirectedPath | None, ...]] = field(repr=False)
    """Per crossroad, the path departing through each branch, E, N, W, S (None: no
    path). One 4-tuple a crossroad, not a (crossroad, branch) key a directed path:
    a fifth of a 200x200 grid's model was those keys."""
    arrival_marks: Mapping[str, int] = field(default_factory=lambda: MappingProxyType({}))
    """Stripes before the crossroad a directed path arrives at, for the marked ones."""
    # Memo of exits(): simulators and filters ask the same questions millions of times.
    _exits_memo: dict[tuple[str, Action], tuple[Exit, ...]] = field(
        default_factory=dict, repr=False, compare=False
    )
    _shape_memo: dict[str, CrossroadShape] = field(default_factory=dict, repr=False, compare=False)
    # Keyed by crossroad for overrides, None for the map's own table.
    _reliability_keys: dict[str | None, ReliabilityKey] = field(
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
        arrival_marks: Mapping[str, int] | None = None,
    ) -> Map:
        """Assemble a map from checked parts.

        Args:
            geometry: reference polyline per directed path name (``a1``, ``a2``...).
            arrival_marks: stripes seen arriving on a directed path (marked ones only).
        Raises:
            ValueError: a branch end is used twice or geometry is missing; the
                loader checks these first and reports them as diagnostics.
        """
        # Plain loops and no per-item lambdas: this runs once per load of a map with
        # tens of thousands of directed paths, and is a tenth of that load.
        directed: dict[str, DirectedPath] = {}
        for path in paths.values():
            d1, d2 = f"{path.name}1", f"{path.name}2"
            directed[d1] = DirectedPath(d1, path.name, 1, path.start, path.end, tuple(geometry[d1]))
            directed[d2] = DirectedPath(d2, path.name, 2, path.end, path.start, tuple(geometry[d2]))
        slots: dict[str, list[DirectedPath | None]] = {c: [None] * 4 for c in crossroads}
        arriving: dict[str, list[DirectedPath]] = {c: [] for c in crossroads}
        for dp in directed.values():
            departs = dp.departs
            here, slot = slots[departs.crossroad], departs.branch._value_
            if here[slot] is not None:
                raise ValueError(f"branch {departs} is used twice")
            here[slot] = dp
            arriving[dp.arrives.crossroad].append(dp)
        by_branch = {c: tuple(here) for c, here in slots.items()}
        departing = {c: tuple(dp for dp in here if dp is not None) for c, here in by_branch.items()}
        for arrivals in arriving.values():
            arrivals.sort(key=_NAME_OF)
        return cls(
            name=name,
            crossroads=MappingProxyType(dict(crossroads)),
            paths=MappingProxyType(dict(paths)),
            directed_paths=MappingProxyType(directed),
            reliability=reliability,
            reliability_overrides=MappingProxyType(dict(reliability_overrides or {})),
            stations=MappingProxyType(dict(stations or {})),
            _departing=MappingProxyType(departing),
            _arriving=MappingProxyType({c: tuple(v) for c, v in arriving.items()}),
            _by_branch=MappingProxyType(by_branch),
            arrival_marks=MappingProxyType(dict(arrival_marks or {})),
        )

    # -- lookups ---------------------------------------------------------------

    def directed_path(self, name: str) -> DirectedPath:
        """The directed path called ``name``; KeyError if there is none."""
        return self.directed_paths[name]

    def arrival_mark(self, directed: str) -> int:
        """The stripes of the tape mark seen arriving on ``directed`` (0: no mark)."""
        return self.arrival_marks.get(directed, 0)

    def arrival_seen(self, directed: str) -> bool:
        """Whether the line follower stops at the end of ``directed`` on a floor without
        crossroad stubs (:meth:`CrossroadShape.seen_arriving_by`)."""
        end = self.directed_paths[directed].arrives
        return self.crossroad_shape(end.crossroad).seen_arriving_by(end.branch)

    def departing(self, crossroad: str) -> tuple[DirectedPath, ...]:
        """Directed paths that leave ``crossroad``, in branch order E, N, W, S."""
        return self._departing[crossroad]

    def departing_all(self) -> Mapping[str, tuple[DirectedPath, ...]]:
        """:meth:`departing` of every crossroad, by crossroad (for a pass over them all)."""
        return self._departing

    def arriving(self, crossroad: str) -> tuple[DirectedPath, ...]:
        """Directed paths that end at ``crossroad``, by name."""
        return self._arriving[crossroad]

    def branches(self, crossroad: str) -> tuple[Branch, ...]:
        """The branches of ``crossroad`` that have a path, E, N, W, S order."""
        return tuple(dp.departs.branch for dp in self._departing[crossroad])

    def departing_by_branch(self, crossroad: str, branch: Branch) -> DirectedPath | None:
        slots = self._by_branch.get(crossroad)
        return None if slots is None else slots[branch._value_]

    def arriving_by_branch(self, crossroad: str, branch: Branch) -> DirectedPath | None:
        """The directed path that comes into ``crossroad`` through ``branch``, if any."""
        # The path that departs through a branch is the reverse of the one arriving there.
        dep = self.departing_by_branch(crossroad, branch)
        return None if dep is None else self.directed_paths[self.reverse_of(dep.name)]

    def crossroad_shape(self, crossroad: str) -> CrossroadShape:
        """The kind of place ``crossroad`` is: its branches, kind and (for a T) stem."""
        shape = self._shape_memo.get(crossroad)
        if shape is None:
            shape = self._shape_memo[crossroad] = CrossroadShape.of(self.branches(crossroad))
        return shape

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
        return _turn_between(arr.arrives.branch, dep.departs.branch)

    def depart_for(self, arrive_on: str, turn: Turn) -> DirectedPath | None:
        """The directed path a ``turn`` leads onto after arriving on ``arrive_on``."""
        arr = self.directed_paths[arrive_on]
        return self._by_branch[arr.destination][
            (arr.arrives.branch._value_ + _OFFSET_BY_TURN[turn]) % 4
        ]

    def reliability_at(self, crossroad: str) -> ReliabilityTable:
        """p(turn | action) at ``crossroad``: its override where it has one."""
        return self.reliability_overrides.get(crossroad, self.reliability)

    def exit_shape(self, arrive_on: str) -> ExitShape:
        """What the exits of an arrival on ``arrive_on`` depend on, hashable."""
        arrives = self.directed_paths[arrive_on].arrives
        crossroad = arrives.crossroad
        owner = crossroad if crossroad in self.reliability_overrides else None
        key = self._reliability_keys.get(owner)
        if key is None:
            key = self._reliability_keys[owner] = reliability_key(self.reliability_at(crossroad))
        # Asked for every directed path of a large map: the memo read here, not called.
        shape = self._shape_memo.get(crossroad) or self.crossroad_shape(crossroad)
        return ExitShape(key, shape.turns_from(arrives.branch))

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
        turns = self.crossroad_shape(crossroad).turns_from(arrived.arrives.branch)
        options = list(zip(turns, self._departing[crossroad], strict=True))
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
                branch = _BRANCHES[(dep.departs.branch._value_ - _OFFSET_BY_TURN[turn]) % 4]
                arr = self.arriving_by_branch(dep.origin, branch)
                table[turn][dep.name] = arr.name if arr else None
        return table

    def reverse_of(self, directed: str) -> str:
        """``a1`` -> ``a2`` and back."""
        dp = self.directed_paths[directed]
        return f"{dp.path}{2 if dp.direction == 1 else 1}"

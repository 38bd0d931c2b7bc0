"""TopologicalRobot: a simulated robot that lives on the map's directed paths.

At a crossroad it samples the turn it really takes from the map's transition model
(:meth:`Map.exits`: Table 1 over the branches that exist) given the commanded action;
along a path it produces noisy odometry from the reference geometry with the project's
one noise model (:mod:`roomba_dsl.sim.noise`: UMBmark systematic errors, random slip,
turn slip, line re-acquisition offset, encoder quantization). On a map with tape marks
it also reads the mark at each arrival (:func:`~roomba_dsl.sim.stripes.read_stripes`,
the profile's miss, miscount and false rates, or ``reading``'s), one draw after the
segment's noise; on a map without marks it reads nothing (``stripes`` None) and draws
nothing, so its trials there are what they were. Seeded: the same seed gives the same
trial. It knows the truth and reports it in each Segment for scoring;
the executor never decides on it.
"""

from __future__ import annotations

import bisect
import math

import numpy as np

from roomba_dsl.contract import Segment, SegmentEnd
from roomba_dsl.errors import RobotError
from roomba_dsl.localize.odometry import Pose
from roomba_dsl.localize.profile import MarkParams, RobotProfile
from roomba_dsl.map.model import Action, Exit, Map, Turn
from roomba_dsl.sim.noise import NoiseModel, Track, drive_segment
from roomba_dsl.sim.stripes import read_stripes


class TurnModel:
    """The turn a robot really takes at a crossroad: :meth:`Map.exits` (Table 1 over the
    branches that exist), drawn with one uniform number from the robot's generator.

    One per map, shared by every trial: it memoizes each (arriving path, action)'s
    cumulative probabilities. The draw is the one ``rng.choice(len(exits), p=p)``
    makes (``p`` normalised, its cumulative sum over its last entry, one
    ``rng.random()``, the first index whose cumulative sum is above it), so the
    generator moves on exactly as it would there.
    """

    def __init__(self, the_map: Map) -> None:
        self._map = the_map
        self._memo: dict[tuple[str, Action], tuple[tuple[Exit, ...], list[float]]] = {}
        self._cdfs: dict[tuple[float, ...], list[float]] = {}
        """Each distinct cumulative list once: a grid has a few hundred thousand
        (path, action) entries and a handful of distinct lists."""

    def draw(self, arrived: str, action: Action, rng: np.random.Generator) -> Exit:
        """The exit really taken, drawn from ``rng``."""
        key = (arrived, action)
        entry = self._memo.get(key)
        if entry is None:
            exits = self._map.exits(arrived, action)
            p = np.fromiter((e.p for e in exits), dtype=float, count=len(exits))
            p = p / p.sum()
            cdf = p.cumsum()
            cdf /= cdf[-1]
            values = cdf.tolist()
            entry = self._memo[key] = (exits, self._cdfs.setdefault(tuple(values), values))
        exits, cdf = entry
        return exits[bisect.bisect_right(cdf, rng.random())]

    def perfect(self, arrived: str, action: Action) -> Exit:
        """The commanded turn (no draw); where there is no such branch, the exit the map
        makes most likely."""
        exits = self._map.exits(arrived, action)
        chosen = next((e for e in exits if e.turn is action.intended_turn), None)
        return chosen if chosen is not None else max(exits, key=lambda e: e.p)


def odometry_drift_m(the_map: Map, start: str, arrived: str, pose: Pose) -> float:
    """How far the odometry's end ``pose`` is from the true end (``arrived``'s end).

    The odometry starts at (0, 0) heading 0 where the start path ``start`` begins; the
    map frame puts that at the path's first point, heading along its first segment.
    """
    first = the_map.directed_paths[start].geometry
    (x0, y0), (x1, y1) = first[0], first[1]
    angle = math.atan2(y1 - y0, x1 - x0)
    c, s = math.cos(angle), math.sin(angle)
    x = x0 + c * pose.x_m - s * pose.y_m
    y = y0 + s * pose.x_m + c * pose.y_m
    true_end = the_map.directed_paths[arrived].geometry[-1]
    return math.dist((x, y), true_end)


class TopologicalRobot:
    """A Robot on the map, for dry-runs and Monte Carlo trials.

    Args:
        the_map: the map it drives on.
        start: the directed path it is driving at the start (toward its arrival).
        rng: its random source; pass ``np.random.default_rng(seed)``.
        profile: wheel base, encoder resolution, speeds.
        noise: the odometry noise model; :meth:`NoiseModel.noiseless` for perfect odometry.
        perfect_turns: take the commanded turn always (the paper's Sec. 5 tour).
        turns: the map's :class:`TurnModel` (trials of one map share one).
        reading: how well it reads tape marks; default: as the profile says.
    """

    def __init__(
        self,
        the_map: Map,
        start: str,
        rng: np.random.Generator,
        profile: RobotProfile,
        noise: NoiseModel | None = None,
        *,
        perfect_turns: bool = False,
        turns: TurnModel | None = None,
        reading: MarkParams | None = None,
    ) -> None:
        self._map = the_map
        self._reading = (reading or profile.marks) if the_map.arrival_marks else None
        self._turns = turns or TurnModel(the_map)
        self._rng = rng
        self._profile = profile
        self._noise = noise or NoiseModel()
        self._perfect = perfect_turns
        self._next = start
        self._arrived: str | None = None
        self._turn: Turn | None = None
        self._track = Track(pose=Pose(0.0, 0.0, 0.0))
        self.waited_s = 0.0
        self.true_start = start

    @property
    def true_path(self) -> str | None:
        """The directed path it last arrived on (None before the first drive)."""
        return self._arrived

    @property
    def pose(self) -> Pose:
        """Where its odometry thinks it is."""
        return self._track.pose

    def drive_to_crossroad(self) -> Segment:
        driving = self._next
        geometry = self._map.directed_paths[driving].geometry
        samples, self._track = drive_segment(
            geometry, self._track, self._rng, self._profile, self._noise
        )
        self._arrived = driving
        turn, self._turn = self._turn, None
        stripes = None
        if self._reading is not None:
            stripes = read_stripes(self._map.arrival_mark(driving), self._reading, self._rng)
        return Segment(
            samples, SegmentEnd.CROSSROAD, true_path=driving, true_turn=turn, stripes=stripes
        )

    def perform(self, action: Action) -> None:
        if self._arrived is None:
            raise RobotError("perform() before the robot reached a crossroad")
        if self._perfect:
            chosen = self._turns.perfect(self._arrived, action)
        else:
            chosen = self._turns.draw(self._arrived, action, self._rng)
        self._next = chosen.depart_on.name
        self._turn = chosen.turn

    @property
    def drift_m(self) -> float | None:
        """How far the odometry's end is from the true end, in the map frame
        (:func:`odometry_drift_m`); None before the first drive."""
        if self._arrived is None:
            return None
        return odometry_drift_m(self._map, self.true_start, self._arrived, self._track.pose)

    def kidnap(self, directed_path: str) -> None:
        """Pick the robot up and put it on ``directed_path`` (its odometry does not know)."""
        self._next = directed_path
        self._turn = None

    def wait(self, seconds: float) -> None:
        self.waited_s += seconds

    def stop(self) -> None:
        return None

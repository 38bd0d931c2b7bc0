"""Odometry worlds: what a directed path driven on the tape looks like in the encoders.

Stage: under the simulators (the topological robot, the lock-step Monte Carlo, the
labelled trips of the localization benchmarks). Input: a directed path's reference
geometry, where the odometry stands (:class:`~roomba_dsl.sim.noise.Track`), a seeded
generator; output: the segment's odometry samples ``t, x, y, phi`` (from the pose at
the crossroad left, before the spot turn, continuing the track) and the track after it,
and the count a tape mark is read as (each world has its own reading errors).

Two worlds implement :class:`OdometryWorld`: :class:`NoiseWorld`, the project's noise
model (:mod:`roomba_dsl.sim.noise`, what the defaults were fitted on), and
:class:`~roomba_dsl.sim.foreign_floor.ForeignFloor`, written apart from it, so that a
figure can be checked on a floor the defaults have never seen. Anything that drives
through this interface can take either.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from roomba_dsl.localize.profile import RobotProfile
from roomba_dsl.localize.shape import Resampled
from roomba_dsl.localize.triplog import Segment
from roomba_dsl.map.model import Action, Map, Point
from roomba_dsl.sim.noise import (
    DEFAULT_NOISE,
    NoiseDraws,
    NoiseModel,
    Track,
    Tracks,
    course_for,
    draw_noise,
    drive_courses,
    drive_segment,
)
from roomba_dsl.sim.stripes import read_stripes
from roomba_dsl.sim.synthetic import Trip, start_pose

FloatArray = npt.NDArray[np.float64]
Geometry = tuple[Point, ...]


@dataclass(frozen=True, eq=False)
class DriveBatch:
    """K drives of one directed path: each row's samples (their counts may differ: a
    world that samples by time gives a longer segment to a robot that turned more)."""

    samples: tuple[FloatArray, ...]
    tracks: Tracks

    def resampled(self, points: int) -> Resampled:
        """The segments resampled for matching, rows of one length at once."""
        by_length: dict[int, list[int]] = {}
        for k, s in enumerate(self.samples):
            by_length.setdefault(s.shape[0], []).append(k)
        if len(by_length) == 1:
            stacked = np.stack(self.samples)
            return Resampled.of(stacked[:, :, 1], stacked[:, :, 2], points)
        rows = np.empty(len(self.samples), dtype=np.intp)
        parts: list[Resampled] = []
        done = 0
        for members in by_length.values():
            stacked = np.stack([self.samples[k] for k in members])
            parts.append(Resampled.of(stacked[:, :, 1], stacked[:, :, 2], points))
            rows[members] = np.arange(done, done + len(members))
            done += len(members)
        joined = Resampled.concatenate(parts)
        return Resampled(joined.x[rows], joined.y[rows], joined.finite[rows])


class OdometryWorld(Protocol):
    """A floor and a robot: how driving a directed path shows in the odometry."""

    def drive(
        self, geometry: Geometry, track: Track, rng: np.random.Generator, profile: RobotProfile
    ) -> tuple[FloatArray, Track]:
        """One drive: ``(samples (n, 4), track after)``; draws only from ``rng``."""
        ...

    def drive_batch(
        self,
        geometry: Geometry,
        tracks: Tracks,
        rngs: Sequence[np.random.Generator],
        profile: RobotProfile,
    ) -> DriveBatch:
        """K drives at once, row k drawing from ``rngs[k]`` exactly as :meth:`drive`."""
        ...

    def read_stripes(self, true_count: int, rng: np.random.Generator, profile: RobotProfile) -> int:
        """The tape mark read at an arrival whose mark has ``true_count`` stripes."""
        ...


@dataclass(frozen=True, slots=True)
class NoiseWorld:
    """The project's noise model (:mod:`roomba_dsl.sim.noise`) as an :class:`OdometryWorld`;
    its drives are bit for bit :func:`~roomba_dsl.sim.noise.drive_segment`'s."""

    model: NoiseModel = DEFAULT_NOISE

    def drive(
        self, geometry: Geometry, track: Track, rng: np.random.Generator, profile: RobotProfile
    ) -> tuple[FloatArray, Track]:
        return drive_segment(geometry, track, rng, profile, self.model)

    def drive_batch(
        self,
        geometry: Geometry,
        tracks: Tracks,
        rngs: Sequence[np.random.Generator],
        profile: RobotProfile,
    ) -> DriveBatch:
        course = course_for(geometry, profile, self.model)
        draws = NoiseDraws.empty(course, len(rngs))
        for row, rng in enumerate(rngs):
            draw_noise(draws, row, course, rng, self.model)
        drives = drive_courses(course, tracks, draws, profile, self.model)
        return DriveBatch(tuple(drives.samples(k) for k in range(len(rngs))), drives.tracks)

    def read_stripes(self, true_count: int, rng: np.random.Generator, profile: RobotProfile) -> int:
        """As the profile's ``marks`` rates say: the floor the defaults describe."""
        return read_stripes(true_count, profile.marks, rng)


def drive_route(
    world: OdometryWorld,
    the_map: Map,
    route: Sequence[str],
    actions: Sequence[Action | None],
    rng: np.random.Generator,
    profile: RobotProfile,
    track: Track | None = None,
) -> tuple[Trip, Track]:
    """Drive ``route`` (directed path names) in ``world``: a labelled trip, as
    :func:`roomba_dsl.sim.synthetic.drive_route` makes on the noise model.

    Args:
        actions: the action logged with each segment (None for the first).
        track: where the odometry stands; default: exact, at the route's start.
    Raises:
        ValueError: not one action per path.
    """
    if len(actions) != len(route):
        raise ValueError("one action per segment")
    if track is None:
        track = Track(start_pose(the_map, route[0]))
    segments: list[Segment] = []
    marked = bool(the_map.arrival_marks)  # no marks: no readings, no draws (as before)
    for name, action in zip(route, actions, strict=True):
        samples, track = world.drive(the_map.directed_paths[name].geometry, track, rng, profile)
        stripes = None
        if marked:
            stripes = world.read_stripes(the_map.arrival_mark(name), rng, profile)
        segments.append(Segment(action, samples, stripes=stripes))
    return Trip(tuple(segments), tuple(route)), track

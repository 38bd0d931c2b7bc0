"""Labelled synthetic trips: routes of directed paths ▶ trip-log segments with the truth.

For fitting the likelihood model, testing the filter and reproducing the paper's run.
A route is driven with the shared odometry noise model
(:mod:`roomba_dsl.sim.noise`), so segments carry the drift of the ones before. Real
turns come from the map's transition model (:meth:`Map.exits`) when a random walk is
asked for, and the commanded action is the one whose intended turn leads onto the next
path when a route is given. Pure and seeded.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from roomba_dsl.localize.odometry import Pose
from roomba_dsl.localize.profile import RobotProfile
from roomba_dsl.localize.triplog import LogSegment
from roomba_dsl.map.model import Action, Map
from roomba_dsl.sim.noise import DEFAULT_NOISE, NoiseModel, Track, drive_segment


@dataclass(frozen=True, slots=True)
class Trip:
    """Segments with what really happened: ``truth[k]`` is the path driven in segment k."""

    segments: tuple[LogSegment, ...]
    truth: tuple[str, ...]


def actions_for_route(the_map: Map, route: Sequence[str]) -> tuple[Action | None, ...]:
    """The commanded action before each path of ``route`` (None before the first).

    Raises:
        ValueError: two consecutive paths do not meet at a crossroad.
    """
    out: list[Action | None] = [None]
    for arrive, depart in itertools.pairwise(route):
        turn = the_map.turn(arrive, depart)
        if turn is None:
            raise ValueError(f"{depart} does not leave the crossroad {arrive} arrives at")
        out.append(Action.for_turn(turn))
    return tuple(out)


def start_pose(the_map: Map, first: str) -> Pose:
    """The true pose at the start of ``first``: its departure crossroad, facing its branch."""
    dp = the_map.directed_paths[first]
    x, y = dp.geometry[0]
    return Pose(x, y, dp.departs.branch.heading_rad)


def drive_route(
    the_map: Map,
    route: Sequence[str],
    actions: Sequence[Action | None],
    rng: np.random.Generator,
    profile: RobotProfile,
    model: NoiseModel = DEFAULT_NOISE,
    track: Track | None = None,
) -> tuple[Trip, Track]:
    """Drive ``route`` (directed path names) with noisy odometry.

    Args:
        actions: the action logged with each segment (same length as ``route``).
        track: where the odometry stands; default: exact, at the route's start.
    Returns:
        The trip and the track after it (to continue driving, e.g. after a kidnap).
    """
    if len(actions) != len(route):
        raise ValueError("one action per segment")
    if track is None:
        track = Track(start_pose(the_map, route[0]))
    segments: list[LogSegment] = []
    for name, action in zip(route, actions, strict=True):
        samples, track = drive_segment(
            the_map.directed_paths[name].geometry, track, rng, profile, model
        )
        segments.append(LogSegment(action, samples))
    return Trip(tuple(segments), tuple(route)), track


def random_walk(
    the_map: Map, first: str, steps: int, rng: np.random.Generator
) -> tuple[tuple[str, ...], tuple[Action | None, ...]]:
    """A route of ``steps`` paths from ``first``: uniform random actions, real turns drawn
    from :meth:`Map.exits` (so the robot does not always do what it was told).

    Returns:
        ``(route, actions)`` with ``actions[0] is None``.
    """
    route = [first]
    actions: list[Action | None] = [None]
    choices = tuple(Action)
    for _ in range(steps - 1):
        action = choices[int(rng.integers(len(choices)))]
        exits = the_map.exits(route[-1], action)
        weights = np.array([ex.p for ex in exits])
        pick = int(rng.choice(len(exits), p=weights / weights.sum()))
        route.append(exits[pick].depart_on.name)
        actions.append(action)
    return tuple(route), tuple(actions)


def kidnap_track(track: Track, the_map: Map, put_down_on: str, rng: np.random.Generator) -> Track:
    """The robot is lifted and put at the start of ``put_down_on``; its odometry goes on
    from where it was (it does not know), with a random heading jump."""
    dp = the_map.directed_paths[put_down_on]
    jump = float(rng.uniform(-math.pi, math.pi))
    pose = Pose(track.pose.x_m, track.pose.y_m, track.pose.phi_rad + jump)
    return Track(
        pose, track.t_s, dp.departs.branch.heading_rad, track.left_residual, track.right_residual
    )

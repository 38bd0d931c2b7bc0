"""A second odometry world, written apart from :mod:`roomba_dsl.sim.noise`: a floor the
defaults were not fitted on.

Stage: a simulator's drive, as :class:`~roomba_dsl.sim.world.OdometryWorld`. Its errors
are of other kinds and sizes than the noise model's, set here once from what wheeled
robots on tape are known to do, and fitted to nothing:

- **Wheel-scale error**: the encoders count ``wheel_scale`` (1.04) times the distance the
  wheels really roll (worn or soft tyres), the right wheel ``wheel_ratio`` of the left's.
- **Wheel base**: the tyres touch the floor ``base_scale`` (0.97) of the nominal base
  apart, so the odometry turns that much less than the robot does.
- **Spot turns over-rotate**: every spin (the turn at a crossroad, each corner of the tape)
  goes past the line by ``over_rotation`` of its size (8 %, standard deviation 4 %), and
  the line follower steers the overshoot back over ``recover_m`` (e-folding, 0.25 m).
- **Heavy-tailed slip**: per wheel and time step a normal of ``slip_m`` times the square
  root of the distance rolled, its scale drawn afresh for each segment so that segments
  slip as a Student-t with ``slip_dof`` (3) degrees of freedom (a dusty patch spoils a
  whole stretch: many steps' slips summed would otherwise come out normal); each spin
  slips by a Student-t (``spin_slip_dof`` 2.5) of ``spin_slip_rad`` per quarter turn.
- **Weave**: the line follower's heading swings about the line, ``weave_rad`` (3 degrees)
  with a wavelength of ``weave_m`` (0.6 m).
- **Tape marks** read worse than the profile says: missed 6 % of the time
  (``mark_miss_p``; worn or dusty stripes), miscounted 5 %, and a stripe read where
  there is none 1 % (a scuff, a seam in the floor).

Unlike the noise model it samples by time as the real robot does (every profile
``sample_period_s``, 15 ms), at the profile's follow and turn speeds, counts whole
encoder ticks (fractions carried to the next segment) and turns them into odometry with
the real robot's own function (:func:`~roomba_dsl.localize.odometry.samples_from_counts`).
Pure and seeded; each drive draws from its generator in one fixed order.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from roomba_dsl.localize.odometry import Pose, samples_from_counts
from roomba_dsl.localize.profile import RobotProfile
from roomba_dsl.map.model import Point
from roomba_dsl.sim.noise import Track, Tracks
from roomba_dsl.sim.stripes import read_stripes
from roomba_dsl.sim.world import DriveBatch

FloatArray = npt.NDArray[np.float64]
Geometry = tuple[Point, ...]


def _wrap(angle_rad: float) -> float:
    return (angle_rad + math.pi) % (2 * math.pi) - math.pi


@dataclass(frozen=True, slots=True)
class _Runs:
    """A polyline as straight runs: lengths and headings (unwrapped along it)."""

    lengths_m: FloatArray
    headings_rad: FloatArray

    @classmethod
    def of(cls, geometry: Geometry) -> _Runs:
        points = np.asarray(geometry, dtype=float)
        steps = np.diff(points, axis=0)
        lengths = np.hypot(steps[:, 0], steps[:, 1])
        keep = lengths > 1e-9
        if not keep.any():
            raise ValueError("a segment's geometry needs two distinct points")
        steps, lengths = steps[keep], lengths[keep]
        return cls(lengths, np.unwrap(np.arctan2(steps[:, 1], steps[:, 0])))


@dataclass(frozen=True, slots=True)
class ForeignFloor:
    """The second world's parameters (see the module docstring); defaults fitted to nothing."""

    wheel_scale: float = 1.04
    wheel_ratio: float = 0.995
    base_scale: float = 0.97
    over_rotation: float = 0.08
    over_rotation_sd: float = 0.04
    recover_m: float = 0.25
    slip_m: float = 0.004
    """Scale of a wheel's slip per square root of metre rolled."""
    slip_dof: float = 3.0
    spin_slip_rad: float = math.radians(2.5)
    spin_slip_dof: float = 2.5
    weave_rad: float = math.radians(3.0)
    weave_m: float = 0.6
    mark_miss_p: float = 0.06
    mark_miscount_p: float = 0.05
    mark_false_p: float = 0.01

    def drive(
        self, geometry: Geometry, track: Track, rng: np.random.Generator, profile: RobotProfile
    ) -> tuple[FloatArray, Track]:
        """One directed path from its departure crossroad: ``(samples, track after)``.

        Raises:
            ValueError: the geometry has fewer than two distinct points.
        """
        runs = _Runs.of(geometry)
        heading = runs.headings_rad[0] if track.heading_rad is None else track.heading_rad
        first = 0.0 if track.heading_rad is None else _wrap(runs.headings_rad[0] - heading)
        line = heading + first + (runs.headings_rad - runs.headings_rad[0])
        turns = np.diff(np.concatenate([[heading], line]))  # the nominal spin before each run
        over = np.maximum(rng.normal(self.over_rotation, self.over_rotation_sd, turns.size), 0.0)
        spin_slip = (
            rng.standard_t(self.spin_slip_dof, turns.size)
            * self.spin_slip_rad
            * (np.abs(turns) / (0.5 * math.pi))
        )
        phase = float(rng.uniform(0.0, 2 * math.pi))
        ds, dth, slip = self._motion(runs, line, over * turns, spin_slip, heading, phase, profile)
        samples, counted = self._odometry(ds, dth, slip, track, rng, profile)
        # The true heading it stopped with: where the next spot turn starts from.
        return samples, Track(
            counted.pose,
            counted.t_s,
            heading + float(np.sum(dth)),
            counted.left_residual,
            counted.right_residual,
        )

    def _motion(
        self,
        runs: _Runs,
        line: FloatArray,
        overshoot: FloatArray,
        spin_slip: FloatArray,
        heading: float,
        phase: float,
        profile: RobotProfile,
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Per time step: the distance rolled, the true heading change, and the spin slip
        (heading the encoders see and the robot does not)."""
        dt = profile.odometry.sample_period_s
        speed = profile.controller.follow_speed_mm_s / 1000.0
        spin_rate = (profile.controller.turn_speed_mm_s / 1000.0) / (
            0.5 * profile.odometry.wheel_base_m * self.base_scale
        )
        ds_parts: list[FloatArray] = []
        dth_parts: list[FloatArray] = []
        slip_parts: list[FloatArray] = []
        travelled = 0.0
        now = heading
        for i, length in enumerate(runs.lengths_m):
            start = line[i] + overshoot[i] + self._weave(travelled, phase)
            spin = start - now
            n_spin = math.ceil(abs(spin) / spin_rate / dt) if abs(spin) > 1e-9 else 0
            n_run = max(1, math.ceil(length / speed / dt))
            s = (np.arange(1, n_run + 1) / n_run) * length
            along = (
                line[i]
                + overshoot[i] * np.exp(-s / self.recover_m)
                + self._weave(travelled + s, phase)
            )
            ds_parts += [np.zeros(n_spin), np.full(n_run, length / n_run)]
            dth_parts += [np.full(n_spin, spin / max(n_spin, 1)), np.diff(np.r_[start, along])]
            slip_parts += [np.full(n_spin, spin_slip[i] / max(n_spin, 1)), np.zeros(n_run)]
            travelled += length
            now = float(along[-1])
        return np.concatenate(ds_parts), np.concatenate(dth_parts), np.concatenate(slip_parts)

    def _weave(self, s_m: FloatArray | float, phase: float) -> FloatArray:
        return np.asarray(
            self.weave_rad * np.sin(2 * math.pi * np.asarray(s_m) / self.weave_m + phase)
        )

    def _odometry(
        self,
        ds: FloatArray,
        dth: FloatArray,
        spin_slip: FloatArray,
        track: Track,
        rng: np.random.Generator,
        profile: RobotProfile,
    ) -> tuple[FloatArray, Track]:
        """The encoders' view of the motion, as odometry samples continuing ``track``
        (the returned track has the pose, clock and count fractions; no heading)."""
        odo = profile.odometry
        half_true = 0.5 * odo.wheel_base_m * self.base_scale
        right, left = ds + dth * half_true, ds - dth * half_true
        gain_right = self.wheel_scale * 2 * self.wheel_ratio / (1 + self.wheel_ratio)
        gain_left = self.wheel_scale * 2 / (1 + self.wheel_ratio)
        # A normal scale mixture: the segment's slip is Student-t, each step's normal.
        patch = math.sqrt(self.slip_dof / rng.chisquare(self.slip_dof))
        noise = rng.standard_normal((2, ds.size)) * (self.slip_m * patch)
        seen_right = right * gain_right + noise[0] * np.sqrt(np.abs(right))
        seen_left = left * gain_left + noise[1] * np.sqrt(np.abs(left))
        seen_right += spin_slip * (0.5 * odo.wheel_base_m)
        seen_left -= spin_slip * (0.5 * odo.wheel_base_m)
        per_count = odo.distance_per_count_m
        cum_right = np.concatenate(
            [[track.right_residual], track.right_residual + np.cumsum(seen_right) / per_count]
        )
        cum_left = np.concatenate(
            [[track.left_residual], track.left_residual + np.cumsum(seen_left) / per_count]
        )
        counts_right, counts_left = np.floor(cum_right), np.floor(cum_left)
        times = track.t_s + odo.sample_period_s * np.arange(ds.size + 1)
        samples = samples_from_counts(
            times, counts_left.astype(np.int64), counts_right.astype(np.int64), odo, track.pose
        )
        last = samples[-1]
        after = Track(
            pose=Pose(float(last[1]), float(last[2]), float(last[3])),
            t_s=float(last[0]),
            left_residual=float(cum_left[-1] - counts_left[-1]),
            right_residual=float(cum_right[-1] - counts_right[-1]),
        )
        return samples, after

    def read_stripes(self, true_count: int, rng: np.random.Generator, profile: RobotProfile) -> int:
        """Read with this floor's own rates (worn tape, dust), the geometry the profile's."""
        rates = replace(
            profile.marks,
            miss_p=self.mark_miss_p,
            miscount_p=self.mark_miscount_p,
            false_p=self.mark_false_p,
        )
        return read_stripes(true_count, rates, rng)

    def drive_batch(
        self,
        geometry: Geometry,
        tracks: Tracks,
        rngs: Sequence[np.random.Generator],
        profile: RobotProfile,
    ) -> DriveBatch:
        """K drives, row k exactly :meth:`drive` with ``rngs[k]``."""
        driven = [self.drive(geometry, tracks.track(k), rng, profile) for k, rng in enumerate(rngs)]
        return DriveBatch(tuple(s for s, _ in driven), Tracks.of([t for _, t in driven]))

"""The odometry noise model: a reference polyline ▶ the noisy odometry a robot would log.

One model for every simulation in the project (the localization benchmarks and the
topological simulator). The robot follows the taped line, so its *true* motion is the
directed path's reference geometry: straight runs, and spot rotations at the polyline's
corners and at the crossroad where the segment starts. The *odometry* sees that motion
through the wheel encoders, with (shared/LOCALIZATION.md, "Odometry noise"):

- systematic errors (Borenstein and Feng's UMBmark): the wheel-diameter ratio
  ``E_d = D_right / D_left`` and the wheel-base error ``E_b = L_true / L_nominal``;
- random per-wheel slip, a variance growing with the distance the wheel rolls,
  ``sigma^2 = k |ds|``;
- slip in every spot rotation, the turn at a crossroad and the tape's corners (its
  standard deviation scales with the size of the turn: none for straight on,
  ``turn_slip`` for 90 degrees, twice that for a U-turn);
- a heading offset when the line is re-acquired after leaving a crossroad (the robot
  really drives a few degrees off the line), decaying exponentially with distance;
- optional: slip bursts (a bump or a dusty patch spoils a segment's heading at one
  point), and a floor scale (carpet makes the wheels over-count distance by 3-10 %);
- encoder quantization (the profile's distance per count, fractions carried over);
- Euler integration (paper eq. 3-5, the same function the real odometry uses).

Defaults are calibrated so the paper's six-path tour on maps/paper.yaml (a1 e2 b2 f2 c2
d2, 22.2 m) ends about 0.6 m from where odometry thinks it is, on average, the paper's
Fig. 7 figure; benchmarks/bench_localize_drift.py measures it.

Pure and seeded: :func:`drive_segment` takes a ``numpy.random.Generator`` and returns new
values; the same seed gives the same samples. It is vectorised over the samples of a
segment (one pass of numpy per quantity), fast enough for Monte Carlo runs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import numpy.typing as npt

from roomba_dsl.localize.odometry import Pose, integrate_wheel_travel
from roomba_dsl.localize.profile import RobotProfile

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class NoiseModel:
    """Odometry error parameters; the defaults are the calibrated Roomba-on-tape scenario."""

    wheel_diameter_ratio: float = 1.003
    """E_d = D_right / D_left (1 is perfect)."""
    wheel_base_ratio: float = 1.01
    """E_b = true wheel base / the profile's (1 is perfect); odometry over-turns by E_b."""
    slip_variance_m: float = 9.0e-6
    """k: per-wheel variance of the travelled distance per metre rolled, (0.003 m^0.5)^2."""
    turn_slip_rad: float = math.radians(3.4)
    """Standard deviation of the odometry heading error of a 90-degree spot rotation
    (crossroad turns and the tape's corners); calibrated for the 0.6 m tour drift."""
    reacquire_heading_rad: float = math.radians(4.0)
    """Standard deviation of the true heading offset when leaving a crossroad."""
    reacquire_decay_m: float = 0.15
    """Distance over which the line follower removes that offset (e-folding)."""
    burst_p: float = 0.0
    """Probability that a segment suffers one slip burst (a bump, a patch of dust) at a
    random step: an odometry heading error the line follower does not see."""
    burst_rad: float = math.radians(15.0)
    """Standard deviation of a burst's heading error."""
    floor_scale: float = 1.0
    """Odometry distance / true distance from the floor (carpet: 1.03-1.10)."""
    step_m: float = 0.02
    """Simulation step along the line; the samples come this far apart."""
    quantize: bool = True
    """Round wheel travel to whole encoder counts."""

    @classmethod
    def noiseless(cls) -> NoiseModel:
        """Perfect odometry (still sampled every ``step_m``): for tests and references."""
        return cls(
            wheel_diameter_ratio=1.0,
            wheel_base_ratio=1.0,
            slip_variance_m=0.0,
            turn_slip_rad=0.0,
            reacquire_heading_rad=0.0,
            burst_p=0.0,
            quantize=False,
        )


DEFAULT_NOISE = NoiseModel()
"""The calibrated default scenario (0.6 m drift over the paper's tour)."""


@dataclass(frozen=True, slots=True)
class Track:
    """What carries over from one segment to the next.

    Attributes:
        pose: the odometry pose (where the robot believes it is).
        t_s: the clock.
        heading_rad: the robot's true heading when it stopped (the arrival heading of the
            last path), or None before the first segment (the robot starts facing it).
        left_residual, right_residual: encoder count fractions not yet counted.
    """

    pose: Pose
    t_s: float = 0.0
    heading_rad: float | None = None
    left_residual: float = 0.0
    right_residual: float = 0.0


def _wrap(angle: FloatArray | float) -> FloatArray:
    return np.asarray((np.asarray(angle) + math.pi) % (2 * math.pi) - math.pi, dtype=float)


@dataclass(frozen=True, eq=False)
class Course:
    """A reference polyline cut into simulation steps: the deterministic part of a drive.

    Step layout: one spot rotation before each straight run of the polyline (the first
    is the turn at the crossroad, filled in per drive), then the run in equal steps.
    Built by :func:`prepare_course` and cached per (geometry, model, profile), since a
    simulator drives the same directed paths over and over.
    """

    ds: FloatArray
    """(N,) true distance of each step along the line (0 on rotation steps)."""
    dth: FloatArray
    """(N,) true heading change of each step (the corners; 0 at step 0)."""
    rot_at: npt.NDArray[np.intp]
    """(R,) indices of the rotation steps; ``rot_at[0] == 0``."""
    rot_weight: FloatArray
    """(R,) size of each rotation in quarter turns (step 0 filled in per drive)."""
    decay_step: FloatArray
    """(N,) per-step share of the re-acquisition offset the line follower removes."""
    t_rel_s: FloatArray
    """(N + 1,) time since the start of the drive, without the first spot turn."""
    first_heading_rad: float
    last_heading_rad: float


def prepare_course(geometry: npt.ArrayLike, model: NoiseModel, profile: RobotProfile) -> Course:
    """Cut a reference polyline into steps (see :class:`Course`).

    Raises:
        ValueError: the geometry has fewer than two distinct points.
    """
    points = np.asarray(geometry, dtype=float).reshape(-1, 2)
    seg = np.diff(points, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    keep = seg_len > 1e-9
    seg, seg_len = seg[keep], seg_len[keep]
    if seg.shape[0] == 0:
        raise ValueError("a segment's geometry needs two distinct points")
    headings = np.arctan2(seg[:, 1], seg[:, 0])
    rotations = np.concatenate([[0.0], _wrap(np.diff(headings))])
    runs = np.maximum(1, np.ceil(seg_len / model.step_m).astype(np.intp))
    per_run = 1 + runs
    rot_at = (np.cumsum(per_run) - per_run).astype(np.intp)
    ds = np.repeat(seg_len / runs, per_run)
    ds[rot_at] = 0.0
    dth = np.zeros(int(per_run.sum()))
    dth[rot_at] = rotations
    travelled = np.concatenate([[0.0], np.cumsum(ds)])
    decay = np.exp(-travelled / model.reacquire_decay_m)
    half_base = 0.5 * profile.odometry.wheel_base_m
    dt = ds / (profile.controller.follow_speed_mm_s / 1000.0) + np.abs(dth) * half_base / (
        profile.controller.turn_speed_mm_s / 1000.0
    )
    return Course(
        ds=ds,
        dth=dth,
        rot_at=rot_at,
        rot_weight=np.abs(rotations) / (0.5 * math.pi),
        decay_step=decay[:-1] - decay[1:],
        t_rel_s=np.concatenate([[0.0], np.cumsum(dt)]),
        first_heading_rad=float(headings[0]),
        last_heading_rad=float(headings[-1]),
    )


@lru_cache(maxsize=65536)
def _cached_course(
    geometry: tuple[tuple[float, float], ...], model: NoiseModel, profile: RobotProfile
) -> Course:
    return prepare_course(geometry, model, profile)


def drive_segment(
    geometry: Sequence[tuple[float, float]] | npt.ArrayLike | Course,
    track: Track,
    rng: np.random.Generator,
    profile: RobotProfile,
    model: NoiseModel = DEFAULT_NOISE,
) -> tuple[FloatArray, Track]:
    """Drive one directed path (from its departure crossroad) and return its odometry.

    Args:
        geometry: the directed path's reference polyline ``(k, 2)`` in metres (a
            ``DirectedPath.geometry`` tuple is prepared once and cached), or a
            :class:`Course` from :func:`prepare_course` with the same model and profile.
        track: the state left by the previous segment (see :class:`Track`).
        rng: the random source (seeded by the caller).
        profile: wheel base, distance per count, speeds.
        model: the noise parameters.
    Returns:
        ``(samples, track)``: samples ``(n, 4)`` of ``t, x, y, phi`` from the pose at the
        crossroad (before the spot turn) to the arrival, continuing ``track.pose``; and
        the track for the next segment.
    Raises:
        ValueError: the geometry has fewer than two distinct points.
    """
    if isinstance(geometry, Course):
        course = geometry
    elif isinstance(geometry, tuple):
        course = _cached_course(geometry, model, profile)
    else:
        course = prepare_course(geometry, model, profile)
    n = course.ds.shape[0]
    rotations = course.rot_at.shape[0]
    first_turn = 0.0
    if track.heading_rad is not None:
        first_turn = float(_wrap(course.first_heading_rad - track.heading_rad))
    normal = rng.standard_normal(2 * n + rotations + 1)

    # The line follower leaves the crossroad `offset` off the line and steers back.
    offset = model.reacquire_heading_rad * float(normal[-1])
    dth = course.dth - offset * course.decay_step
    dth[0] += first_turn + offset

    odo = profile.odometry
    half_base = 0.5 * odo.wheel_base_m
    # True wheel travel: row 0 right, row 1 left (the true wheel base turns the robot).
    turn = dth * (half_base * model.wheel_base_ratio)
    wheels = np.empty((2, n))
    np.add(course.ds, turn, out=wheels[0])
    np.subtract(course.ds, turn, out=wheels[1])
    # Encoders assume the nominal (mean) diameter: D_r = 2 E_d / (E_d + 1) D, D_l = 2 / (E_d + 1) D.
    e_d = model.wheel_diameter_ratio
    gain = np.array([[(e_d + 1.0) / (2.0 * e_d)], [(e_d + 1.0) / 2.0]]) * model.floor_scale
    measured = wheels * gain
    if model.slip_variance_m > 0:
        spread = np.abs(wheels)
        spread *= model.slip_variance_m
        np.sqrt(spread, out=spread)
        spread *= normal[: 2 * n].reshape(2, n)
        measured += spread
    if model.turn_slip_rad > 0:
        # Every spot rotation (the crossroad turn and the tape's corners) slips in
        # proportion to its size: a quarter turn by turn_slip_rad (one sigma).
        slip = course.rot_weight * normal[2 * n : 2 * n + rotations]
        slip[0] = abs(first_turn) / (0.5 * math.pi) * normal[2 * n]
        slip *= model.turn_slip_rad * half_base
        measured[0, course.rot_at] += slip
        measured[1, course.rot_at] -= slip

    if model.burst_p > 0 and rng.random() < model.burst_p:
        at = int(rng.integers(n))
        slip = model.burst_rad * half_base * float(rng.standard_normal())
        measured[0, at] += slip
        measured[1, at] -= slip

    residual = (track.right_residual, track.left_residual)
    if model.quantize:
        measured, residual = _quantize(measured, odo.distance_per_count_m, residual)

    samples = np.empty((n + 1, 4))
    samples[:, 1:] = integrate_wheel_travel(measured[1], measured[0], odo.wheel_base_m, track.pose)
    samples[:, 0] = course.t_rel_s + track.t_s
    samples[1:, 0] += abs(first_turn) * half_base / (profile.controller.turn_speed_mm_s / 1000.0)
    end = samples[-1]
    new_track = Track(
        pose=Pose(float(end[1]), float(end[2]), float(end[3])),
        t_s=float(end[0]),
        heading_rad=course.last_heading_rad,
        left_residual=residual[1],
        right_residual=residual[0],
    )
    return samples, new_track


def _quantize(
    travel: FloatArray, per_count: float, residual: tuple[float, float]
) -> tuple[FloatArray, tuple[float, float]]:
    """Whole encoder counts per step for each wheel (rows), carrying the fractions.

    Returns the counted travel in metres and the fractions left over for the next drive.
    """
    cumulative = np.cumsum(travel, axis=1)
    cumulative *= 1.0 / per_count
    cumulative += np.array(residual)[:, None]
    counted = np.floor(cumulative)
    steps = counted.copy()
    steps[:, 1:] -= counted[:, :-1]
    steps *= per_count
    left_over = cumulative[:, -1] - counted[:, -1]
    return steps, (float(left_over[0]), float(left_over[1]))

"""The odometry noise model: a reference polyline ▶ the noisy odometry a robot would log.

One model for every simulation in the project (the localization benchmarks and the
topological simulator). The robot follows the taped line, so its *true* motion is the
directed path's reference geometry: straight runs, and spot rotations at the polyline's
corners and at the crossroad where the segment starts. The *odometry* sees that motion
through the wheel encoders, with (docs/localization.md, "The odometry noise model"):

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
from functools import cached_property, lru_cache

import numpy as np
import numpy.typing as npt

from roomba_dsl.localize.odometry import Pose, integrate_wheel_travel_batch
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
    gain: FloatArray
    """(2, 1) what the encoders count per metre a wheel really rolls, right then left
    (the model's wheel-diameter ratio and floor scale)."""

    @cached_property
    def noise_width(self) -> int:
        """How many standard normals a drive of it draws (:class:`NoiseDraws`). Kept: every
        trial asks it at every crossroad."""
        return int(2 * self.ds.shape[0] + self.rot_at.shape[0] + 1)

    @cached_property
    def kind(self) -> tuple[int, bytes]:
        """Courses of one kind (as many steps, rotations at the same steps) stack
        (:meth:`stack`) and drive together. Kept: the lock step asks it of every trial
        at every crossroad."""
        return self.ds.shape[-1], self.rot_at.tobytes()

    @classmethod
    def stack(cls, courses: Sequence[Course]) -> StackedCourse:
        """K courses of one :attr:`kind` (and one noise model), one row each; one row
        that broadcasts over K when they are all the same course (a group that drives
        one path: the drive reads one row of it, not K copies)."""
        first = courses[0]
        if all(c is first for c in courses):
            return StackedCourse(
                first.ds[None],
                first.dth[None],
                first.rot_at,
                first.rot_weight[None],
                first.decay_step[None],
                first.t_rel_s[None],
                np.array([first.first_heading_rad]),
                np.array([first.last_heading_rad]),
                first.gain,
            )
        # Many rows drive few courses (the same path, over and over): each distinct
        # course is stacked once and its rows picked (a copy; the same numbers).
        slot: dict[int, int] = {}
        picks = [slot.setdefault(id(c), len(slot)) for c in courses]
        distinct = list({id(c): c for c in courses}.values())
        take = None if len(distinct) == len(courses) else np.array(picks)

        def rows(values: list[FloatArray]) -> FloatArray:
            stacked = np.array(values)
            return stacked if take is None else stacked[take]

        return StackedCourse(
            rows([c.ds for c in distinct]),
            rows([c.dth for c in distinct]),
            first.rot_at,
            rows([c.rot_weight for c in distinct]),
            rows([c.decay_step for c in distinct]),
            rows([c.t_rel_s for c in distinct]),
            rows([np.array(c.first_heading_rad) for c in distinct]),
            rows([np.array(c.last_heading_rad) for c in distinct]),
            first.gain,
        )

    @classmethod
    def ragged(cls, courses: Sequence[Course]) -> StackedCourse:
        """K courses of any kinds (one noise model), one row each, padded to the
        longest: steps of no length and no turn, rotations of no size on a spare
        column past the end (:attr:`StackedCourse.steps` keeps each row's own count).
        A row drives as it does alone: every operation of :func:`drive_courses` works
        along the row and only sums from its start (a running sum), which steps of
        nothing do not change."""
        distinct = list({id(c): c for c in courses}.values())
        slot = {id(c): i for i, c in enumerate(distinct)}
        take = np.array([slot[id(c)] for c in courses])
        n = np.array([c.ds.shape[0] for c in distinct])
        r = np.array([c.rot_at.shape[0] for c in distinct])
        longest, turns = int(n.max()), int(r.max())
        # Each row's own values, then the padding: one scatter per field (the rows in
        # order, as the mask's True entries are), not a loop over the rows.
        own = np.arange(longest)[None] < n[:, None]
        ds, dth, decay = (np.zeros((len(distinct), longest)) for _ in range(3))
        ds[own] = np.concatenate([c.ds for c in distinct])
        dth[own] = np.concatenate([c.dth for c in distinct])
        decay[own] = np.concatenate([c.decay_step for c in distinct])
        ends = np.array([c.t_rel_s[-1] for c in distinct])
        t_rel = np.repeat(ends[:, None], longest + 1, axis=1)
        t_rel[np.arange(longest + 1)[None] <= n[:, None]] = np.concatenate(
            [c.t_rel_s for c in distinct]
        )
        turned = np.arange(turns)[None] < r[:, None]
        rot_at = np.full((len(distinct), turns), longest, dtype=np.intp)
        rot_weight = np.zeros((len(distinct), turns))
        rot_at[turned] = np.concatenate([c.rot_at for c in distinct])
        rot_weight[turned] = np.concatenate([c.rot_weight for c in distinct])
        return StackedCourse(
            ds[take],
            dth[take],
            rot_at[take],
            rot_weight[take],
            decay[take],
            t_rel[take],
            np.array([c.first_heading_rad for c in distinct])[take],
            np.array([c.last_heading_rad for c in distinct])[take],
            courses[0].gain,
            steps=n[take],
            turns=r[take],
        )


@dataclass(frozen=True, eq=False)
class StackedCourse:
    """K courses as ``(K, ...)`` rows (see :class:`Course`; ``(1, ...)`` where all K are
    one): what :func:`drive_courses` drives when the trials drive different paths. Of
    one kind (:meth:`Course.stack`), or of several, padded (:meth:`Course.ragged`: then
    ``rot_at`` is ``(K, R)``, one row each, and :attr:`steps` and :attr:`turns` are
    set)."""

    ds: FloatArray
    dth: FloatArray
    rot_at: npt.NDArray[np.intp]
    rot_weight: FloatArray
    decay_step: FloatArray
    t_rel_s: FloatArray
    first_heading_rad: FloatArray
    last_heading_rad: FloatArray
    gain: FloatArray
    steps: npt.NDArray[np.intp] | None = None
    """Padded rows: each row's own number of steps N (its samples: N + 1)."""
    turns: npt.NDArray[np.intp] | None = None
    """Padded rows: each row's own number of rotations R."""

    def noise_columns(self, normal: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Each row's draws (:class:`NoiseDraws`) as the drive reads them: per-wheel slip
        ``(K, 2, N)``, rotation slip ``(K, R)``, the re-acquisition offset ``(K,)``;
        padding reads zeros (the spare last column of ragged draws)."""
        if self.steps is None or self.turns is None:
            return _noise_columns(normal, self.ds.shape[-1], self.rot_at.shape[0])
        count, n = self.ds.shape
        zero = normal.shape[1] - 1
        steps, turns = self.steps[:, None], self.turns[:, None]
        j = np.arange(n)[None]
        valid = j < steps
        at = np.concatenate([np.where(valid, j, zero), np.where(valid, j + steps, zero)], axis=1)
        r = np.arange(self.rot_at.shape[1])[None]
        rot = np.where(r < turns, 2 * steps + r, zero)
        rows = np.arange(count)[:, None]
        return (
            normal[rows, at].reshape(count, 2, n),
            normal[rows, rot],
            normal[rows[:, 0], 2 * self.steps + self.turns],
        )


def _noise_columns(
    normal: FloatArray, steps: int, rotations: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:meth:`StackedCourse.noise_columns` of rows of one kind: views of ``normal``."""
    count = normal.shape[0]
    return (
        normal[:, : 2 * steps].reshape(count, 2, steps),
        normal[:, 2 * steps : 2 * steps + rotations],
        normal[:, -1],
    )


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
    # Encoders assume the nominal (mean) diameter: D_r = 2 E_d / (E_d + 1) D, D_l = 2 / (E_d + 1) D.
    e_d = model.wheel_diameter_ratio
    gain = np.array([[(e_d + 1.0) / (2.0 * e_d)], [(e_d + 1.0) / 2.0]]) * model.floor_scale
    return Course(
        ds=ds,
        dth=dth,
        rot_at=rot_at,
        rot_weight=np.abs(rotations) / (0.5 * math.pi),
        decay_step=decay[:-1] - decay[1:],
        t_rel_s=np.concatenate([[0.0], np.cumsum(dt)]),
        first_heading_rad=float(headings[0]),
        last_heading_rad=float(headings[-1]),
        gain=gain,
    )


@lru_cache(maxsize=65536)
def _cached_course(
    geometry: tuple[tuple[float, float], ...], model: NoiseModel, profile: RobotProfile
) -> Course:
    return prepare_course(geometry, model, profile)


def course_for(
    geometry: Sequence[tuple[float, float]] | npt.ArrayLike | Course,
    profile: RobotProfile,
    model: NoiseModel = DEFAULT_NOISE,
) -> Course:
    """The :class:`Course` of a geometry: as given, cached for a ``DirectedPath.geometry``
    tuple (a simulator drives the same paths over and over), else prepared.

    Raises:
        ValueError: the geometry has fewer than two distinct points.
    """
    if isinstance(geometry, Course):
        return geometry
    if isinstance(geometry, tuple):
        return _cached_course(geometry, model, profile)
    return prepare_course(geometry, model, profile)


@dataclass(frozen=True, eq=False)
class Tracks:
    """:class:`Track` of K drives as ``(K,)`` arrays (Monte Carlo trials in lock step).

    ``heading_rad`` is NaN where a track has no heading yet (its first segment).
    """

    x_m: FloatArray
    y_m: FloatArray
    phi_rad: FloatArray
    t_s: FloatArray
    heading_rad: FloatArray
    left_residual: FloatArray
    right_residual: FloatArray

    @classmethod
    def of(cls, tracks: Sequence[Track]) -> Tracks:
        """The tracks as arrays, in order."""
        columns = np.array(
            [
                (
                    t.pose.x_m,
                    t.pose.y_m,
                    t.pose.phi_rad,
                    t.t_s,
                    math.nan if t.heading_rad is None else t.heading_rad,
                    t.left_residual,
                    t.right_residual,
                )
                for t in tracks
            ],
            dtype=float,
        ).T.copy()
        return cls(*columns)

    def track(self, k: int) -> Track:
        """Track ``k`` as a :class:`Track`."""
        heading = float(self.heading_rad[k])
        return Track(
            pose=Pose(float(self.x_m[k]), float(self.y_m[k]), float(self.phi_rad[k])),
            t_s=float(self.t_s[k]),
            heading_rad=None if math.isnan(heading) else heading,
            left_residual=float(self.left_residual[k]),
            right_residual=float(self.right_residual[k]),
        )


@dataclass(frozen=True, eq=False)
class NoiseDraws:
    """The random numbers of K drives of one :class:`Course`, one row per drive.

    Drawn by :func:`draw_noise` from each drive's own generator, in one fixed order, so
    a drive's numbers do not depend on which other drives share the batch.
    """

    normal: FloatArray
    """(K, 2N + R + 1): per-wheel slip (2N), rotation slip (R), re-acquisition offset (1)."""
    burst_at: npt.NDArray[np.intp]
    """(K,) the step a slip burst hits, -1 for none."""
    burst_normal: FloatArray
    """(K,) the burst's standard normal draw (0 where there is none)."""
    bursts: list[int]
    """The rows with a burst (so a batch without one costs nothing for them)."""

    @classmethod
    def empty(cls, course: Course, count: int) -> NoiseDraws:
        """Room for ``count`` drives of ``course``, to fill with :func:`draw_noise`."""
        width = course.noise_width
        return cls(np.empty((count, width)), np.full(count, -1, np.intp), np.zeros(count), [])

    @classmethod
    def ragged(cls, courses: Sequence[Course]) -> NoiseDraws:
        """Room for a drive of each of ``courses`` (:meth:`Course.ragged`): each row as
        wide as its course needs, then a spare column of zeros the padding reads."""
        count = len(courses)
        normal = np.empty((count, max(c.noise_width for c in courses) + 1))
        normal[:, -1] = 0.0
        return cls(normal, np.full(count, -1, np.intp), np.zeros(count), [])


def draw_noise(
    draws: NoiseDraws, row: int, course: Course, rng: np.random.Generator, model: NoiseModel
) -> None:
    """Fill row ``row`` of ``draws`` from ``rng``: the one order every drive draws in."""
    rng.standard_normal(out=draws.normal[row, : course.noise_width])
    if model.burst_p > 0 and rng.random() < model.burst_p:
        draws.burst_at[row] = int(rng.integers(course.ds.shape[0]))
        draws.burst_normal[row] = float(rng.standard_normal())
        draws.bursts.append(row)


def drive_segment(
    geometry: Sequence[tuple[float, float]] | npt.ArrayLike | Course,
    track: Track,
    rng: np.random.Generator,
    profile: RobotProfile,
    model: NoiseModel = DEFAULT_NOISE,
) -> tuple[FloatArray, Track]:
    """Drive one directed path (from its departure crossroad) and return its odometry.

    The single-drive form of :func:`drive_courses` (K = 1), so both give the same
    numbers for the same generator.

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
    course = course_for(geometry, profile, model)
    draws = NoiseDraws.empty(course, 1)
    draw_noise(draws, 0, course, rng, model)
    drives = drive_courses(course, Tracks.of((track,)), draws, profile, model)
    return drives.samples(0), drives.tracks.track(0)


@dataclass(frozen=True, eq=False)
class Drives:
    """The odometry of K drives of one course: ``(K, n)`` arrays, one drive per row."""

    t_s: FloatArray
    x_m: FloatArray
    y_m: FloatArray
    phi_rad: FloatArray
    tracks: Tracks
    """Where each drive leaves its track, for the next segment."""
    steps: npt.NDArray[np.intp] | None = None
    """Padded rows (:meth:`Course.ragged`): each drive's steps N; its samples are the
    first N + 1 of its row, the rest repeat its last."""

    def samples(self, k: int) -> FloatArray:
        """Drive ``k`` as :func:`drive_segment` returns it: ``(n, 4)`` rows ``t, x, y, phi``."""
        count = self.t_s.shape[1] if self.steps is None else int(self.steps[k]) + 1
        out = np.empty((count, 4))
        for column, values in enumerate((self.t_s, self.x_m, self.y_m, self.phi_rad)):
            out[:, column] = values[k, :count]
        return out


def drive_courses(
    course: Course | StackedCourse,
    tracks: Tracks,
    draws: NoiseDraws,
    profile: RobotProfile,
    model: NoiseModel = DEFAULT_NOISE,
) -> Drives:
    """Drive K robots along one course (or one row each of a stacked course) at once,
    each with its own track and draws.

    Every operation works along a drive's row, so drive k is bit for bit what it gives
    alone (:func:`drive_segment` is this with K = 1), whichever courses the other rows
    drive.
    """
    n = course.ds.shape[-1]
    count = draws.normal.shape[0]
    steps = course.steps if isinstance(course, StackedCourse) else None
    ragged = steps is not None
    if isinstance(course, StackedCourse):
        wheel_normal, rotation_normal, offset_normal = course.noise_columns(draws.normal)
    else:
        wheel_normal, rotation_normal, offset_normal = _noise_columns(
            draws.normal, n, course.rot_at.shape[0]
        )
    # The spot turn at the crossroad, from the heading the robot arrived with (none
    # before the first segment: NaN there, the robot already faces the path).
    heading = tracks.heading_rad
    first_turn = _wrap(course.first_heading_rad - heading)
    first_turn[np.isnan(heading)] = 0.0

    # The line follower leaves the crossroad `offset` off the line and steers back.
    offset = model.reacquire_heading_rad * offset_normal
    dth = offset[:, None] * course.decay_step
    np.subtract(course.dth, dth, out=dth)
    dth[:, 0] += first_turn + offset

    odo = profile.odometry
    half_base = 0.5 * odo.wheel_base_m
    # True wheel travel: row 0 right, row 1 left (the true wheel base turns the robot).
    # Padded rows have a spare last column, where their padding rotations land.
    dth *= half_base * model.wheel_base_ratio
    wheels = np.empty((count, 2, n + ragged))
    np.add(course.ds, dth, out=wheels[:, 0, :n])
    np.subtract(course.ds, dth, out=wheels[:, 1, :n])
    if ragged:
        wheels[:, :, n] = 0.0
    measured = wheels * course.gain
    if model.slip_variance_m > 0:
        spread = np.abs(wheels[:, :, :n], out=wheels[:, :, :n])
        spread *= model.slip_variance_m
        np.sqrt(spread, out=spread)
        spread *= wheel_normal
        measured[:, :, :n] += spread
    if model.turn_slip_rad > 0:
        # Every spot rotation (the crossroad turn and the tape's corners) slips in
        # proportion to its size: a quarter turn by turn_slip_rad (one sigma).
        slip = course.rot_weight * rotation_normal
        slip[:, 0] = np.abs(first_turn) / (0.5 * math.pi) * rotation_normal[:, 0]
        slip *= model.turn_slip_rad * half_base
        if ragged:
            rows = np.arange(count)[:, None]
            measured[rows, 0, course.rot_at] += slip
            measured[rows, 1, course.rot_at] -= slip
        else:
            measured[:, 0, course.rot_at] += slip
            measured[:, 1, course.rot_at] -= slip
    if ragged:
        measured = measured[:, :, :n]

    if draws.bursts:
        burst = np.array(draws.bursts)
        at = draws.burst_at[burst]
        slip_b = (model.burst_rad * half_base) * draws.burst_normal[burst]
        measured[burst, 0, at] += slip_b
        measured[burst, 1, at] -= slip_b

    right_res, left_res = tracks.right_residual, tracks.left_residual
    if model.quantize:
        measured, (right_res, left_res) = _quantize(
            measured, odo.distance_per_count_m, (right_res, left_res)
        )

    x, y, phi = integrate_wheel_travel_batch(
        measured[:, 1], measured[:, 0], odo.wheel_base_m, tracks.x_m, tracks.y_m, tracks.phi_rad
    )
    t = course.t_rel_s + tracks.t_s[:, None]
    t[:, 1:] += (np.abs(first_turn) * half_base / (profile.controller.turn_speed_mm_s / 1000.0))[
        :, None
    ]
    # Where each drive ends: its last sample (padding repeats it).
    end = np.arange(count), steps if steps is not None else np.full(count, n)
    return Drives(
        t_s=t,
        x_m=x,
        y_m=y,
        phi_rad=phi,
        tracks=Tracks(
            x_m=x[end],
            y_m=y[end],
            phi_rad=phi[end],
            t_s=t[end],
            heading_rad=np.full(count, course.last_heading_rad)
            if not ragged
            else np.asarray(course.last_heading_rad, dtype=float).copy(),
            left_residual=left_res,
            right_residual=right_res,
        ),
        steps=steps,
    )


def _quantize(
    travel: FloatArray, per_count: float, residual: tuple[FloatArray, FloatArray]
) -> tuple[FloatArray, tuple[FloatArray, FloatArray]]:
    """Whole encoder counts per step for each wheel, carrying the fractions.

    Args:
        travel: ``(K, 2, n)`` metres per step, wheel rows right then left.
        residual: ``(K,)`` fractions carried in, right and left.
    Returns:
        The counted travel in metres and the fractions left over for the next drive.
    """
    cumulative = np.add.accumulate(travel, axis=-1)  # np.cumsum, without its wrapper
    cumulative *= 1.0 / per_count
    cumulative[:, 0] += residual[0][:, None]
    cumulative[:, 1] += residual[1][:, None]
    counted = np.floor(cumulative)
    steps = np.empty_like(counted)
    steps[..., 0] = counted[..., 0]
    np.subtract(counted[..., 1:], counted[..., :-1], out=steps[..., 1:])
    steps *= per_count
    left_over = cumulative[..., -1] - counted[..., -1]
    return steps, (left_over[:, 0].copy(), left_over[:, 1].copy())

"""A kinematic floor under a Roomba 521: taped lines from a map, wheels, encoders, sensors.

Stage: the physics under the virtual Roomba. Input: a :class:`FloorState`, a
:class:`WheelCommand`, a time step and a seeded ``numpy`` generator; output: the next
:class:`FloorState` (:meth:`Floor.step`) or what the sensors read there
(:meth:`Floor.sense`). Both are pure: the floor is frozen, the state is a value, every
random draw comes from the generator passed in, so a seed replays a run exactly.

The model (units in names; robot frame x forward, y left):
- **Tape**: every path's reference polyline, ``tape_width_m`` wide. A bottom IR
  sensor sees a spot of radius ``sensor_spot_m``; its cliff signal blends
  ``floor_signal`` and ``tape_signal`` by how much of the spot is on tape, plus
  Gaussian noise, clipped to 0..4095. Its binary cliff bit is set below
  ``cliff_threshold``: a dark line reads like a cliff (shared/OI.md).
- **Wheels**: commanded speeds are whole mm/s within +-500 (the OI's resolution);
  the encoders count the wheel's rotation in the commanded direction (not
  quadrature) at the robot profile's distance per count (0.444565 mm on a Roomba
  521); the floor moves the robot by that travel scaled per wheel (``wheel_scale``,
  UMBmark's E_d, and ``floor_scale`` for carpet) plus slip noise with variance
  ``slip_k_m**2 * |travel_m|``, on a wheel base ``wheel_base_scale`` times the
  profile's (235 mm on a 521; E_b).
- **Tape marks**: the map's marks (:func:`mark_stripes`), each stripe a strip of tape
  across the line, as the robot profile's ``marks`` section lays them.
- **Obstacles**: discs; the robot (a 0.17 m disc) cannot enter one (it is pushed back
  out while its wheels keep turning), the bumper reports contact in front, and the
  six light bumper sensors see a disc within ``light_range_m`` along their rays.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from types import MappingProxyType

import numpy as np

from roomba_dsl.errors import UsageError
from roomba_dsl.localize.profile import OdometryParams, packaged_profile
from roomba_dsl.map.model import DEFAULT_STRIPES, Branch, Map, Point, StripeLayout
from roomba_dsl.robot.oi import BumpsWheelDrops, LightBumper, clamp_speed

ROBOT_RADIUS_M = 0.17
"""The Roomba 521's body is a disc about 0.34 m across."""

CLIFF_SENSORS_M: tuple[Point, ...] = ((0.09, 0.13), (0.155, 0.035), (0.155, -0.035), (0.09, -0.13))
"""Bottom IR sensors (left, front left, front right, right) in the robot frame.

The front pair straddles a 5 cm tape with a centimetre to spare on each side, so
that, centred, neither sees it; the side pair lies on a crossing line together."""

LIGHT_BUMPER_DEG = (65.0, 38.0, 12.0, -12.0, -38.0, -65.0)
"""Directions of the six light bumper sensors (left ... right), degrees from forward."""

_FULL_SCALE = 4095


@dataclass(frozen=True, slots=True)
class FloorParams:
    """The floor's and the robot's physical parameters; defaults are plausible."""

    tape_width_m: float = 0.05
    floor_signal: float = 2600.0
    tape_signal: float = 700.0
    signal_noise_sd: float = 40.0
    sensor_spot_m: float = 0.01
    cliff_threshold: int = 1000
    wheel_scale: tuple[float, float] = (1.0, 1.003)
    """Ground travel per wheel travel, left and right (UMBmark E_d = 1.003)."""
    wheel_base_scale: float = 1.01
    """True wheel base over the profile's nominal one (E_b)."""
    floor_scale: float = 1.0
    """Ground travel per wheel travel of this floor (carpet 0.90..0.97)."""
    slip_k_m: float = 0.003
    """Random slip: sigma of a wheel's ground travel is slip_k_m * sqrt(travel / 1 m)."""
    light_range_m: float = 0.15
    light_threshold: int = 300
    mark_length_m: float = 0.2
    """Marks at crossroads with fewer than four branches (see :func:`crossroad_marks`);
    0 lays none."""


@dataclass(frozen=True, slots=True)
class Obstacle:
    """A disc on the floor, present from ``from_s`` until ``until_s`` (simulated time)."""

    x_m: float
    y_m: float
    radius_m: float
    from_s: float = 0.0
    until_s: float = math.inf

    def present(self, time_s: float) -> bool:
        return self.from_s <= time_s < self.until_s


@dataclass(frozen=True, slots=True)
class Pose:
    """Where the robot's centre is and where it faces (radians, counter-clockwise from +x)."""

    x_m: float
    y_m: float
    heading_rad: float


@dataclass(frozen=True, slots=True)
class WheelCommand:
    """Wheel speeds to hold for a step (mm/s)."""

    left_mm_s: int = 0
    right_mm_s: int = 0


@dataclass(frozen=True, slots=True)
class FloorState:
    """Everything that changes as the robot drives.

    ``left_counts`` / ``right_counts`` are the encoders' cumulative rotation in counts,
    unwrapped and fractional; the OI reports them as
    :func:`~roomba_dsl.localize.odometry.encoder_reading` does.
    ``ground_mm`` is how far the centre really moved in the last step (for stasis).
    """

    pose: Pose
    time_s: float = 0.0
    left_counts: float = 0.0
    right_counts: float = 0.0
    lifted: bool = False
    ground_mm: float = 0.0


@dataclass(frozen=True, slots=True)
class Reading:
    """What the sensors see at one state."""

    cliff_signals: tuple[int, int, int, int]
    cliffs: tuple[bool, bool, bool, bool]
    light_signals: tuple[int, int, int, int, int, int]
    light_bumper: LightBumper
    bumps: BumpsWheelDrops


_Segment = tuple[float, float, float, float]


def _packaged_odometry() -> OdometryParams:
    return packaged_profile().odometry


@dataclass(frozen=True, slots=True)
class Floor:
    """The tape and obstacles of one floor, and the robot's nominal wheels on it.

    Build it with :meth:`from_map`. ``odometry`` is the robot profile's wheel base and
    distance per encoder count (by default the packaged Roomba 521's).
    """

    segments: tuple[_Segment, ...]
    obstacles: tuple[Obstacle, ...] = ()
    params: FloorParams = FloorParams()
    odometry: OdometryParams = field(default_factory=_packaged_odometry)
    cell_m: float = 0.25
    stripes: tuple[_Segment, ...] = ()
    """Tape marks: each stripe as the centre line of a strip across the path, the
    stripe's own width (``stripe_half_m`` each side) along it."""
    stripe_half_m: float = 0.0
    _cells: MappingProxyType[tuple[int, int], tuple[int, ...]] = field(
        default_factory=lambda: MappingProxyType({}), repr=False, compare=False
    )
    _stripe_cells: MappingProxyType[tuple[int, int], tuple[int, ...]] = field(
        default_factory=lambda: MappingProxyType({}), repr=False, compare=False
    )

    @classmethod
    def from_lines(
        cls,
        lines: Iterable[Sequence[Point]],
        obstacles: Iterable[Obstacle] = (),
        params: FloorParams = FloorParams(),
        odometry: OdometryParams | None = None,
    ) -> Floor:
        """A floor with tape along each polyline in ``lines``."""
        segments = tuple(
            (a[0], a[1], b[0], b[1])
            for line in lines
            for a, b in itertools.pairwise(line)
            if a != b
        )
        wheels = _packaged_odometry() if odometry is None else odometry
        floor = cls(segments, tuple(obstacles), params, wheels)
        reach = params.tape_width_m / 2 + params.sensor_spot_m
        return replace(floor, _cells=MappingProxyType(floor._index(segments, reach)))

    @classmethod
    def from_map(
        cls,
        world: Map,
        obstacles: Iterable[Obstacle] = (),
        params: FloorParams = FloorParams(),
        odometry: OdometryParams | None = None,
        layout: StripeLayout = DEFAULT_STRIPES,
    ) -> Floor:
        """Tape along every path of ``world`` (its ``x1`` reference geometry), the
        crossroad marks of :func:`crossroad_marks` (``params.mark_length_m`` long), and
        the map's tape marks laid as ``layout`` says (:func:`mark_stripes`)."""
        lines = [world.directed_paths[f"{name}1"].geometry for name in sorted(world.paths)]
        if params.mark_length_m > 0:
            lines.extend(crossroad_marks(world, params.mark_length_m))
        floor = cls.from_lines(lines, obstacles, params, odometry)
        stripes = tuple((a[0], a[1], b[0], b[1]) for a, b in mark_stripes(world, layout))
        if not stripes:
            return floor
        half = layout.stripe_m / 2
        cells = floor._index(stripes, half + params.sensor_spot_m)
        return replace(
            floor, stripes=stripes, stripe_half_m=half, _stripe_cells=MappingProxyType(cells)
        )

    def _index(
        self, segments: Sequence[_Segment], reach: float
    ) -> dict[tuple[int, int], tuple[int, ...]]:
        # A uniform grid: each cell lists the segments within reach of any point in it.
        cells: dict[tuple[int, int], list[int]] = {}
        for i, (x0, y0, x1, y1) in enumerate(segments):
            cx0 = math.floor((min(x0, x1) - reach) / self.cell_m)
            cx1 = math.floor((max(x0, x1) + reach) / self.cell_m)
            cy0 = math.floor((min(y0, y1) - reach) / self.cell_m)
            cy1 = math.floor((max(y0, y1) + reach) / self.cell_m)
            for cx in range(cx0, cx1 + 1):
                for cy in range(cy0, cy1 + 1):
                    cells.setdefault((cx, cy), []).append(i)
        return {k: tuple(v) for k, v in cells.items()}

    # -- kinematics ------------------------------------------------------------

    def step(
        self, state: FloorState, command: WheelCommand, dt_s: float, rng: np.random.Generator
    ) -> FloorState:
        """The state ``dt_s`` later with the wheels held at ``command``.

        Draws two normals from ``rng`` (slip of each wheel), always, so that the
        random sequence does not depend on the path taken.
        """
        p = self.params
        left_mm = clamp_speed(command.left_mm_s) * dt_s
        right_mm = clamp_speed(command.right_mm_s) * dt_s
        slip = rng.normal(size=2).tolist()
        per_count_mm = self.odometry.distance_per_count_mm
        counts_l = state.left_counts + left_mm / per_count_mm
        counts_r = state.right_counts + right_mm / per_count_mm
        if state.lifted:  # wheels spin in the air; the robot stays
            return replace(
                state,
                time_s=state.time_s + dt_s,
                left_counts=counts_l,
                right_counts=counts_r,
                ground_mm=0.0,
            )
        ground_l = left_mm * p.wheel_scale[0] * p.floor_scale
        ground_r = right_mm * p.wheel_scale[1] * p.floor_scale
        ground_l += slip[0] * p.slip_k_m * math.sqrt(abs(left_mm) / 1000.0) * 1000.0
        ground_r += slip[1] * p.slip_k_m * math.sqrt(abs(right_mm) / 1000.0) * 1000.0
        forward_m = (ground_l + ground_r) / 2000.0
        turn_rad = (ground_r - ground_l) / (self.odometry.wheel_base_mm * p.wheel_base_scale)
        pose = state.pose
        mid = pose.heading_rad + turn_rad / 2
        x = pose.x_m + forward_m * math.cos(mid)
        y = pose.y_m + forward_m * math.sin(mid)
        x, y = self._push_out(x, y, state.time_s + dt_s)
        heading = math.remainder(pose.heading_rad + turn_rad, math.tau)
        moved = math.hypot(x - pose.x_m, y - pose.y_m) * 1000.0
        along = (x - pose.x_m) * math.cos(mid) + (y - pose.y_m) * math.sin(mid)
        return FloorState(
            pose=Pose(x, y, heading),
            time_s=state.time_s + dt_s,
            left_counts=counts_l,
            right_counts=counts_r,
            lifted=False,
            ground_mm=math.copysign(moved, along),
        )

    def _push_out(self, x: float, y: float, time_s: float) -> tuple[float, float]:
        for ob in self.obstacles:
            if not ob.present(time_s):
                continue
            dx, dy = x - ob.x_m, y - ob.y_m
            dist = math.hypot(dx, dy)
            least = ROBOT_RADIUS_M + ob.radius_m
            if dist < least:
                if dist < 1e-9:
                    dx, dy, dist = 1.0, 0.0, 1.0
                x = ob.x_m + dx / dist * least
                y = ob.y_m + dy / dist * least
        return x, y

    # -- sensing ---------------------------------------------------------------

    def tape_coverage(self, x_m: float, y_m: float) -> float:
        """How much of a bottom sensor's spot at ``(x_m, y_m)`` lies on tape, 0..1."""
        p = self.params
        key = (math.floor(x_m / self.cell_m), math.floor(y_m / self.cell_m))
        best = math.inf
        for i in self._cells.get(key, ()):
            best = min(best, _distance(x_m, y_m, self.segments[i]))
        edge = p.tape_width_m / 2
        spot = p.sensor_spot_m
        coverage = min(1.0, max(0.0, (edge + spot - best) / (2 * spot)))
        if self.stripes and coverage < 1.0:
            near = math.inf
            for i in self._stripe_cells.get(key, ()):
                near = min(near, _distance(x_m, y_m, self.stripes[i]))
            stripe = (self.stripe_half_m + spot - near) / (2 * spot)
            coverage = min(1.0, max(coverage, stripe))
        return coverage

    def sense(self, state: FloorState, rng: np.random.Generator) -> Reading:
        """The sensors at ``state``; draws ten normals from ``rng`` (4 cliff, 6 light)."""
        p = self.params
        noise = rng.normal(size=10).tolist()
        pose = state.pose
        cos_h, sin_h = math.cos(pose.heading_rad), math.sin(pose.heading_rad)
        signals: list[int] = []
        for i, (fx, fy) in enumerate(CLIFF_SENSORS_M):
            if state.lifted:
                signals.append(0)  # nothing under the sensor: a real cliff
                continue
            wx = pose.x_m + fx * cos_h - fy * sin_h
            wy = pose.y_m + fx * sin_h + fy * cos_h
            c = self.tape_coverage(wx, wy)
            level = p.floor_signal * (1 - c) + p.tape_signal * c + noise[i] * p.signal_noise_sd
            signals.append(_clip(level))
        cliffs = tuple(s < p.cliff_threshold for s in signals)
        present = [ob for ob in self.obstacles if ob.present(state.time_s)]
        light: list[int] = []
        bits = LightBumper(0)
        for i, deg in enumerate(LIGHT_BUMPER_DEG):
            angle = pose.heading_rad + math.radians(deg)
            ox = pose.x_m + ROBOT_RADIUS_M * math.cos(angle)
            oy = pose.y_m + ROBOT_RADIUS_M * math.sin(angle)
            reach = min((_ray_to_disc(ox, oy, angle, ob) for ob in present), default=math.inf)
            level = 0.0
            if reach < p.light_range_m:
                level = _FULL_SCALE * (1 - reach / p.light_range_m) ** 2
            level += abs(noise[4 + i]) * 4  # dark current: a few counts
            value = _clip(level)
            light.append(value)
            if value > p.light_threshold:
                bits |= LightBumper(1 << i)
        bumps = BumpsWheelDrops(0)
        for ob in present:
            dx, dy = ob.x_m - pose.x_m, ob.y_m - pose.y_m
            if math.hypot(dx, dy) > ROBOT_RADIUS_M + ob.radius_m + 0.002:
                continue
            bearing = math.degrees(math.remainder(math.atan2(dy, dx) - pose.heading_rad, math.tau))
            if abs(bearing) >= 90:
                continue  # the bumper covers the front half
            if bearing > -10:
                bumps |= BumpsWheelDrops.BUMP_LEFT
            if bearing < 10:
                bumps |= BumpsWheelDrops.BUMP_RIGHT
        if state.lifted:
            bumps |= BumpsWheelDrops.WHEEL_DROP_LEFT | BumpsWheelDrops.WHEEL_DROP_RIGHT
        return Reading(
            cliff_signals=(signals[0], signals[1], signals[2], signals[3]),
            cliffs=(cliffs[0], cliffs[1], cliffs[2], cliffs[3]),
            light_signals=(light[0], light[1], light[2], light[3], light[4], light[5]),
            light_bumper=bits,
            bumps=bumps,
        )


def crossroad_marks(world: Map, length_m: float) -> list[tuple[Point, Point]]:
    """Short stubs of tape that make every crossroad a crossing for the line follower.

    The paper's controller sees a crossroad where both side sensors cross a line, which
    a 4-way crossing always gives. At a dead end, a bend or a T-junction some arrival
    has no line on one side (or none at all), so a stub ``length_m`` long is taped from
    the crossroad's centre along each branch without a path that lies beside a branch
    with one: a bar across a dead end, two stubs at a bend, one opposite a T's stem.
    This is how a real floor is taped for it (docs/robot.md).
    """
    marks: list[tuple[Point, Point]] = []
    for name, crossroad in world.crossroads.items():
        have = world.crossroad_shape(name).branches
        beside = {b for branch in have for b in branch.beside}
        for branch in (b for b in Branch if b in beside and b not in have):
            ux, uy = branch.unit
            x, y = crossroad.position
            marks.append(((x, y), (x + ux * length_m, y + uy * length_m)))
    return marks


def mark_stripes(world: Map, layout: StripeLayout) -> list[tuple[Point, Point]]:
    """The centre line of each stripe of ``world``'s tape marks, across the line.

    A mark on the arrival of directed path ``p`` lies on ``p``'s reference line before
    its crossroad, each stripe ``layout.stripe_spans_m`` from the crossroad's centre.
    The strip around the centre line (``stripe_m`` wide, with round ends) reaches
    ``across_m / 2`` to each side of the path.
    """
    half_across = max(0.0, (layout.across_m - layout.stripe_m) / 2)
    out: list[tuple[Point, Point]] = []
    for name, count in sorted(world.arrival_marks.items()):
        path = world.directed_paths[name]
        length = path.length_m
        for far, near in layout.stripe_spans_m(count):
            pose = point_along(path.geometry, length - (far + near) / 2)
            nx, ny = -math.sin(pose.heading_rad), math.cos(pose.heading_rad)
            out.append(
                (
                    (pose.x_m - nx * half_across, pose.y_m - ny * half_across),
                    (pose.x_m + nx * half_across, pose.y_m + ny * half_across),
                )
            )
    return out


def _clip(level: float) -> int:
    return max(0, min(_FULL_SCALE, round(level)))


def _distance(px: float, py: float, seg: _Segment) -> float:
    x0, y0, x1, y1 = seg
    dx, dy = x1 - x0, y1 - y0
    t = ((px - x0) * dx + (py - y0) * dy) / (dx * dx + dy * dy)
    t = min(1.0, max(0.0, t))
    return math.hypot(px - x0 - t * dx, py - y0 - t * dy)


def _ray_to_disc(ox: float, oy: float, angle: float, ob: Obstacle) -> float:
    """Distance along the ray from (ox, oy) at ``angle`` to the disc's edge (inf: misses)."""
    ux, uy = math.cos(angle), math.sin(angle)
    cx, cy = ob.x_m - ox, ob.y_m - oy
    along = cx * ux + cy * uy
    off2 = cx * cx + cy * cy - along * along
    r2 = ob.radius_m * ob.radius_m
    if cx * cx + cy * cy <= r2:
        return 0.0
    if along < 0 or off2 > r2:
        return math.inf
    return along - math.sqrt(r2 - off2)


# -- placing the robot ----------------------------------------------------------------

DEFAULT_ON_PATH_M = 0.3
"""How far along a directed path ``--start d1`` puts the robot: past the crossroad's tape."""


def start_pose(world: Map, start: str) -> Pose:
    """The pose a start spec names.

    ``d1`` or ``d1@0.5``: on directed path ``d1``, that many metres along it (default
    :data:`DEFAULT_ON_PATH_M`, at most half the path), facing along it.
    ``A:E``: at crossroad ``A``, facing the path that leaves through branch ``E``.

    Raises:
        UsageError: the spec names no directed path, crossroad or branch of the map.
    """
    if ":" in start:
        name, _, branch_name = start.partition(":")
        if name not in world.crossroads:
            raise UsageError(
                f"--start {start}: no crossroad {name!r} in map {world.name!r}",
                hint="crossroads: " + ", ".join(sorted(world.crossroads)),
            )
        try:
            branch = Branch[branch_name.upper()]
        except KeyError:
            raise UsageError(
                f"--start {start}: {branch_name!r} is not a branch", hint="branches are E, N, W, S"
            ) from None
        departing = world.departing_by_branch(name, branch)
        if departing is None:
            have = ", ".join(f"{name}:{b.name}" for b in world.branches(name))
            raise UsageError(
                f"--start {start}: no path leaves {name} through {branch.name}", hint=f"try {have}"
            )
        (x0, y0), (x1, y1) = departing.geometry[0], departing.geometry[1]
        return Pose(x0, y0, math.atan2(y1 - y0, x1 - x0))
    name, _, along = start.partition("@")
    if name not in world.directed_paths:
        raise UsageError(
            f"--start {start}: no directed path {name!r} in map {world.name!r}",
            hint="use a directed path like "
            + ", ".join(sorted(world.directed_paths)[:4])
            + " or CROSSROAD:BRANCH like A:E",
        )
    path = world.directed_paths[name]
    if along:
        try:
            distance = float(along)
        except ValueError:
            raise UsageError(f"--start {start}: {along!r} is not a distance in metres") from None
        if not 0 <= distance <= path.length_m:
            raise UsageError(
                f"--start {start}: {name} is {path.length_m:.2f} m long; "
                f"{distance:g} m is not on it"
            )
    else:
        distance = min(DEFAULT_ON_PATH_M, path.length_m / 2)
    return point_along(path.geometry, distance)


def point_along(line: Sequence[Point], distance_m: float) -> Pose:
    """The pose ``distance_m`` along a polyline, facing along it."""
    left = distance_m
    for (x0, y0), (x1, y1) in itertools.pairwise(line):
        seg = math.hypot(x1 - x0, y1 - y0)
        if seg == 0:
            continue
        heading = math.atan2(y1 - y0, x1 - x0)
        if left <= seg:
            t = left / seg
            return Pose(x0 + t * (x1 - x0), y0 + t * (y1 - y0), heading)
        left -= seg
    (x0, y0), (x1, y1) = line[-2], line[-1]
    return Pose(x1, y1, math.atan2(y1 - y0, x1 - x0))

"""Monte Carlo dry-runs in lock step: many seeded trials of one mission at once.

The sequential driver (:func:`roomba_dsl.execute.executor.execute` on a
TopologicalRobot) pays a few dozen numpy calls per crossroad on arrays of a dozen
numbers; that, not the arithmetic, is what a crossroad costs. Here the trials still
running advance together, one crossroad per step:

1. **drive**: the trials are grouped by the kind of course they are driving (as many
   simulation steps, spot turns at the same steps: :attr:`Course.kind`; on a grid,
   thousands of paths are a few hundred kinds); each draws its noise from its own
   generator (:func:`roomba_dsl.sim.noise.draw_noise`) and, on a map with marks, the
   stripes it reads (:func:`roomba_dsl.sim.stripes.read_stripes`), then
   :func:`roomba_dsl.sim.noise.drive_courses` drives the whole group at once, a course
   per row;
2. **filter**: each group's segments are resampled at once (:class:`Resampled`),
   then :meth:`Localizer.step_batch` steps every trial's sparse belief with its own
   action, rotation, segment and stripe count (over its support once localized,
   densely where not: :mod:`roomba_dsl.localize.sparse`), and
   :meth:`Localizer.best_sparse` reads them;
3. **decide**: per trial, :func:`roomba_dsl.execute.step.crossroad`, the one crossroad
   step every driver takes (the pilot decides, the trip records it);
4. **turn**: per trial, :meth:`TurnModel.draw` from its own generator.

Only steps 1 and 2 are batched. Trial ``i`` draws from
``np.random.default_rng(seeds[i])`` in the order the TopologicalRobot does (start, then
per crossroad the segment's noise, the stripes it reads and the turn), and every batched
operation works along a trial's row, giving bit for bit what the trial gives alone; so
trial ``i`` has the same :class:`RunResult` as ``DryRun.trial(seeds[i])`` (tests/test_montecarlo.py
checks it). The trials run in a rolling pool of slots: when one ends, its slot takes
the next seed, so the batch stays full until the last trials. Results keep no
per-crossroad reports, as the sequential Monte Carlo did not.

Who hands out the trials, over how many processes, and what Ctrl-C does is
:mod:`roomba_dsl.execute.pool`'s.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields

import numpy as np
import numpy.typing as npt

from roomba_dsl.execute.pilot import Belief
from roomba_dsl.execute.result import RunResult
from roomba_dsl.execute.simulation import Simulation
from roomba_dsl.execute.step import Trip, crossroad
from roomba_dsl.localize.odometry import Pose
from roomba_dsl.localize.shape import Resampled
from roomba_dsl.localize.sparse import SparseBelief, SparseBeliefs
from roomba_dsl.localize.turns import crossroad_headings_rad, joined_rows
from roomba_dsl.sim.noise import (
    Course,
    Drives,
    FloatArray,
    NoiseDraws,
    Track,
    Tracks,
    course_for,
    draw_noise,
    drive_courses,
)
from roomba_dsl.sim.stripes import read_stripes
from roomba_dsl.sim.topological import TurnModel, odometry_drift_m

MAX_BELIEF_ENTRIES = 1 << 23
"""A flat belief (``start unknown``) is dense until the robot localizes: slots x states
entries. Fewer slots keep those (and their copies in a step) within a few hundred MB
(a 100x100 grid: 211 slots; a map under 4,096 paths: all 2,048)."""

DEFAULT_SLOTS = 2048
"""Trials in flight at once: enough that each step's numpy calls are shared by many
trials, and that the last steps, when few trials are left, are few (10,000 trials of
the Table 3 drive: 1,024 slots about 10 % slower than 2,048; 4,096 no faster)."""

_TRACK_COLUMNS = tuple(f.name for f in fields(Tracks))
_FRESH_TRACK = Tracks.of([Track(pose=Pose(0.0, 0.0, 0.0))])
"""Where a TopologicalRobot's odometry starts: at the origin, no heading yet."""

Take = Callable[[], "int | None"]
"""Hands out the next trial (an index into the seeds), or None: start no more."""
Emit = Callable[[list[tuple[int, RunResult]]], None]
"""Receives the trials that finished in one step, as ``(index, result)``."""


@dataclass(slots=True)
class _Trial:
    """One running trial: the slot it runs in, the index of its seed, its generator,
    the truth (where it started, which directed path it is driving now) and its trip
    (pilot and record).

    Mutable: the loop moves it on in place at every crossroad."""

    slot: int
    index: int
    rng: np.random.Generator
    start: str
    driving: str
    course: Course
    """:attr:`driving`'s course."""
    trip: Trip


class _Slots:
    """Every slot of the lock step, one row each: the trial in it (None: empty), its
    belief, its odometry track and what the next rotation needs of the segment last
    driven. The beliefs are kept as the last step left them (its rows in its order,
    :attr:`row_of` a slot's row), the rest by slot; a slot's parts are only (re)set
    together, by :meth:`seat`."""

    def __init__(self, count: int, first: SparseBelief) -> None:
        self.trials: list[_Trial | None] = [None] * count
        self.first = first
        self.beliefs = SparseBeliefs.of((first,))
        self.row_of = np.zeros(count, dtype=np.intp)
        self.fresh = np.ones(count, dtype=bool)
        """Seated since the last step: the slot's belief is :attr:`first`."""
        self.tracks = Tracks(*(np.zeros(count) for _ in _TRACK_COLUMNS))
        self.arrive_heading_rad = np.full(count, np.nan)
        """Of the segment last driven: its heading over the arrival window (NaN: none
        yet, or too short); the rotation at the crossroad is measured from it and the
        next segment (:func:`roomba_dsl.localize.turns.measure_rotation`)."""
        self.arrive_last = np.zeros((count, 4))
        """... and its last sample ``t, x, y, phi``."""

    def seat(self, trial: _Trial) -> None:
        """Start ``trial`` in its slot: the filter's first belief, a fresh track."""
        self.trials[trial.slot] = trial
        self.fresh[trial.slot] = True
        self.arrive_heading_rad[trial.slot] = np.nan
        for name in _TRACK_COLUMNS:
            getattr(self.tracks, name)[trial.slot] = getattr(_FRESH_TRACK, name)[0]

    def beliefs_at(self, slots: npt.NDArray[np.intp]) -> SparseBeliefs:
        """The beliefs of ``slots``, in that order."""
        fresh = self.fresh[slots]
        if not fresh.any():
            return self.beliefs.take(self.row_of[slots])
        new = fresh.nonzero()[0]
        parts = [(new, SparseBeliefs.of([self.first] * new.shape[0]))]
        if not fresh.all():
            old = (~fresh).nonzero()[0]
            parts.append((old, self.beliefs.take(self.row_of[slots[old]])))
        return SparseBeliefs.stack(parts, slots.shape[0])

    def store(self, slots: npt.NDArray[np.intp], beliefs: SparseBeliefs) -> None:
        """Keep a step's ``beliefs`` of ``slots`` (every slot with a trial)."""
        self.beliefs = beliefs
        self.row_of[slots] = np.arange(slots.shape[0])
        self.fresh[slots] = False

    def clear(self, slot: int) -> None:
        self.trials[slot] = None

    def by_kind(self) -> dict[tuple[int, bytes], list[_Trial]]:
        """The running trials, grouped by the kind of course they are driving."""
        groups: dict[tuple[int, bytes], list[_Trial]] = {}
        for trial in self.trials:
            if trial is not None:
                groups.setdefault(trial.course.kind, []).append(trial)
        return groups

    def tracks_at(self, rows: npt.NDArray[np.intp]) -> Tracks:
        return Tracks(*(getattr(self.tracks, name)[rows] for name in _TRACK_COLUMNS))

    def move(self, rows: npt.NDArray[np.intp], tracks: Tracks) -> None:
        for name in _TRACK_COLUMNS:
            getattr(self.tracks, name)[rows] = getattr(tracks, name)


def run_slots(
    sim: Simulation,
    seeds: Sequence[int],
    take: Take,
    emit: Emit,
    slots: int,
) -> None:
    """The lock-step loop: trials ``take()`` hands out run in ``slots``; each step's
    finished trials go to ``emit``. Returns when ``take()`` gives None and every trial
    in flight has finished."""
    pilot = sim.pilot
    turns = sim.turns or TurnModel(sim.the_map)
    pilot_start = sim.first_state()
    if sim.plan.start is None:
        slots = max(1, min(slots, MAX_BELIEF_ENTRIES // sim.localizer.size))
    table = _Slots(slots, sim.localizer.initial_sparse(sim.plan.start))

    def admit(slot: int) -> None:
        index = take()
        if index is None:
            table.clear(slot)
            return
        rng = np.random.default_rng(seeds[index])
        start = sim.true_start(rng)
        table.seat(_Trial(slot, index, rng, start, start, course(start), Trip(pilot_start)))

    paths = sim.the_map.directed_paths
    courses: dict[str, Course] = {}

    def course(path: str) -> Course:
        found = courses.get(path)
        if found is None:
            found = courses[path] = course_for(paths[path].geometry, sim.profile, sim.noise)
        return found

    for slot in range(slots):
        admit(slot)
    turn = turns.draw
    while groups := table.by_kind():
        running, beliefs = _drive_and_filter(sim, table, groups)
        ended: list[tuple[int, RunResult]] = []
        for trial, belief in zip(running, beliefs, strict=True):
            decision = crossroad(pilot, trial.trip, belief, trial.driving)
            if decision.outcome is not None:
                pose = table.tracks.track(trial.slot).pose
                drift_m = odometry_drift_m(sim.the_map, trial.start, trial.driving, pose)
                ended.append((trial.index, trial.trip.result(decision.outcome, drift_m=drift_m)))
                admit(trial.slot)
                continue
            assert decision.action is not None
            if sim.perfect_turns:
                chosen = turns.perfect(trial.driving, decision.action)
            else:
                chosen = turn(trial.driving, decision.action, trial.rng)
            driving = trial.driving = chosen.depart_on.name
            trial.course = courses.get(driving) or course(driving)
        if ended:
            emit(ended)


SHARED_GROUP = 64
"""Groups of fewer trials than this drive together, padded to the longest course
(:meth:`Course.ragged`): on a grid, hundreds of kinds of a few trials each, where each
group's own numpy calls, not its arithmetic, were the step's cost. Larger groups drive
alone, unpadded."""


def _batches(
    groups: dict[tuple[int, bytes], list[_Trial]],
) -> list[tuple[list[_Trial], bool]]:
    """The groups that drive alone, then (flagged True) the small ones, together."""
    out: list[tuple[list[_Trial], bool]] = []
    shared: list[_Trial] = []
    for members in groups.values():
        if len(members) >= SHARED_GROUP:
            out.append((members, False))
        else:
            shared.extend(members)
    if shared:
        out.append((shared, True))
    return out


def _rotations(table: _Slots, at: npt.NDArray[np.intp], drives: Drives) -> FloatArray:
    """The rotation at the crossroad each of the slots ``at`` left (as
    :func:`measure_rotation` of its two segments gives it; NaN: none), the whole group
    at once; each slot keeps what the next rotation needs of this segment."""
    x, y, phi, t = drives.x_m, drives.y_m, drives.phi_rad, drives.t_s
    departs, arrives = crossroad_headings_rad(x, y, phi, drives.steps)
    first = np.stack([t[:, 0], x[:, 0], y[:, 0], phi[:, 0]], axis=1)
    end = (np.arange(x.shape[0]), drives.steps if drives.steps is not None else x.shape[1] - 1)
    before = table.arrive_heading_rad[at]
    ok = joined_rows(table.arrive_last[at], first) & ~np.isnan(before) & ~np.isnan(departs)
    table.arrive_heading_rad[at] = arrives
    table.arrive_last[at] = np.stack([t[end], x[end], y[end], phi[end]], axis=1)
    if x.shape[1] < 2:
        ok[:] = False
    out: FloatArray = np.where(ok, departs - before, np.nan)
    return out


def _drive_and_filter(
    sim: Simulation,
    table: _Slots,
    groups: dict[tuple[int, bytes], list[_Trial]],
) -> tuple[list[_Trial], list[Belief]]:
    """The batched numerics of one step: every running trial drives its directed path
    to the next crossroad, and the filter takes in the segment. Returns the trials in
    the order they were batched, and the belief of each."""
    localizer = sim.localizer
    running: list[_Trial] = []
    parts: list[Resampled] = []
    rotations: list[FloatArray] = []
    stripes: list[int | None] | None = [] if sim.the_map.arrival_marks else None
    marks = sim.profile.marks
    noise, seated = sim.noise, []
    for members, ragged in _batches(groups):
        driven = [trial.course for trial in members]
        if ragged:
            draws, stacked = NoiseDraws.ragged(driven), Course.ragged(driven)
        else:
            draws, stacked = NoiseDraws.empty(driven[0], len(members)), Course.stack(driven)
        if stripes is None:
            for row, trial in enumerate(members):
                draw_noise(draws, row, trial.course, trial.rng, noise)
        else:
            for row, trial in enumerate(members):
                draw_noise(draws, row, trial.course, trial.rng, noise)
                # The mark is read after the noise, as TopologicalRobot reads it.
                stripes.append(
                    read_stripes(sim.the_map.arrival_mark(trial.driving), marks, trial.rng)
                )
        at = np.array([trial.slot for trial in members])
        seated.append(at)
        drives = drive_courses(stacked, table.tracks_at(at), draws, sim.profile, sim.noise)
        table.move(at, drives.tracks)
        rotations.append(_rotations(table, at, drives))
        parts.append(Resampled.of(drives.x_m, drives.y_m, localizer.bank.points))
        running.extend(members)
    rows = np.concatenate(seated)
    actions = [trial.trip.last_action for trial in running]
    estimates = localizer.step_batch(
        table.beliefs_at(rows),
        actions,
        Resampled.concatenate(parts),
        rotations_rad=[None if math.isnan(r) else r for r in np.concatenate(rotations).tolist()],
        stripes=stripes,
    )
    table.store(rows, estimates.beliefs)
    state_i, p_state, crossroad_i, p_crossroad = localizer.best_sparse(estimates.beliefs)
    names, crossroads = localizer.names, localizer.crossroads
    beliefs = [
        Belief(names[si], ps, crossroads[ci], pc)
        for si, ps, ci, pc in zip(
            state_i.tolist(),
            p_state.tolist(),
            crossroad_i.tolist(),
            p_crossroad.tolist(),
            strict=True,
        )
    ]
    return running, beliefs

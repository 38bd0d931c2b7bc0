"""The line-following controller on synthetic frames: pure, no port, no floor.

A small bench feeds frames whose encoder counts advance by the wheel speeds the
controller last commanded (15 ms a frame), so distances and angles come out as on a
robot while every sensor reading is chosen by the test.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from roomba_dsl.localize.profile import load_profile
from roomba_dsl.map.model import Action, Map
from roomba_dsl.robot.controller import (
    STOPPING_EVENTS,
    ControllerConfig,
    EventKind,
    Mode,
    StepResult,
    begin_action,
    blind_crossroads,
    start,
    step,
    stop,
)
from roomba_dsl.robot.oi import Frame

PROFILE = load_profile()
CONFIG = ControllerConfig.from_profile(PROFILE)
C = PROFILE.controller
FLOOR, TAPE = 2600, 700
COUNTS_PER_M = 1.0 / PROFILE.odometry.distance_per_count_m
NOTHING = (FLOOR, FLOOR, FLOOR, FLOOR)
FRONT_LEFT = (FLOOR, TAPE, FLOOR, FLOOR)
FRONT_RIGHT = (FLOOR, FLOOR, TAPE, FLOOR)
BOTH_SIDES = (TAPE, FLOOR, FLOOR, TAPE)
LEFT_SIDE = (TAPE, FLOOR, FLOOR, FLOOR)
RIGHT_SIDE = (FLOOR, FLOOR, FLOOR, TAPE)


def frame(
    cliffs: tuple[int, int, int, int] = NOTHING,
    *,
    left: int = 0,
    right: int = 0,
    bumps: int = 0,
    light: int = 0,
    mode: int = 3,
) -> Frame:
    values = {7: bumps, 35: mode, 43: left % 65536, 44: right % 65536, 45: light}
    values.update(zip((28, 29, 30, 31), cliffs, strict=True))
    return Frame(values)


class Bench:
    """Frames in, commands out; the encoders move as the last command says."""

    def __init__(self, counts: int = 0) -> None:
        self.left = self.right = float(counts)
        self.state = start(frame(left=counts, right=counts), CONFIG)
        self.command = (0.0, 0.0)

    def feed(self, cliffs: tuple[int, int, int, int] = NOTHING, **kw: int) -> StepResult:
        per_frame = CONFIG.period_s / 1000.0 * COUNTS_PER_M
        self.left += self.command[0] * per_frame
        self.right += self.command[1] * per_frame
        result = step(
            self.state,
            frame(cliffs, left=math.floor(self.left), right=math.floor(self.right), **kw),
            CONFIG,
        )
        self.state = result.state
        self.command = (result.left_mm_s, result.right_mm_s)
        return result

    def run(
        self, frames: int, cliffs: tuple[int, int, int, int] = NOTHING, **kw: int
    ) -> list[StepResult]:
        return [self.feed(cliffs, **kw) for _ in range(frames)]

    def until(
        self, condition: object, cliffs: tuple[int, int, int, int] = NOTHING, limit: int = 5000
    ) -> StepResult:
        """Feed ``cliffs`` until ``condition(bench)`` holds; the last result."""
        assert callable(condition)
        for _ in range(limit):
            result = self.feed(cliffs)
            if condition(self):
                return result
        raise AssertionError("condition never held")

    def kinds(self, results: list[StepResult]) -> list[EventKind]:
        return [e.kind for r in results for e in r.events]

    def armed(self) -> None:
        """Drive on until crossroad detection is armed again (after start or an action)."""
        self.until(
            lambda b: b.state.frame >= b.state.armed_frame and b.state.travel_m >= b.state.armed_m
        )

    def at_crossroad(self) -> None:
        self.armed()
        self.feed(BOTH_SIDES)
        self.until(lambda b: b.state.mode is Mode.AT_CROSSROAD)

    @property
    def turned_deg(self) -> float:
        return math.degrees(self.state.rotation_rad - self.state.mark_rad) * self.state.turn_dir


# -- follow line ------------------------------------------------------------------------


def test_straight_on_while_neither_front_sensor_sees_the_line() -> None:
    bench = Bench()
    result = bench.feed(NOTHING)
    assert (result.left_mm_s, result.right_mm_s) == (C.follow_speed_mm_s, C.follow_speed_mm_s)


@pytest.mark.parametrize(
    ("cliffs", "left", "right"),
    [
        # The line under the left sensor: the left wheel slows, the right speeds up.
        (
            FRONT_LEFT,
            C.follow_speed_mm_s - C.correction_dv_mm_s,
            C.follow_speed_mm_s + C.correction_dv_mm_s,
        ),
        (
            FRONT_RIGHT,
            C.follow_speed_mm_s + C.correction_dv_mm_s,
            C.follow_speed_mm_s - C.correction_dv_mm_s,
        ),
        # Both: a crossing line under the front, straight on.
        ((FLOOR, TAPE, TAPE, FLOOR), C.follow_speed_mm_s, C.follow_speed_mm_s),
    ],
)
def test_a_front_sensor_on_the_line_steers_toward_it_by_dv(
    cliffs: tuple[int, int, int, int], left: float, right: float
) -> None:
    bench = Bench()
    result = bench.feed(cliffs)
    assert (result.left_mm_s, result.right_mm_s) == (left, right)
    assert result.events == ()


def test_the_threshold_is_the_papers_p() -> None:
    bench = Bench()
    assert bench.feed((FLOOR, C.line_threshold, FLOOR, FLOOR)).left_mm_s == C.follow_speed_mm_s
    assert bench.feed((FLOOR, C.line_threshold - 1, FLOOR, FLOOR)).left_mm_s < C.follow_speed_mm_s


# -- crossroads and corners ---------------------------------------------------------------


def test_both_side_sensors_make_a_crossroad_where_the_robot_stands_over_it() -> None:
    bench = Bench()
    bench.armed()
    first = bench.feed(BOTH_SIDES)
    assert first.state.mode is Mode.APPROACH and first.left_mm_s > 0
    seen_at = bench.state.travel_m
    results = [bench.feed() for _ in range(200)]
    kinds = bench.kinds(results)
    assert kinds == [EventKind.CROSSROAD]
    index = next(i for i, r in enumerate(results) if r.events)
    stopped = results[index]
    assert (stopped.left_mm_s, stopped.right_mm_s) == (0.0, 0.0)
    assert stopped.state.mode is Mode.AT_CROSSROAD
    driven = stopped.state.travel_m - seen_at
    assert C.crossroad_approach_m <= driven < C.crossroad_approach_m + 0.004  # one frame
    # It waits there, wheels stopped, until it is given an action.
    assert all((r.left_mm_s, r.right_mm_s) == (0.0, 0.0) for r in results[index:])


def test_a_robot_arriving_askew_sees_one_side_a_moment_before_the_other() -> None:
    bench = Bench()
    bench.armed()
    bench.feed(LEFT_SIDE)
    bench.run(5)
    bench.feed(RIGHT_SIDE)
    results = bench.run(100)
    assert bench.kinds(results) == [EventKind.CROSSROAD]


@pytest.mark.parametrize(("cliffs", "direction"), [(LEFT_SIDE, 1), (RIGHT_SIDE, -1)])
def test_one_side_only_is_a_corner_turned_toward_that_side(
    cliffs: tuple[int, int, int, int], direction: int
) -> None:
    bench = Bench()
    bench.armed()
    bench.feed(cliffs)
    results = bench.run(100)
    assert bench.kinds(results) == [EventKind.CORNER]
    turning = next(r for r in results if r.events)
    assert turning.state.mode is Mode.TURN
    # Counter-clockwise (left) spins the left wheel back and the right one forward.
    assert turning.left_mm_s == -direction * C.turn_speed_mm_s
    assert turning.right_mm_s == direction * C.turn_speed_mm_s


def test_crossroad_detection_waits_for_both_the_holdoff_time_and_distance() -> None:
    bench = Bench()
    results = [bench.feed(BOTH_SIDES) for _ in range(400)]
    first = next(i for i, r in enumerate(results) if r.state.mode is Mode.APPROACH)
    state = results[first].state
    assert state.frame * CONFIG.period_s >= C.crossroad_holdoff_s
    assert state.travel_m >= C.crossroad_holdoff_m
    assert results[first - 1].state.mode is Mode.FOLLOW


def test_forward_follows_on_with_the_holdoff() -> None:
    bench = Bench()
    bench.at_crossroad()
    bench.state = begin_action(bench.state, Action.FORWARD, CONFIG)
    left_at = bench.state.travel_m
    results = [bench.feed(BOTH_SIDES) for _ in range(30)]  # still over the crossing
    assert all(r.state.mode is Mode.FOLLOW for r in results)
    assert results[0].left_mm_s == C.follow_speed_mm_s
    bench.until(lambda b: b.state.mode is Mode.APPROACH, BOTH_SIDES)
    assert bench.state.travel_m - left_at >= C.crossroad_holdoff_m


# -- turns -----------------------------------------------------------------------------


def test_a_left_turn_skips_the_straight_arm_and_ends_on_the_new_line() -> None:
    bench = Bench()
    bench.at_crossroad()
    bench.state = begin_action(bench.state, Action.LEFT, CONFIG)
    spin = bench.feed()
    assert (spin.left_mm_s, spin.right_mm_s) == (-C.turn_speed_mm_s, C.turn_speed_mm_s)
    # The straight-on arm passes under the leading sensor early: not the new line.
    bench.until(lambda b: b.turned_deg >= 10)
    bench.run(5, FRONT_LEFT)
    bench.run(5)
    assert bench.state.mode is Mode.TURN
    bench.until(lambda b: b.turned_deg >= C.turn_gate_deg + 20)
    bench.run(8, FRONT_LEFT)  # the new line reaches the leading sensor ...
    assert bench.state.mode is Mode.TURN
    done = bench.feed()  # ... and has passed it: it lies between the front sensors
    assert [e.kind for e in done.events] == [EventKind.TURN_DONE]
    assert done.state.mode is Mode.FOLLOW
    assert done.left_mm_s == done.right_mm_s == C.follow_speed_mm_s


def test_a_right_turn_spins_clockwise_and_watches_the_front_right_sensor() -> None:
    bench = Bench()
    bench.at_crossroad()
    bench.state = begin_action(bench.state, Action.RIGHT, CONFIG)
    spin = bench.feed()
    assert (spin.left_mm_s, spin.right_mm_s) == (C.turn_speed_mm_s, -C.turn_speed_mm_s)
    bench.until(lambda b: b.turned_deg >= C.turn_gate_deg + 20)
    bench.run(8, FRONT_LEFT)  # the lagging sensor: not the end of a right turn
    bench.run(3)
    assert bench.state.mode is Mode.TURN
    bench.run(8, FRONT_RIGHT)
    assert bench.kinds([bench.feed()]) == [EventKind.TURN_DONE]


def test_back_ignores_the_side_arms_on_its_way_round() -> None:
    bench = Bench()
    bench.at_crossroad()
    bench.state = begin_action(bench.state, Action.BACK, CONFIG)
    bench.until(lambda b: b.turned_deg >= 80)
    bench.run(8, FRONT_LEFT)  # the left arm, at 90 degrees
    bench.run(3)
    assert bench.state.mode is Mode.TURN
    bench.until(lambda b: b.turned_deg >= 180 - C.turn_gate_deg + 10)
    bench.run(8, FRONT_LEFT)
    assert bench.kinds([bench.feed()]) == [EventKind.TURN_DONE]
    assert bench.turned_deg > 135


def test_a_turn_that_finds_no_line_ends_as_line_lost() -> None:
    bench = Bench()
    bench.at_crossroad()
    bench.state = begin_action(bench.state, Action.LEFT, CONFIG)
    results = bench.run(1000)
    kinds = bench.kinds(results)
    assert kinds == [EventKind.LINE_LOST]
    assert bench.state.mode is Mode.STOPPED
    assert C.turn_limit_deg <= bench.turned_deg < C.turn_limit_deg + 1
    assert results[-1].left_mm_s == results[-1].right_mm_s == 0.0


def test_an_action_needs_a_crossroad() -> None:
    with pytest.raises(ValueError, match="crossroad"):
        begin_action(Bench().state, Action.LEFT, CONFIG)


# -- obstacles -----------------------------------------------------------------------------


@pytest.mark.parametrize(("bumps", "light"), [(0, 0b000100), (1, 0), (2, 0b100000)])
def test_an_obstacle_stops_the_robot_until_it_is_gone_then_it_goes_on(
    bumps: int, light: int
) -> None:
    bench = Bench()
    bench.run(10)
    seen = bench.run(50, bumps=bumps, light=light)
    assert bench.kinds(seen) == [EventKind.OBSTACLE]
    assert all((r.left_mm_s, r.right_mm_s) == (0.0, 0.0) for r in seen)
    assert bench.state.mode is Mode.FOLLOW
    clear_frames = math.ceil(C.obstacle_clear_s / CONFIG.period_s - 1e-9)
    gone = bench.run(clear_frames + 5)
    assert bench.kinds(gone) == [EventKind.OBSTACLE_GONE]
    index = next(i for i, r in enumerate(gone) if r.events)
    assert index == clear_frames - 1
    assert all(r.left_mm_s == 0.0 for r in gone[:index])
    assert gone[index].left_mm_s == C.follow_speed_mm_s


def test_an_obstacle_during_a_turn_pauses_the_turn() -> None:
    bench = Bench()
    bench.at_crossroad()
    bench.state = begin_action(bench.state, Action.LEFT, CONFIG)
    bench.until(lambda b: b.turned_deg >= 30)
    before = bench.turned_deg
    bench.run(40, light=0b001000)
    assert bench.turned_deg == pytest.approx(before, abs=1.0)
    bench.run(60)
    assert bench.state.mode is Mode.TURN and bench.turned_deg > before + 10


def test_an_obstacle_does_not_count_as_a_lost_line() -> None:
    bench = Bench()
    bench.until(lambda b: b.state.travel_m - b.state.line_seen_m > C.line_lost_m - 0.02)
    results = bench.run(200, light=1) + bench.run(60)
    assert EventKind.SEARCH not in bench.kinds(results)


# -- faults ----------------------------------------------------------------------------


def test_a_reading_under_200_is_a_sensor_fault_that_stops_for_good() -> None:
    bench = Bench()
    bench.run(5)
    fault = bench.feed((FLOOR, 150, FLOOR, FLOOR))
    assert [e.kind for e in fault.events] == [EventKind.SENSOR_FAULT]
    assert "front left" in fault.events[0].detail and "150" in fault.events[0].detail
    assert (fault.left_mm_s, fault.right_mm_s) == (0.0, 0.0)
    later = bench.run(50, BOTH_SIDES)
    assert all(r.events == () and r.left_mm_s == r.right_mm_s == 0.0 for r in later)
    assert bench.feed((FLOOR, C.sensor_fault_below, FLOOR, FLOOR)).state.mode is Mode.STOPPED


def test_a_reading_of_200_is_no_fault() -> None:
    result = Bench().feed((FLOOR, C.sensor_fault_below, FLOOR, FLOOR))
    assert result.events == () and result.state.mode is Mode.FOLLOW


def test_a_wheel_drop_stops_and_wins_over_the_zero_signals_of_a_lifted_robot() -> None:
    result = Bench().feed((0, 0, 0, 0), bumps=0b1100)
    assert [e.kind for e in result.events] == [EventKind.WHEEL_DROP]
    assert result.state.mode is Mode.STOPPED


@pytest.mark.parametrize("mode", [0, 1])
def test_an_oi_fallen_to_passive_or_off_stops(mode: int) -> None:
    result = Bench().feed(mode=mode)
    assert [e.kind for e in result.events] == [EventKind.MODE_LOST]
    assert "Full mode" in result.events[0].detail


def test_stop_is_the_end_state() -> None:
    bench = Bench()
    bench.run(3)
    bench.state = stop(bench.state)
    assert all(r.left_mm_s == r.right_mm_s == 0.0 and not r.events for r in bench.run(20))


# -- tape marks ---------------------------------------------------------------------------

FRONT_BOTH = (FLOOR, TAPE, TAPE, FLOOR)
MARKS = PROFILE.marks


def _frames_m(distance_m: float) -> int:
    """Frames of straight following that cover ``distance_m``."""
    return round(distance_m / (C.follow_speed_mm_s / 1000.0 * CONFIG.period_s))


def _pass_mark(bench: Bench, stripes: int, along_m: float = MARKS.stripe_m) -> list[StepResult]:
    """Both front sensors on tape for ``along_m``, ``stripes`` times, a gap between."""
    results: list[StepResult] = []
    for i in range(stripes):
        if i:
            results += bench.run(_frames_m(MARKS.gap_m))
        results += bench.run(_frames_m(along_m), FRONT_BOTH)
    return results


def _arrive(bench: Bench, after_m: float) -> int:
    bench.run(_frames_m(after_m))
    bench.feed(BOTH_SIDES)
    bench.until(lambda b: b.state.mode is Mode.AT_CROSSROAD)
    return bench.state.stripes_read


@pytest.mark.parametrize("stripes", range(1, MARKS.max_stripes + 1))
def test_the_stripes_just_before_a_crossroad_are_its_count(stripes: int) -> None:
    bench = Bench()
    bench.armed()
    passing = _pass_mark(bench, stripes)
    # A stripe is no crossroad and no turn: straight on over it, following.
    assert all(r.left_mm_s == r.right_mm_s == C.follow_speed_mm_s for r in passing)
    assert bench.state.mode is Mode.FOLLOW and not bench.kinds(passing)
    assert _arrive(bench, MARKS.offset_m) == stripes


def test_a_mark_far_behind_or_a_crossing_line_is_no_count() -> None:
    bench = Bench()
    bench.armed()
    _pass_mark(bench, 2)
    assert _arrive(bench, 0.5) == 0  # the mark of the other direction, left behind
    bench.state = begin_action(bench.state, Action.FORWARD, CONFIG)
    bench.armed()
    _pass_mark(bench, 1, along_m=0.06)  # 6 cm under both front sensors: a line crossed
    assert _arrive(bench, MARKS.offset_m) == 0


def test_stripes_apart_by_more_than_a_gap_are_two_marks() -> None:
    bench = Bench()
    bench.armed()
    _pass_mark(bench, 3)
    bench.run(_frames_m(3 * MARKS.gap_m))
    _pass_mark(bench, 1)
    assert _arrive(bench, MARKS.offset_m) == 1


# -- the bounded search ------------------------------------------------------------------


def test_a_line_unseen_for_a_while_is_searched_for_toward_where_it_was_last_seen() -> None:
    bench = Bench()
    bench.feed(FRONT_RIGHT)
    results = [bench.feed() for _ in range(400)]
    kinds = bench.kinds(results)
    assert kinds[0] is EventKind.SEARCH
    start_search = next(r for r in results if r.events)
    assert start_search.state.travel_m - start_search.state.line_seen_m >= C.line_lost_m
    assert (start_search.left_mm_s, start_search.right_mm_s) == (
        C.turn_speed_mm_s,
        -C.turn_speed_mm_s,
    )


def test_the_search_goes_back_to_following_when_a_front_sensor_finds_the_line() -> None:
    bench = Bench()
    bench.until(lambda b: b.state.mode is Mode.SEARCH)
    bench.run(3)
    found = bench.feed(FRONT_LEFT)
    assert [e.kind for e in found.events] == [EventKind.LINE_FOUND]
    assert bench.feed(FRONT_LEFT).left_mm_s == C.follow_speed_mm_s - C.correction_dv_mm_s


def test_the_search_is_bounded_on_both_sides_then_the_line_is_lost() -> None:
    bench = Bench()
    bench.until(lambda b: b.state.mode is Mode.SEARCH)
    swept = []
    for _ in range(1000):
        result = bench.feed()
        swept.append(bench.turned_deg)
        if result.events:
            break
    assert [e.kind for e in result.events] == [EventKind.LINE_LOST]
    assert max(swept) == pytest.approx(C.search_deg, abs=1.0)
    assert min(swept) == pytest.approx(-C.search_deg, abs=1.0)
    assert bench.state.mode is Mode.STOPPED


# -- odometry and invariants ---------------------------------------------------------------


@pytest.mark.parametrize("counts", [0, 65000, 65535])
def test_travel_is_counted_across_the_encoders_16_bit_wrap(counts: int) -> None:
    bench = Bench(counts)
    frames = round(1.0 / (C.follow_speed_mm_s / 1000.0) / CONFIG.period_s)
    bench.run(frames, (FLOOR, TAPE, TAPE, FLOOR))  # straight on, the line always in sight
    assert bench.state.travel_m == pytest.approx(1.0, abs=0.005)
    assert bench.state.rotation_rad == pytest.approx(0.0, abs=1e-9)


def test_the_same_frames_give_the_same_commands() -> None:
    def replay() -> list[tuple[float, float, tuple[EventKind, ...]]]:
        bench = Bench()
        script = [NOTHING] * 80 + [FRONT_LEFT] * 3 + [NOTHING] * 5 + [BOTH_SIDES] + [NOTHING] * 60
        out = []
        for cliffs in script:
            r = bench.feed(cliffs)
            out.append((r.left_mm_s, r.right_mm_s, tuple(e.kind for e in r.events)))
        return out

    assert replay() == replay()


_READINGS = st.sampled_from([FLOOR, TAPE, 1899, 1900, 150, 0])
_FRAMES = st.lists(
    st.tuples(
        st.tuples(_READINGS, _READINGS, _READINGS, _READINGS),
        st.sampled_from([0, 0, 0, 1, 2, 4, 12]),
        st.sampled_from([0, 0, 0, 0b000100, 0b100001]),
        st.sampled_from([3, 3, 3, 2, 1]),
        st.integers(0, 65535),
        st.integers(0, 65535),
    ),
    min_size=1,
    max_size=60,
)


@settings(max_examples=200, deadline=None)
@given(_FRAMES)
def test_commands_stay_in_range_and_a_stop_is_for_good(frames: list[tuple]) -> None:
    state = start(frame(), CONFIG)
    stopped = False
    limit = C.follow_speed_mm_s + C.correction_dv_mm_s
    for cliffs, bumps, light, mode, left, right in frames:
        result = step(
            state,
            frame(cliffs, left=left, right=right, bumps=bumps, light=light, mode=mode),
            CONFIG,
        )
        assert abs(result.left_mm_s) <= limit and abs(result.right_mm_s) <= limit
        if stopped:
            assert result.events == () and result.left_mm_s == result.right_mm_s == 0.0
        if any(e.kind in STOPPING_EVENTS for e in result.events):
            stopped = True
            assert result.state.mode is Mode.STOPPED
        state = result.state
        if state.mode is Mode.AT_CROSSROAD:
            state = begin_action(state, Action.BACK, CONFIG)


def test_blind_crossroads_are_those_without_a_line_under_both_side_sensors(
    paper_map: Map, warehouse_map: Map
) -> None:
    assert blind_crossroads(paper_map) == ()
    reasons = {b.crossroad: b.reason for b in blind_crossroads(warehouse_map)}
    assert {"ST", "W1", "W2", "PK", "CH"} <= {c for c, r in reasons.items() if "dead end" in r}
    assert "bend" in reasons["B0"]
    assert "(a2 or s1)" in reasons["A0"]  # from the stem (g2) it is seen
    assert "A2" not in reasons and "A3" not in reasons  # 4-way crossings

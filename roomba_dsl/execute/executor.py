"""The executor: one closed loop that runs a mission's legs on any Robot.

At every crossroad: the robot reports the segment it drove; the Bayes filter is
stepped (over the belief's support once it is localized: :meth:`Localizer.step`) with
the action taken before the segment, the rotation there, the segment's odometry and the
stripes of a tape mark read on it (where the robot reads them); the
crossroad step (:func:`roomba_dsl.execute.step.crossroad`: the pilot decides from the
belief, the trip records it) gives the action; the robot performs it. Every step is a
record in the trip log when one is given. The same loop runs the topological simulator
(dry-run), the virtual Roomba and a real Roomba; the lock-step Monte Carlo runs the
same step for many simulated trials at once.

Truth (which path the robot really drove) is only known to simulators; it is carried
in each Segment, logged and scored here, and never decided on.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from roomba_dsl.contract import Robot, Segment, SegmentEnd
from roomba_dsl.execute.pilot import (
    Belief,
    Decision,
    Leg,
    Outcome,
    Pilot,
    PilotConfig,
    Replanner,
)
from roomba_dsl.execute.result import CrossroadReport, RunResult
from roomba_dsl.execute.step import Trip, crossroad
from roomba_dsl.execute.triplog import TripLogWriter
from roomba_dsl.localize.bayes import Localizer
from roomba_dsl.localize.turns import measure_rotation
from roomba_dsl.map.model import Action, Map

__all__ = ["CrossroadReport", "RunResult", "execute"]
"""The results are defined in :mod:`roomba_dsl.execute.result`; they are named here
too because the callers of :func:`execute` read them."""

_FAULTS = {
    SegmentEnd.SENSOR_FAULT: Outcome.ROBOT_FAULT,
    SegmentEnd.LINE_LOST: Outcome.ROBOT_FAULT,
    SegmentEnd.WHEEL_DROP: Outcome.ROBOT_FAULT,
    SegmentEnd.LINK_LOST: Outcome.LINK_LOST,
    SegmentEnd.END: Outcome.INTERRUPTED,
}


def execute(
    legs: tuple[Leg, ...],
    the_map: Map,
    robot: Robot,
    localizer: Localizer,
    replan: Replanner,
    *,
    start: str | None,
    config: PilotConfig | None = None,
    log: TripLogWriter | None = None,
    on_crossroad: Callable[[CrossroadReport], None] | None = None,
    keep_reports: bool = True,
    keep_samples: bool = False,
) -> RunResult:
    """Run ``legs`` on ``robot`` until the mission ends.

    Args:
        start: the directed path the robot is driving at the start (``start on``), or
            None when it does not know (``start unknown``: uniform belief).
        log: where to write the trip log (closed by the caller).
        on_crossroad: called after every decision (live progress).
        keep_reports / keep_samples: keep per-crossroad reports / odometry in the
            result (Monte Carlo runs keep neither).
    """
    pilot = Pilot(legs, the_map, replan, config or PilotConfig())
    trip = Trip(pilot.start(start))
    belief_now = localizer.initial_sparse(start)
    reports: list[CrossroadReport] = []
    samples_kept: list[np.ndarray] = []
    outcome: Outcome | None = None
    detail = ""
    previous: np.ndarray | None = None  # the segment arrived on: the turn is measured from it
    try:
        while outcome is None:
            segment = robot.drive_to_crossroad()
            if segment.end is not SegmentEnd.CROSSROAD:
                outcome = _FAULTS[segment.end]
                detail = segment.detail or segment.end.value
                if log:
                    log.event("robot", end=segment.end.value, detail=detail)
                    log.flush()
                break
            action_before = trip.last_action
            rotation = measure_rotation(previous, segment.samples)
            previous = segment.samples
            estimate = localizer.step(
                belief_now,
                action_before,
                segment.samples,
                rotation_rad=rotation,
                stripes=segment.stripes,
            )
            belief_now = estimate.belief
            top = localizer.top(belief_now, 3)
            top_c = localizer.top_crossroads(belief_now, 2)
            belief = Belief(top[0][0], top[0][1], top_c[0][0], top_c[0][1])
            decision = crossroad(pilot, trip, belief, segment.true_path)
            report = _report(trip, segment, top, top_c, decision)
            if keep_reports:
                reports.append(report)
            if keep_samples:
                samples_kept.append(segment.samples)
            if log:
                _log_crossroad(log, action_before, segment, report, estimate.lost)
            if on_crossroad:
                on_crossroad(report)
            for seconds in decision.waits_s:
                robot.wait(seconds)
            if decision.outcome is not None:
                outcome = decision.outcome
                break
            assert decision.action is not None
            robot.perform(decision.action)
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM / SIGHUP raised as one by the CLI
        outcome = Outcome.INTERRUPTED
        detail = str(exc) or "interrupted"
    finally:
        robot.stop()
    return trip.result(outcome, detail=detail, reports=tuple(reports), samples=tuple(samples_kept))


def _report(
    trip: Trip,
    segment: Segment,
    top: tuple[tuple[str, float], ...],
    top_crossroads: tuple[tuple[str, float], ...],
    decision: Decision,
) -> CrossroadReport:
    return CrossroadReport(
        index=trip.state.crossroads,
        true_path=segment.true_path,
        true_turn=segment.true_turn.value if segment.true_turn else None,
        top=top,
        top_crossroads=top_crossroads,
        decision=decision,
        obstacles=segment.obstacles,
    )


def _log_crossroad(
    log: TripLogWriter,
    action: Action | None,
    segment: Segment,
    report: CrossroadReport,
    lost: bool,
) -> None:
    extra: dict[str, object] = {"crossroad": report.index}
    if report.obstacles:
        extra["obstacles"] = report.obstacles
    if report.true_path is not None:
        extra["true_path"] = report.true_path
    log.segment(action, segment.samples, segment.stripes, **extra)
    decision = report.decision
    log.event(
        "belief",
        crossroad=report.index,
        top=[[name, round(p, 4)] for name, p in report.top],
        at=[[name, round(p, 4)] for name, p in report.top_crossroads],
        lost=lost,
    )
    for event in decision.events:
        log.event(event.kind.value, crossroad=report.index, **event.detail)
    if decision.action is not None:
        log.event(
            "action", crossroad=report.index, action=decision.action.word, code=decision.action.code
        )
    log.flush()

"""The executor's closed loop: replanning, localizing, giving up, faults and trip logs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from roomba_dsl.cli import main
from roomba_dsl.contract import Robot, Segment, SegmentEnd
from roomba_dsl.errors import RobotError
from roomba_dsl.execute.dryrun import DryRun
from roomba_dsl.execute.events import PilotEventKind
from roomba_dsl.execute.executor import execute
from roomba_dsl.execute.pilot import Outcome
from roomba_dsl.execute.triplog import TripLogWriter
from roomba_dsl.localize.profile import load_profile
from roomba_dsl.localize.triplog import read_trip_log
from roomba_dsl.map.model import Action, Map, Turn
from roomba_dsl.mission.compile import compile_mission
from roomba_dsl.mission.model import GoTask
from roomba_dsl.mission.policy import crossroads_distribution, give_up_budget, solve_goal
from roomba_dsl.sim.noise import NoiseModel
from roomba_dsl.sim.topological import TopologicalRobot

TOUR = "start on d2\ngo A -> C\ngo C -> B\ngo B -> A\n"
PROFILE = load_profile()


def _run(the_map: Map, text: str, robot: Robot, **kw: object):  # type: ignore[no-untyped-def]
    dry = DryRun.prepare(compile_mission(text, the_map), the_map, PROFILE)
    return execute(
        dry.legs,
        the_map,
        robot,
        dry.localizer,
        dry.replan,
        start=dry.plan.start,
        config=dry.config,
        **kw,
    )  # type: ignore[arg-type]


class ForcedTurns:
    """A Robot that takes the commanded turn, except at the crossroads listed, where it
    takes another: a TopologicalRobot with perfect turns, told the action for that turn
    instead."""

    def __init__(self, the_map: Map, start: str, forced: dict[int, Turn]) -> None:
        self.sim = TopologicalRobot(
            the_map, start, np.random.default_rng(1), PROFILE, perfect_turns=True
        )
        self.forced = forced
        self.count = 0
        self.stopped = 0

    def drive_to_crossroad(self) -> Segment:
        return self.sim.drive_to_crossroad()

    def perform(self, action: Action) -> None:
        self.count += 1
        turn = self.forced.get(self.count)
        self.sim.perform(action if turn is None else Action.for_turn(turn))

    def wait(self, seconds: float) -> None:
        self.sim.wait(seconds)

    def stop(self) -> None:
        self.stopped += 1
        self.sim.stop()


def test_perfect_run_follows_the_plan(paper_map: Map) -> None:
    result = _run(paper_map, TOUR, ForcedTurns(paper_map, "d2", {}))
    assert result.outcome is Outcome.SUCCESS and result.truly_succeeded
    assert result.replans == 0
    plan = compile_mission(TOUR, paper_map)
    assert result.crossroads == len(plan.steps) + 1
    assert result.true_paths[1:] == tuple(s.depart_on for s in plan.steps)


def test_a_mis_turn_is_noticed_and_replanned(paper_map: Map) -> None:
    # The first action (at A, toward C) goes straight instead: the robot ends up on a1.
    robot = ForcedTurns(paper_map, "d2", {1: Turn.STRAIGHT})
    result = _run(paper_map, TOUR, robot)
    assert result.true_paths[1] == "a1"
    assert result.replans >= 1
    assert result.truly_succeeded
    replan = next(
        e for r in result.reports for e in r.decision.events if e.kind is PilotEventKind.REPLAN
    )
    assert replan.detail["believed"] == "a1" and replan.detail["expected"] == "c1"


def test_a_kidnapped_robot_is_found_and_brought_home(paper_map: Map) -> None:
    class Kidnapped(ForcedTurns):
        def perform(self, action: Action) -> None:
            super().perform(action)
            if self.count == 2:
                self.sim.kidnap("e1")  # picked up and put on the loop at B

    result = _run(paper_map, TOUR, Kidnapped(paper_map, "d2", {}))
    assert result.truly_succeeded
    assert result.replans >= 1


def test_a_robot_that_always_mis_turns_gives_up_within_the_budget(paper_map: Map) -> None:
    robot = ForcedTurns(paper_map, "d2", {k: Turn.BACK for k in range(1, 200)})
    result = _run(paper_map, TOUR, robot)
    assert result.outcome is Outcome.GAVE_UP
    plan = compile_mission(TOUR, paper_map)
    # The budget: the policies' 99.9th percentile of crossroads from the start, plus slack.
    policies = [solve_goal(paper_map, task.goal) for task in plan.tasks if isinstance(task, GoTask)]
    assert plan.start is not None
    quantile = give_up_budget(crossroads_distribution(policies, plan.start), 0.999)
    assert quantile is not None
    assert result.crossroads == 1 + quantile + 6 + 1
    assert robot.stopped == 1
    # It says why: the goal it was going to, what it believed, what would have helped.
    goal = next(task.goal.crossroad for task in plan.tasks if isinstance(task, GoTask))
    assert f"toward {goal}" in result.detail
    assert "best belief" in result.detail and "would have helped" in result.detail


def test_open_loop_never_checks(paper_map: Map) -> None:
    dry = DryRun.prepare(compile_mission(TOUR, paper_map), paper_map, PROFILE, open_loop=True)
    robot = ForcedTurns(paper_map, "d2", {1: Turn.STRAIGHT})
    result = execute(
        dry.legs, paper_map, robot, dry.localizer, dry.replan, start="d2", config=dry.config
    )
    assert result.replans == 0
    assert result.outcome is Outcome.SUCCESS and not result.truly_succeeded


def test_start_unknown_localizes_then_goes(warehouse_map: Map) -> None:
    text = "start unknown\ngo to workstation1\n"
    dry = DryRun.prepare(compile_mission(text, warehouse_map), warehouse_map, PROFILE)
    results = [dry.trial(seed, keep_reports=True) for seed in range(20)]
    assert sum(r.truly_succeeded for r in results) >= 19
    assert all(r.true_paths[0] for r in results)


def test_same_seed_same_trial(paper_map: Map) -> None:
    dry = DryRun.prepare(compile_mission(TOUR, paper_map), paper_map, PROFILE)
    a, b = dry.trial(7), dry.trial(7)
    assert a.true_paths == b.true_paths and a.believed_paths == b.believed_paths


def test_a_sensor_fault_ends_the_run_and_stops_the_wheels(paper_map: Map) -> None:
    class Faulty(ForcedTurns):
        def drive_to_crossroad(self) -> Segment:
            if self.count == 2:
                return Segment(np.zeros((2, 4)), SegmentEnd.SENSOR_FAULT, detail="cliff 0")
            return super().drive_to_crossroad()

    robot = Faulty(paper_map, "d2", {})
    result = _run(paper_map, TOUR, robot)
    assert result.outcome is Outcome.ROBOT_FAULT and result.detail == "cliff 0"
    assert robot.stopped == 1


def test_trip_log_is_complete_and_readable(paper_map: Map, tmp_path: Path) -> None:
    log_file = tmp_path / "trip.jsonl"
    log = TripLogWriter(str(log_file))
    result = _run(paper_map, TOUR, ForcedTurns(paper_map, "d2", {1: Turn.STRAIGHT}), log=log)
    log.close(result.outcome.value)
    assert not (tmp_path / "trip.jsonl.partial").exists()
    records = [json.loads(line) for line in log_file.read_text().splitlines()]
    assert records[-1] == {"event": "end", "outcome": "success"}
    assert any(r.get("event") == "replan" for r in records)
    segments = read_trip_log(str(log_file))  # the localization reads executor logs as they are
    assert len(segments) == result.crossroads
    assert segments[0].action is None and segments[1].action is not None


def test_a_crash_leaves_only_a_partial_log_of_whole_records(paper_map: Map, tmp_path: Path) -> None:
    class Crashing(ForcedTurns):
        def drive_to_crossroad(self) -> Segment:
            if self.count == 2:
                raise RuntimeError("power cut")
            return super().drive_to_crossroad()

    log_file = tmp_path / "trip.jsonl"
    with TripLogWriter(str(log_file)) as log, pytest.raises(RuntimeError):
        _run(paper_map, TOUR, Crashing(paper_map, "d2", {}), log=log)
    assert not log_file.exists()
    lines = (tmp_path / "trip.jsonl.partial").read_text().splitlines()
    assert lines and all(json.loads(line) for line in lines)  # every line is a whole record


def test_noiseless_tour_with_perfect_turns_ends_where_it_started(paper_map: Map) -> None:
    # The paper's Sec. 5 tour: six forwards drive every path once and come back.
    text = "start on d2\ndrive forward forward forward forward forward forward\n"
    dry = DryRun.prepare(
        compile_mission(text, paper_map),
        paper_map,
        PROFILE,
        noise=NoiseModel.noiseless(),
        perfect_turns=True,
    )
    result = dry.trial(0, keep_samples=True)
    assert result.true_paths == ("d2", "a1", "e2", "b2", "f2", "c2", "d2")
    start = result.samples[1][0, 1:3]
    end = result.samples[-1][-1, 1:3]
    assert np.hypot(*(end - start)) < 0.01
    assert result.drift_m is not None and result.drift_m < 0.01


def test_dry_run_cli_bad_input(tmp_path: Path) -> None:
    mission = tmp_path / "m.mission"
    mission.write_text(f'map "{Path(__file__).parent.parent / "maps" / "paper.yaml"}"\n{TOUR}')
    assert main(["dry-run", str(mission), "--trials", "0"]) == 2
    assert main(["dry-run", str(mission), "--seed", "-1"]) == 2
    assert main(["dry-run", str(tmp_path / "missing.mission")]) == 2


def test_dry_run_cli_monte_carlo_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mission = tmp_path / "m.mission"
    mission.write_text(f'map "{Path(__file__).parent.parent / "maps" / "paper.yaml"}"\n{TOUR}')
    assert main(["dry-run", str(mission), "--trials", "40", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    for key in (
        "trials",
        "successes",
        "success_rate",
        "ci95",
        "mean_crossroads",
        "replans_per_trial",
        "localization_accuracy",
        "outcomes",
    ):
        assert key in doc
    assert doc["trials"] == 40 and doc["ci95"][0] <= doc["success_rate"] <= doc["ci95"][1]
    assert doc["success_rate"] > 0.9


def test_dry_run_cli_single_trial_log_and_plot(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mission = tmp_path / "m.mission"
    mission.write_text(f'map "{Path(__file__).parent.parent / "maps" / "paper.yaml"}"\n{TOUR}')
    code = main(
        [
            "dry-run",
            str(mission),
            "--seed",
            "3",
            "--log",
            str(tmp_path / "t.jsonl"),
            "--plot",
            str(tmp_path / "t.png"),
        ]
    )
    out = capsys.readouterr().out
    assert code == 0 and "outcome: success" in out
    assert (tmp_path / "t.png").read_bytes()[:4] == b"\x89PNG"
    assert (
        main(
            [
                "localize",
                "--map",
                str(Path(__file__).parent.parent / "maps" / "paper.yaml"),
                str(tmp_path / "t.jsonl"),
            ]
        )
        == 0
    )


def test_follow_knocked_off_its_chain_gets_back_onto_it(paper_map: Map) -> None:
    text = "start on d2\nfollow d1 c1 f2 b1\n"
    robot = ForcedTurns(paper_map, "d2", {2: Turn.LEFT})  # at A after d1: a1, not c1
    result = _run(paper_map, text, robot)
    assert result.truly_succeeded and result.replans >= 1
    driven = result.true_paths
    assert driven[2] == "a1" and driven[-1] == "b1"
    # After the detour the rest of the chain is driven in order.
    tail = driven[driven.index("c1") :] if "c1" in driven else driven
    assert tail[:3] == ("c1", "f2", "b1")


def test_localizing_never_drives_into_a_missing_branch(warehouse_map: Map) -> None:
    from roomba_dsl.execute.dryrun import make_replanner
    from roomba_dsl.execute.pilot import Belief, Leg, LegKind, PilotConfig, decide, initial_state
    from roomba_dsl.mission.model import Goal

    legs = (Leg(LegKind.GO, goal=Goal("W1")),)
    config = PilotConfig()
    replan = make_replanner(warehouse_map)
    # Unsure, but most likely arriving at A1 from the packing spur (its stem): no straight.
    unsure = Belief("r2", 0.5, "A1", 0.5)
    _, decision = decide(initial_state(legs, config), legs, unsure, warehouse_map, replan, config)
    assert decision.action is not None and decision.action is not Action.FORWARD
    assert warehouse_map.depart_for("r2", decision.action.intended_turn) is not None
    # Where straight on exists, localizing goes straight on.
    unsure = Belief("a1", 0.5, "A1", 0.5)
    _, decision = decide(initial_state(legs, config), legs, unsure, warehouse_map, replan, config)
    assert decision.action is Action.FORWARD


def test_open_loop_needs_a_known_start(tmp_path: Path) -> None:
    mission = tmp_path / "m.mission"
    mission.write_text(
        f'map "{Path(__file__).parent.parent / "maps" / "paper.yaml"}"\nstart unknown\ngo to C\n'
    )
    assert main(["dry-run", str(mission), "--open-loop"]) == 2
    assert main(["dry-run", str(mission)]) == 0


def test_dry_run_trace_shows_the_wait_where_the_robot_stands(
    capsys: pytest.CaptureFixture[str],
) -> None:
    deliver = Path(__file__).parent.parent / "examples" / "missions" / "deliver.mission"
    assert main(["dry-run", str(deliver), "--seed", "0"]) == 0
    lines = capsys.readouterr().out.splitlines()
    # store -> workstation1, wait 30 s there, back: the wait is on the arrival at W1.
    (at_w1,) = [line for line in lines if "[wait 30 s]" in line]
    assert " m1 " in at_w1 and "[arrived]  [wait 30 s]" in at_w1


def test_a_topological_robot_used_out_of_turn_is_a_robot_error(paper_map: Map) -> None:
    robot = TopologicalRobot(paper_map, "d2", np.random.default_rng(0), PROFILE)
    with pytest.raises(RobotError, match="before the robot reached a crossroad"):
        robot.perform(Action.LEFT)


def test_a_go_leg_acts_through_its_policy(warehouse_map: Map) -> None:
    """Confident anywhere: the policy's action there, with no search; unsure: localize."""
    from roomba_dsl.execute.acting import LegPolicy
    from roomba_dsl.execute.dryrun import make_replanner
    from roomba_dsl.execute.pilot import Belief, Leg, LegKind, PilotConfig, decide, initial_state
    from roomba_dsl.mission.model import Goal
    from roomba_dsl.mission.policy import solve_goal

    goal = Goal("W1")
    policy = solve_goal(warehouse_map, goal)
    legs = (Leg(LegKind.GO, goal=goal, policy=LegPolicy(policy)),)
    config = PilotConfig()
    replan = make_replanner(warehouse_map)
    start = initial_state(legs, config)
    for path in sorted(warehouse_map.directed_paths):
        if warehouse_map.directed_paths[path].destination == "W1":
            continue
        sure = Belief(path, 0.99, warehouse_map.directed_paths[path].destination, 0.99)
        _, decision = decide(start, legs, sure, warehouse_map, replan, config)
        assert decision.action is policy.action(path), path
    # Unsure: localize, straight on where there is a straight branch.
    unsure = Belief("a1", 0.5, "A1", 0.5)
    _, decision = decide(start, legs, unsure, warehouse_map, replan, config)
    assert decision.action is Action.FORWARD

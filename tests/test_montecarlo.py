"""Monte Carlo in lock step: every trial is the sequential trial of its seed, whatever
the batch; Ctrl-C keeps a summary of the trials finished; workers change nothing."""

from __future__ import annotations

import os
import signal
from collections.abc import Iterable
from dataclasses import replace
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from roomba_dsl.execute.dryrun import DryRun
from roomba_dsl.execute.pool import auto_workers, run_lockstep, run_trials
from roomba_dsl.execute.result import RunResult
from roomba_dsl.execute.stats import summarize
from roomba_dsl.localize.profile import load_profile
from roomba_dsl.map.model import Action, Map
from roomba_dsl.mission.load import compile_mission_file
from roomba_dsl.mission.model import DRIVING_TASKS, Goal, Step
from roomba_dsl.sim.noise import NoiseModel
from roomba_dsl.sim.topological import TurnModel

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "examples" / "missions"
PROFILE = load_profile()


@lru_cache(maxsize=32)
def _dry(
    mission: str,
    open_loop: bool,
    *,
    perfect_turns: bool = False,
    burst_p: float = 0.0,
) -> DryRun:
    compiled = compile_mission_file(str(MISSIONS / mission), None)
    return DryRun.prepare(
        compiled.plan,
        compiled.the_map,
        PROFILE,
        open_loop=open_loop,
        perfect_turns=perfect_turns,
        noise=NoiseModel(burst_p=burst_p),
    )


def _alone(dry: DryRun, seeds: Iterable[int]) -> list[RunResult]:
    """The single trials of ``seeds``, by the executor on a TopologicalRobot."""
    return [dry.trial(seed, keep_reports=False) for seed in seeds]


EXAMPLES = sorted(m.name for m in MISSIONS.glob("*.mission"))


@pytest.mark.parametrize("open_loop", [False, True], ids=["closed", "open"])
@pytest.mark.parametrize("mission", EXAMPLES)
def test_every_example_mission_runs_the_same_trials_in_lock_step(
    mission: str, open_loop: bool
) -> None:
    # The two drivers of the one crossroad step: the executor on one robot, and the
    # lock step with its batched noise and filter. Whole results, bit for bit.
    plan = _dry(mission, False).plan
    if not any(isinstance(task, DRIVING_TASKS) for task in plan.tasks):
        pytest.skip("nothing to drive")
    if open_loop and plan.start is None:
        pytest.skip("open loop needs a known start")
    dry = _dry(mission, open_loop)
    seeds = [*range(12), 987_654_321, 2**40 + 3]
    batched, complete = run_lockstep(dry, seeds, slots=5)
    assert complete
    assert batched == _alone(dry, seeds)
    assert len({r.true_paths for r in batched}) > 1  # the seeds drove different routes


@pytest.mark.slow  # 200 seeds each; the fast subset has every mission, fewer seeds
@pytest.mark.parametrize("open_loop", [False, True], ids=["closed", "open"])
@pytest.mark.parametrize(
    "mission", ["paper-rounds.mission", "paper-table3.mission", "deliver.mission"]
)
def test_every_batched_trial_is_the_sequential_trial_of_its_seed(
    mission: str, open_loop: bool
) -> None:
    dry = _dry(mission, open_loop)
    seeds = range(1000, 1200)
    # 37 slots: trials end at different crossroads and new ones join mid-run.
    batched, complete = run_lockstep(dry, seeds, slots=37)
    assert complete and len(batched) == len(seeds)
    for seed, result, alone in zip(seeds, batched, _alone(dry, seeds), strict=True):
        assert result == alone, f"seed {seed}"
        assert result.reports == ()
    if not open_loop:
        # Not a vacuous match: the trials mis-turned, replanned and differ from each other.
        assert sum(r.replans for r in batched) > 0
        assert len({r.true_paths for r in batched}) > 10


@pytest.mark.parametrize(
    ("mission", "options"),
    [
        ("localize-then-go.mission", {}),  # start unknown: the true start is drawn too
        ("paper-tour.mission", {"perfect_turns": True}),
        ("paper-rounds.mission", {"burst_p": 0.3}),  # slip bursts draw more numbers
    ],
)
def test_batched_trials_match_with_unknown_starts_perfect_turns_and_bursts(
    mission: str, options: dict[str, object]
) -> None:
    dry = _dry(mission, False, **options)  # type: ignore[arg-type]
    seeds = range(40)
    batched, _ = run_lockstep(dry, seeds, slots=7)
    assert batched == _alone(dry, seeds)


def test_trials_summarize_the_same_trials_as_one_at_a_time() -> None:
    dry = _dry("paper-rounds.mission", False)
    summary, complete = dry.trials(120, 5, workers=1, slots=16)
    assert complete
    assert summary == summarize(_alone(dry, range(5, 125)))


def test_workers_give_the_same_results_in_the_same_order() -> None:
    dry = _dry("deliver.mission", False)
    alone, _ = run_trials(dry, range(90), workers=1, slots=8)
    seen: list[tuple[int, int]] = []
    split, complete = run_trials(
        dry, range(90), workers=2, slots=8, progress=lambda d, n: seen.append((d, n))
    )
    assert complete
    assert split == alone
    assert seen[-1] == (90, 90) and [d for d, _ in seen] == sorted(d for d, _ in seen)


def test_auto_workers_follow_the_planned_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """Two workers where each gets enough crossroads to pay for its fork: many short
    trials or a few long ones; one for small runs and for a single trial."""
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    assert auto_workers(10) == 1
    assert auto_workers(1000, 12) == 1
    assert auto_workers(2000, 12) == 2
    assert auto_workers(3000, 3) == 1
    assert auto_workers(100, 820) == 2
    assert auto_workers(1, 100_000) == 1
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0}, raising=False)
    assert auto_workers(100_000) == 1


class _Interrupt:
    """A progress callback that presses Ctrl-C at its ``after``-th call."""

    def __init__(self, after: int) -> None:
        self.after = after
        self.calls = 0

    def __call__(self, done: int, total: int) -> None:
        self.calls += 1
        if self.calls >= self.after:
            raise KeyboardInterrupt


@pytest.mark.parametrize("workers", [1, 2])
def test_ctrl_c_finishes_the_trials_in_flight_and_starts_no_more(workers: int) -> None:
    dry = _dry("paper-table3.mission", False)
    interrupt = _Interrupt(5)
    results, complete = run_trials(dry, range(400), workers=workers, slots=20, progress=interrupt)
    assert not complete
    # Every trial started finished: an unbroken run of seeds, not the short trials
    # that happened to end first.
    assert 20 <= len(results) < 400
    assert results == _alone(dry, range(len(results)))
    assert max(r.crossroads for r in results) > 19  # long trials too


def test_a_real_ctrl_c_is_the_same_as_one_from_progress() -> None:
    dry = _dry("paper-rounds.mission", False)

    def press_ctrl_c(done: int, total: int) -> None:
        if done >= 30:
            os.kill(os.getpid(), signal.SIGINT)

    results, complete = run_trials(dry, range(500), workers=1, slots=25, progress=press_ctrl_c)
    assert not complete and 30 <= len(results) < 500
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handler restored


@pytest.mark.slow  # forks two workers that die, then reruns their trials
def test_trials_of_a_worker_that_dies_are_run_here() -> None:
    dry = _dry("paper-table3.mission", False)
    parent = os.getpid()

    def dies_in_a_worker(arrive_on: str, goal: Goal) -> tuple[Step, ...] | None:
        if os.getpid() != parent:
            os._exit(3)  # as if killed: no result, no exception sent
        return dry.replan(arrive_on, goal)

    doomed = replace(dry, replan=dies_in_a_worker)
    results, complete = run_trials(doomed, range(60), workers=2, slots=8)
    assert complete
    assert results == _alone(dry, range(60))


def test_ctrl_c_in_trials_returns_a_partial_summary() -> None:
    dry = _dry("paper-rounds.mission", False)
    summary, complete = dry.trials(300, 0, _Interrupt(3), workers=1, slots=25)
    assert not complete
    assert 0 < summary.trials < 300
    assert len(summary.crossroads) == summary.trials


def test_ctrl_c_before_any_trial_finished_is_raised() -> None:
    dry = _dry("paper-table3.mission", False)

    def interrupted(arrive_on: str, goal: object) -> None:
        raise KeyboardInterrupt

    # Every closed-loop trial of the Table 3 drive mis-turns and replans at some point;
    # a KeyboardInterrupt in the middle of a step is a second Ctrl-C: stop at once.
    with pytest.raises(KeyboardInterrupt):
        replace(dry, replan=interrupted).trials(50, 0, workers=1, slots=64)


def test_turn_model_draws_as_rng_choice_does(paper_map: Map) -> None:
    turns = TurnModel(paper_map)
    for seed in range(300):
        mine, theirs = np.random.default_rng(seed), np.random.default_rng(seed)
        for arrived in ("a1", "c2", "d1", "f2"):
            for action in Action:
                exits = paper_map.exits(arrived, action)
                p = np.array([e.p for e in exits])
                expected = exits[int(theirs.choice(len(exits), p=p / p.sum()))]
                assert turns.draw(arrived, action, mine) == expected
        assert mine.random() == theirs.random()  # the generators stay in step

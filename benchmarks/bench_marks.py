"""Figure: the localisability check and the tape marks it proposes (issue 13).

For each scenario: the check's warnings without marks, the marks
``validate --propose-marks`` proposes (and its time), then the closed loop over
``--trials`` dry-run trials (lock step, seeds 0..N-1) without and with the marks:
success, ``wrong_place`` and the outcomes. Beside them, the confidence the check
predicts on arriving at each crossroad the mission must confirm, against what the filter
really had there in ``--measure`` sequential trials (every arrival at that crossroad,
p(at it) from the executor's report): on the project's noise model, and on the second
odometry world (sim/foreign_floor.py, with its own, worse mark reading).

Scenarios: the issue's map (maps/lookalike.yaml: the dock D at the end of a 2.0 m
straight spur, a second 2.0 m straight spur elsewhere) with
examples/missions/lookalike-dock.mission (``start unknown``, ``go to dock``); the
generated 30x30 grid (``roomba-dsl map generate --grid 30x30``, seed 0, and
``--seeds`` more, ``--seed-trials`` each) with a mission from ``e0_0h2`` to its four
stations in turn; and ``unknown30``: the same grid and stations from ``start unknown``,
where the greedy stops short, with a third map beside the two: the greedy's marks and
those :func:`~roomba_dsl.localize.lint.marked_share` lays on a share of the crossroads
(the pilot's budget raised to ``UNKNOWN_BUDGET`` crossroads, and the crossroads it took
to localize printed).

Then the check's cost on the 100x100 grid: CPU seconds of loading the map (all
``validate`` did before), of validate's check of its four stations (the model, the
settled arrivals, the spans; the hints' proposal is over its budget there), and of
compile's check of a 100-goal mission (as benchmarks/bench_compile.py writes it),
medians of ``--runs``; and ``validate`` and ``compile --json`` end to end, wall and
CPU.

Targets (issue 13): >= 99.5 % success and 0 wrong_place with the marks, a warning (not
silence) without them; the check under 1 s more for ``validate`` on the 100x100 grid.

    .venv/bin/python benchmarks/bench_marks.py [--trials 1000] [--measure 200] [--runs 5]
        [--seeds 2] [--from-seed 0] [--seed-trials N] [--scenario NAME]
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from roomba_dsl.cli.lookalikes import mission_needs
from roomba_dsl.contract import Segment, SegmentEnd
from roomba_dsl.execute.dryrun import DryRun
from roomba_dsl.execute.pilot import PilotConfig
from roomba_dsl.localize.lint import (
    SHARES,
    Need,
    ProposedMark,
    lookalike_warnings,
    marked_share,
    propose_marks,
    settle,
)
from roomba_dsl.localize.localisability import DEPTH, Confidence, LookalikeModel
from roomba_dsl.localize.odometry import Pose
from roomba_dsl.localize.profile import load_profile
from roomba_dsl.map.generate import generate_grid
from roomba_dsl.map.load import load_map_bytes, map_from_document
from roomba_dsl.map.model import Action, Map, Turn
from roomba_dsl.map.yamlio import load_yaml
from roomba_dsl.mission.compile import compile_mission
from roomba_dsl.sim.foreign_floor import ForeignFloor
from roomba_dsl.sim.noise import Track
from roomba_dsl.sim.topological import TurnModel

ROOT = Path(__file__).resolve().parent.parent
PROFILE = load_profile()
CLI = [sys.executable, "-m", "roomba_dsl"]


@dataclass(frozen=True)
class Scenario:
    name: str
    document: dict[str, Any]
    """The map as values, to lay the proposed marks into."""
    mission: str
    """The mission's text (without its map line)."""
    config: PilotConfig = field(default_factory=PilotConfig)
    """The pilot's settings for the closed loop."""


def lookalike_scenario(_seed: int) -> Scenario:
    data = (ROOT / "maps" / "lookalike.yaml").read_bytes()
    located, _ = load_yaml("maps/lookalike.yaml", data)
    assert located is not None
    text = (ROOT / "examples" / "missions" / "lookalike-dock.mission").read_text()
    mission = "".join(line + "\n" for line in text.splitlines() if not line.startswith("map "))
    return Scenario("lookalike (issue 13)", dict(located.value), mission)


STATIONS = "".join(f"go to {s}\n" for s in ("workstation1", "charger", "workstation2", "store"))


def grid_scenario(seed: int) -> Scenario:
    document = generate_grid(30, 30, seed=seed)
    return Scenario(f"grid 30x30 seed {seed}", document, f"start on e0_0h2\n{STATIONS}")


UNKNOWN_BUDGET = 500
"""Crossroads the pilot may take from an unknown start: its own budget for `start
unknown` (the planned crossroads, none before it knows where it is, times 3, plus
slack and 20 to localize) is about 30 on any map, where the route to the grid's four
stations is about 210."""


def unknown_scenario(seed: int) -> Scenario:
    """The grid put down anywhere: what the greedy gives, and marks at a share of it."""
    document = generate_grid(30, 30, seed=seed)
    mission = f"start unknown\n{STATIONS}"
    config = PilotConfig(localize_budget=UNKNOWN_BUDGET)
    return Scenario(f"grid 30x30 seed {seed}, start unknown", document, mission, config)


def with_marks(document: dict[str, Any], marks: Sequence[ProposedMark]) -> dict[str, Any]:
    crossroads = {name: dict(value) for name, value in document["crossroads"].items()}
    for mark in marks:
        crossroads[mark.crossroad]["mark"] = mark.stripes
    return {**document, "crossroads": crossroads}


# -- the closed loop on the second odometry world ----------------------------------------


class FloorRobot:
    """The topological robot's turns on :class:`ForeignFloor`'s odometry and mark reading."""

    def __init__(self, the_map: Map, start: str, rng: np.random.Generator) -> None:
        self._map, self._rng, self._floor = the_map, rng, ForeignFloor()
        self._turns = TurnModel(the_map)
        self._next, self._arrived = start, ""
        self._track = Track(pose=Pose(0.0, 0.0, 0.0))
        self._turn: Turn | None = None

    def drive_to_crossroad(self) -> Segment:
        geometry = self._map.directed_paths[self._next].geometry
        samples, self._track = self._floor.drive(geometry, self._track, self._rng, PROFILE)
        self._arrived = self._next
        stripes = None
        if self._map.arrival_marks:
            mark = self._map.arrival_mark(self._arrived)
            stripes = self._floor.read_stripes(mark, self._rng, PROFILE)
        turn, self._turn = self._turn, None
        return Segment(
            samples, SegmentEnd.CROSSROAD, true_path=self._arrived, true_turn=turn, stripes=stripes
        )

    def perform(self, action: Action) -> None:
        chosen = self._turns.draw(self._arrived, action, self._rng)
        self._next, self._turn = chosen.depart_on.name, chosen.turn

    def wait(self, seconds: float) -> None:
        del seconds

    def stop(self) -> None:
        return None


def measured_arrivals(
    dry: DryRun, targets: Sequence[str], trials: int, *, foreign: bool
) -> tuple[dict[str, list[float]], dict[str, int]]:
    """p(at c) the filter had at every true arrival at each target ``c`` (0 when ``c``
    was not among its two likeliest crossroads), and the outcomes of the trials."""
    seen: dict[str, list[float]] = {c: [] for c in targets}
    outcomes: dict[str, int] = {}
    for seed in range(trials):
        if foreign:
            rng = np.random.default_rng(seed)
            result = dry.run_on(FloorRobot(dry.the_map, dry.true_start(rng), rng))
        else:
            result = dry.trial(seed)
        label = result.outcome.value
        if result.legs_reached is not None and not all(result.legs_reached):
            label = "wrong_place"
        outcomes[label] = outcomes.get(label, 0) + 1
        for report in result.reports:
            assert report.true_path is not None
            here = dry.the_map.directed_paths[report.true_path].destination
            if here in seen:
                seen[here].append(dict(report.top_crossroads).get(here, 0.0))
    return seen, outcomes


# -- one scenario ------------------------------------------------------------------------


def cpu_s(work: Callable[[], object]) -> tuple[float, Any]:
    started = time.process_time()
    out = work()
    return time.process_time() - started, out


def report(scenario: Scenario, trials: int, measure: int) -> bool:
    bare = map_from_document(scenario.document)
    plan = compile_mission(scenario.mission, bare)
    needs = mission_needs(plan)
    check_s, model_and_results = cpu_s(lambda: _check(bare, needs))
    model, results = model_and_results
    propose_s, proposal = cpu_s(lambda: propose_marks(model, needs, PROFILE.marks))
    warnings = lookalike_warnings(zip(needs, results, strict=True), {}, proposal)
    print(f"\n== {scenario.name}: {scenario.mission.strip().replace(chr(10), '; ')}")
    print(
        f"  check: {len(warnings)} warning(s) {sorted({w.code for w in warnings})} "
        f"in {check_s:.2f} s CPU; proposed {len(proposal.marks)} mark(s) "
        + ", ".join(f"{m.crossroad}: {m.stripes}" for m in proposal.marks)
        + f" in {propose_s:.2f} s CPU"
        + ("" if proposal.complete else " (needs still short)")
    )
    for need, before, after in zip(needs, proposal.before, proposal.after, strict=True):
        print(
            f"    {need.crossroad or 'put down anywhere'}: p {before.mean:.2f} -> "
            f"{after.mean:.2f}, one in ten {before.low:.2f} -> {after.low:.2f}"
        )
    maps = [
        ("without marks", bare),
        ("with the marks", map_from_document(with_marks(scenario.document, proposal.marks))),
    ]
    share = proposal.anywhere
    if share is not None:
        print(
            f"  put down anywhere, marks at {share.marked} of {share.crossroads} crossroads "
            f"(random counts): p {share.confidence.mean:.2f}, one in ten "
            f"{share.confidence.low:.2f}{'' if share.met else ', still short'}"
        )
        _share_curve(model, len(model.crossroads))
        laid = with_marks(scenario.document, [*proposal.marks, *share.laid])
        maps.append((f"{len(share.laid)} more marks", map_from_document(laid)))
    ok = bool(warnings)
    for label, the_map in maps:
        plan = compile_mission(scenario.mission, the_map)
        dry = DryRun.prepare(plan, the_map, PROFILE, config=scenario.config)
        summary, _ = dry.trials(trials, 0)
        wrong = summary.outcomes.get("wrong_place", 0)
        print(
            f"  {label:15s} {summary.trials} trials: success {summary.success_rate:.1%} "
            f"(95% CI {summary.ci95[0]:.1%}..{summary.ci95[1]:.1%}), wrong_place {wrong}, "
            f"mean crossroads {summary.mean_crossroads:.1f}"
            + (
                f" ({summary.localize_steps_per_trial:.1f} to localize)"
                if plan.localize_first
                else ""
            )
            + f", outcomes {summary.outcomes}"
        )
        if label == "with the marks" and proposal.complete:
            ok = ok and summary.success_rate >= 0.995 and wrong == 0
        _compare(dry, needs, measure)
    return ok


def _share_curve(model: LookalikeModel, crossroads: int) -> None:
    """Put down anywhere, with marks at each share ``marked_share`` tries (of the map
    without the greedy's marks; a need never met, so that it goes through them all)."""
    never = Need(None, 2.0)
    for k in range(1, len(SHARES) + 1):
        share_s, found = cpu_s(
            lambda k=k: marked_share(model, never, PROFILE.marks, shares=SHARES[:k])
        )
        print(
            f"    marks at {found.marked} of {crossroads} ({len(found.laid)} with room): p "
            f"{found.confidence.mean:.2f}, one in ten {found.confidence.low:.2f} "
            f"({share_s:.2f} s CPU)"
        )


def _check(the_map: Map, needs: Sequence[Need]) -> tuple[LookalikeModel, tuple[Confidence, ...]]:
    """What `validate` computes for the warnings (before the hints' proposal)."""
    model = LookalikeModel.build(the_map, PROFILE)
    return model, settle(model, needs)


def _compare(dry: DryRun, needs: Sequence[Need], trials: int) -> None:
    """The check's prediction beside the filter's p(at c) on arrival, on both worlds."""
    targets = [n.crossroad for n in needs if n.crossroad is not None]
    if not targets or trials == 0:
        return
    model = LookalikeModel.build(dry.the_map, PROFILE)
    predicted = {c: Need(c, 0.0).evaluate(model, DEPTH, 64) for c in targets}
    for world in ("noise", "foreign"):
        seen, outcomes = measured_arrivals(dry, targets, trials, foreign=world == "foreign")
        parts = []
        for c in targets:
            values = np.array(seen[c])
            sure = np.mean(values >= 0.95) if values.size else 0.0
            got = f"{np.mean(values):.2f} ({sure:.0%} >= 0.95, n={values.size})"
            parts.append(
                f"{c} predicted {predicted[c].mean:.2f}, measured {got if values.size else '-'}"
            )
        print(f"    {world:7s} {trials} trials {outcomes}: " + "; ".join(parts))


# -- the check's cost on the 100x100 grid ------------------------------------------------


def speed(runs: int) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "grid100.yaml")
        command = [*CLI, "map", "generate", "--grid", "100x100", "--out", path]
        subprocess.run(command, check=True, capture_output=True)
        data = Path(path).read_bytes()
        loaded = load_map_bytes(path, data, PROFILE.marks.layout)
        mission = os.path.join(folder, "goals.mission")
        Path(mission).write_text(_goals_mission(loaded, 100))
        load, check, goals = [], [], []
        validate: tuple[list[float], list[float]] = ([], [])
        compile_: tuple[list[float], list[float]] = ([], [])
        plan = compile_mission(Path(mission).read_text(), loaded)
        for _ in range(runs):
            load_s, loaded = cpu_s(lambda: load_map_bytes(path, data, PROFILE.marks.layout))
            load.append(load_s)
            check.append(cpu_s(lambda m=loaded: _validate_check(path, data, m))[0])
            goals.append(cpu_s(lambda m=loaded: _compile_check(path, data, m, plan))[0])
            _end_to_end([*CLI, "validate", path], *validate)
            _end_to_end([*CLI, "compile", mission, "--map", path, "--json"], *compile_)
    print(f"\n== the check's cost, 100x100 grid ({runs} runs, medians, ranges in brackets)")
    print(f"  load and check the map (validate before): {_med(load)} CPU")
    print(f"  the localisability check added (4 stations): {_med(check)} CPU")
    print(
        f"  `roomba-dsl validate grid100.yaml`:        {_med(validate[0])} wall, "
        f"{_med(validate[1])} CPU"
    )
    print(f"  compile's check of a 100-goal mission:     {_med(goals)} CPU")
    print(
        f"  `roomba-dsl compile goals.mission --map grid100.yaml --json`: "
        f"{_med(compile_[0])} wall, {_med(compile_[1])} CPU"
    )
    print(f"  ({_load_average()})")


def _goals_mission(the_map: Map, goals: int) -> str:
    """`start on` and ``goals`` `go to` lines to seeded random crossroads (as
    bench_compile.py writes it)."""
    rng = random.Random(0)
    crossroads = sorted(the_map.crossroads)
    start = the_map.arriving(crossroads[0])[0].name
    return f"start on {start}\n" + "".join(
        f"go to {rng.choice(crossroads)}\n" for _ in range(goals)
    )


def _end_to_end(argv: list[str], wall: list[float], cpu: list[float]) -> None:
    before = os.times()
    started = time.perf_counter()
    subprocess.run(argv, capture_output=True, check=False)
    wall.append(time.perf_counter() - started)
    after = os.times()
    cpu.append(
        after.children_user - before.children_user + after.children_system - before.children_system
    )


def _validate_check(path: str, data: bytes, the_map: Map) -> object:
    import numpy  # noqa: F401  (what validate now imports: counted in its CPU time above)

    from roomba_dsl.cli.lookalikes import check_lookalikes, station_needs

    return check_lookalikes(path, data, the_map, PROFILE, station_needs(the_map))


def _compile_check(path: str, data: bytes, the_map: Map, plan: Any) -> object:
    from roomba_dsl.cli.lookalikes import check_lookalikes

    return check_lookalikes(path, data, the_map, PROFILE, mission_needs(plan), mission=True)[0]


def _med(values: list[float]) -> str:
    return f"{statistics.median(values):.2f} s ({min(values):.2f}-{max(values):.2f})"


def _load_average() -> str:
    try:
        one, five, _ = os.getloadavg()
    except OSError:
        return "load average unknown"
    return f"load average {one:.1f} / {five:.1f}"


SCENARIOS: dict[str, Callable[[int], Scenario]] = {
    "lookalike": lookalike_scenario,
    "grid30": grid_scenario,
    "unknown30": unknown_scenario,
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=1000, help="dry-run trials per run")
    parser.add_argument("--measure", type=int, default=200, help="trials for the comparison")
    parser.add_argument("--seeds", type=int, default=2, help="more 30x30 grids (seeds 1..)")
    parser.add_argument("--from-seed", type=int, default=0, help="the first 30x30 grid seed")
    parser.add_argument(
        "--seed-trials", type=int, default=None, help="trials on those (default: --trials)"
    )
    parser.add_argument("--runs", type=int, default=3, help="runs of the speed figure")
    parser.add_argument(
        "--scenario", choices=[*SCENARIOS, "all", "none"], default="all", help="none: speed only"
    )
    args = parser.parse_args(argv)
    print(f"command: {' '.join([Path(sys.argv[0]).name, *(argv or sys.argv[1:])])}")
    ok = True
    chosen = {
        "all": SCENARIOS,
        "none": {},
        **{name: {name: make} for name, make in SCENARIOS.items()},
    }[args.scenario]
    for name, make in chosen.items():
        seeds = range(args.from_seed, 1 + args.seeds) if name == "grid30" else range(1)
        for seed in seeds:
            more = args.seed_trials or args.trials
            trials = args.trials if seed == 0 else more
            measure = args.measure if seed == 0 else args.measure // 4
            ok = report(make(seed), trials, measure) and ok
    if args.runs:
        speed(args.runs)
    print("\ntargets met" if ok else "\nTARGET MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

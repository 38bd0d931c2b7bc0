"""`roomba-dsl compile`: human, JSON and action-code output; errors; exit codes."""

from __future__ import annotations

import gc
import json
import math
import weakref
from pathlib import Path

import pytest

from roomba_dsl.cli import main

ROOT = Path(__file__).resolve().parent.parent
TOUR = str(ROOT / "examples" / "missions" / "paper-tour.mission")
PAPER = str(ROOT / "maps" / "paper.yaml")
DELIVER = str(ROOT / "examples" / "missions" / "deliver.mission")


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(["compile", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def write(tmp_path: Path, text: str, name: str = "m.mission") -> str:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


def test_human_output_has_a_line_per_step_and_totals(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, TOUR)
    assert code == 0 and err == ""
    lines = [line.strip() for line in out.splitlines()]
    assert "A  arrive d2  forward (1)  depart a1  p=0.75" in lines
    assert lines[-1].startswith("6 steps, 22.20 m, p_success=0.178")


def test_actions_prints_the_paper_code_row(capsys: pytest.CaptureFixture[str]) -> None:
    assert run(capsys, TOUR, "--actions") == (0, "1 1 1 1 1 1\n", "")


def test_json_output(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, TOUR, "--json")
    doc = json.loads(out)
    assert code == 0
    assert doc["steps"][0] == {
        "crossroad": "A",
        "arrive_on": "d2",
        "action": "forward",
        "code": 1,
        "depart_on": "a1",
        "p": 0.75,
        "task": 0,
    }
    assert doc["length_m"] == pytest.approx(22.2)
    assert doc["p_success"] == pytest.approx(0.75**6)
    assert doc["actions"] == [1] * 6


def test_wait_and_stop_show_between_steps(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    mission = write(tmp_path, "start on d2\nwait 5 s\ndrive forward\nstop\n")
    code, out, _ = run(capsys, mission, "--map", PAPER)
    assert code == 0
    body = [line.strip() for line in out.splitlines()[2:-1]]
    assert body == ["wait 5 s", "A  arrive d2  forward (1)  depart a1  p=0.75", "stop"]


def test_syntax_error_is_rendered_with_caret_and_hint(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    mission = write(tmp_path, "start on d2\ngo A to C\n")
    code, out, err = run(capsys, mission, "--map", PAPER)
    assert code == 1 and out == ""
    assert f"{mission}:2:6: error[S101]: expected '->' after 'A', found 'to'" in err
    assert "   2 | go A to C" in err
    assert "hint: put '->'" in err
    assert "Traceback" not in err


def test_semantic_errors_all_reported(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    mission = write(tmp_path, "start on d2\ngo to Q\ndrive sideways\n")
    code, _, err = run(capsys, mission, "--map", PAPER)
    assert code == 1
    assert "m.mission:2:7: error[E201]" in err and "m.mission:3:7: error[E205]" in err


def test_errors_as_json(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    mission = write(tmp_path, "start on d2\ngo to Q\n")
    code, out, _ = run(capsys, mission, "--map", PAPER, "--json")
    assert code == 1
    (diag,) = json.loads(out)
    assert (diag["code"], diag["line"], diag["column"]) == ("E201", 2, 7)


def test_map_statement_is_relative_to_the_mission(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "p.yaml").write_text(Path(PAPER).read_text("utf-8"), "utf-8")
    (tmp_path / "sub").mkdir()
    mission = write(tmp_path / "sub", 'map "../maps/p.yaml"\nstart on d2\ndrive forward\n')
    assert run(capsys, mission, "--actions") == (0, "1\n", "")


def test_a_missing_map_of_the_mission_points_at_its_map_statement(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    mission = write(tmp_path, '# deliveries\nmap "../maps/p.yaml"\nstart on d2\n')
    code, _, err = run(capsys, mission)
    assert code == 2
    assert f"{mission}:2:1: cannot read the mission's map '../maps/p.yaml'" in err
    assert str(tmp_path.parent / "maps" / "p.yaml") in err  # where it looked
    assert "mission file's folder" in err


def test_command_line_map_wins_and_the_clash_is_reported(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    mission = write(tmp_path, 'map "nowhere.yaml"\nstart on d2\ndrive forward\n')
    code, out, err = run(capsys, mission, "--map", PAPER, "--actions")
    assert (code, out) == (0, "1\n")
    assert "warning[W401]: --map" in err and "nowhere.yaml" in err


def test_the_clash_is_reported_when_the_compile_then_fails(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    # The other map is the likely reason the names are unknown: both are shown.
    mission = write(tmp_path, 'map "lab.yaml"\nstart on d2\ngo to kitchen\n')
    code, _, err = run(capsys, mission, "--map", PAPER)
    assert code == 1
    assert f"{mission}:1:1: warning[W401]: --map {PAPER} wins" in err
    assert "error[E201]" in err and "kitchen" in err
    assert err.index("W401") < err.index("E201")


def test_no_map_is_a_usage_error(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, _, err = run(capsys, write(tmp_path, "stop\n"))
    assert code == 2
    assert "no map" in err and "--map" in err


@pytest.mark.parametrize("target", ["missing.mission", "."])
def test_unreadable_mission_is_a_usage_error(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, target: str
) -> None:
    code, _, err = run(capsys, str(tmp_path / target), "--map", PAPER)
    assert code == 2 and err.startswith("error: ")


def test_bad_map_is_reported_as_the_maps_error(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("version: 1\nname: x\ncrossroads: {}\n", "utf-8")
    code, _, err = run(capsys, write(tmp_path, "stop\n"), "--map", str(bad))
    assert code == 1 and "bad.yaml" in err


def test_not_utf8_is_an_input_error(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "m.mission"
    path.write_bytes(b"start on d2\ndrive \xff\n")
    code, _, err = run(capsys, str(path), "--map", PAPER)
    assert code == 1 and "error[S104]" in err


def test_an_over_long_mission_is_refused_where_it_crosses_the_limit(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    path = tmp_path / "long.mission"
    path.write_text("start on d2\n" + "drive forward\n" * 300_000, "utf-8")  # 4.2 MB
    code, _, err = run(capsys, str(path), "--map", PAPER)
    assert code == 1
    assert f"{path}:71429:1: error[S105]: the mission is longer than 1,000,000 bytes" in err


def test_localize_first_plan_lists_what_follows(capsys: pytest.CaptureFixture[str]) -> None:
    mission = str(ROOT / "examples" / "missions" / "localize-then-go.mission")
    code, out, _ = run(capsys, mission)
    assert code == 0
    assert "localizes first" in out and "go to C (optimize reliability)" in out
    code, out, err = run(capsys, mission, "--actions")
    assert (code, out) == (0, "\n") and "after localizing" in err


def test_warnings_go_to_stderr(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, out, err = run(capsys, write(tmp_path, "go A -> C\n"), "--map", PAPER, "--actions")
    assert code == 0 and out.strip()
    assert "warning[W402]" in err and "start on" in err


# -- --plot ---------------------------------------------------------------------------


def test_plot_draws_the_route_and_keeps_stdout_the_plan(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "deliver.png"
    code, stdout, err = run(capsys, DELIVER, "--actions", "--plot", str(out))
    assert (code, stdout) == (0, "2 3 4 3 2 4 3 4\n")
    assert f"wrote {out}" in err
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    ("out", "message"),
    [("route.gif", "unknown picture format .gif"), ("route", "unknown picture format (none)")],
)
def test_a_bad_plot_file_is_refused_before_compiling(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, out: str, message: str
) -> None:
    # The mission is wrong too: the plot option is checked first, so exit 2, not 1.
    mission = write(tmp_path, f'map "{PAPER}"\nstart on d2\ngo to Q\n')
    code, stdout, err = run(capsys, mission, "--plot", str(tmp_path / out))
    assert (code, stdout) == (2, "")
    assert message in err and not (tmp_path / out).exists()


def test_plot_without_matplotlib_says_how_to_get_it(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util,
        "find_spec",
        lambda name, *a: None if name == "matplotlib" else real(name, *a),
    )
    code, _, err = run(capsys, TOUR, "--plot", str(tmp_path / "x.png"))
    assert code == 2
    assert "--plot needs matplotlib" in err and "pip install 'roomba-dsl[plot]'" in err


def test_a_long_routes_odds_are_carried_as_a_logarithm(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    # 1,500 laps of six forward steps (p = 0.75 each): 0.75^9000 is 10^-1124.5, far
    # below the smallest float.
    lap = "drive forward forward forward forward forward forward"
    mission = write(tmp_path, f'map "{PAPER}"\nstart on d2\nrepeat 1500 {{\n  {lap}\n}}\n')
    code, out, _ = run(capsys, mission, "--json")
    doc = json.loads(out)
    assert code == 0 and len(doc["steps"]) == 9000
    assert doc["p_success"] == 0.0
    assert doc["log10_p_success"] == pytest.approx(9000 * math.log10(0.75), abs=1e-6)
    code, out, _ = run(capsys, mission)
    assert out.splitlines()[-1].startswith("9000 steps, ") and "p_success=10^-1124 " in out


def test_a_short_routes_odds_are_plain(capsys: pytest.CaptureFixture[str]) -> None:
    doc = json.loads(run(capsys, TOUR, "--json")[1])
    assert doc["log10_p_success"] == pytest.approx(6 * math.log10(0.75))


def test_compile_adds_the_closed_loops_outlook(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """Beside the nominal route: the policy's expected crossroads, the give-up budget and
    p(done within it); a `follow` has no policy, so no outlook."""
    from roomba_dsl.map.load import load_map
    from roomba_dsl.mission.model import Goal
    from roomba_dsl.mission.policy import solve_goal

    mission = tmp_path / "go.mission"
    mission.write_text("start on d2\ngo to C\n")
    code, out, _ = run(capsys, str(mission), "--map", PAPER, "--json")
    assert code == 0
    outlook = json.loads(out)["closed_loop"]
    expected = solve_goal(load_map(PAPER), Goal("C")).expected_crossroads("d2")
    assert outlook["expected_crossroads"] == pytest.approx(expected, abs=1e-3)
    assert 0.999 <= outlook["p_done_within_budget"] <= 1.0
    code, out, _ = run(capsys, str(mission), "--map", PAPER)
    assert f"gives up after {outlook['budget_crossroads']} crossroads" in out
    mission.write_text("start on d2\nfollow d1 c1\n")
    code, out, _ = run(capsys, str(mission), "--map", PAPER, "--json")
    assert json.loads(out)["closed_loop"] is None


def test_compile_skips_a_costly_outlook_and_says_how_to_force_it(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """Many goals on a mid-size map: the outlook would take longer than the compile, so
    it is skipped by its estimated work, and the output says so and names --outlook."""
    from roomba_dsl.map.generate import generate_grid
    from roomba_dsl.map.yamlio import dump_yaml

    grid = tmp_path / "grid.yaml"
    grid.write_text(dump_yaml(generate_grid(30, 30, seed=0)))
    goals = "".join(f"go to X{i}_{(7 * i) % 30}\n" for i in range(1, 30))
    mission = write(tmp_path, "start on e0_0h2\n" + goals)
    code, out, _ = run(capsys, mission, "--map", str(grid), "--json")
    doc = json.loads(out)
    assert code == 0 and doc["closed_loop"] is None
    assert "--outlook" in doc["closed_loop_skipped"] and "29 goals" in doc["closed_loop_skipped"]
    code, out, _ = run(capsys, mission, "--map", str(grid))
    assert "closed loop: outlook skipped: about" in out


@pytest.mark.parametrize("mission", [TOUR, "missing.mission"], ids=["compiles", "fails"])
def test_compile_leaves_the_cyclic_collector_on_and_collecting(
    capsys: pytest.CaptureFixture[str], mission: str
) -> None:
    # compile pauses the collector while it builds (cli.mission_cmd); a caller's is
    # on again after, with nothing left frozen, compiled or not.
    assert gc.isenabled()
    run(capsys, mission, "--json")
    assert gc.isenabled() and gc.get_freeze_count() == 0
    cycle: list[object] = []
    cycle.append(cycle)
    probe = weakref.ref(_Node(cycle))
    gc.collect()
    assert probe() is None


class _Node:
    def __init__(self, cycle: list[object]) -> None:
        self.me = self
        self.cycle = cycle

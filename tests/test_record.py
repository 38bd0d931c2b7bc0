"""`roomba-dsl record`: the paper's map building (Sec. 3) on the virtual Roomba, end to end.

Record every directed path of maps/paper.yaml over a pty, build a map from the
recordings with `map build`, and localize a line-following trip on the built map.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from roomba_dsl.map.load import load_map
from roomba_dsl.map.recording import read_recording
from tests.robot_e2e import BOUND, PAPER, Tour, cli, write_scenario


@pytest.mark.slow
def test_record_all_twelve_paths_build_a_map_and_localize_on_it(
    tmp_path: Path, paper_tour: Tour
) -> None:
    world = load_map(PAPER)
    folder = tmp_path / "recordings"
    folder.mkdir()
    for name, path in sorted(world.directed_paths.items()):
        out = folder / f"{name}.csv"
        run = cli(["record", name, "--sim", "--map", PAPER, "--out", str(out), "--json", *BOUND])
        assert run.code == 0, run.err
        report = run.json()
        assert report["true_path"] == name
        assert report["length_m"] == pytest.approx(path.length_m, rel=0.04)
        samples = read_recording(str(out))
        assert samples[0, 0] == 0.0 and samples.shape[0] == report["rows"]

    built = tmp_path / "built.yaml"
    run = cli(["map", "build", PAPER, "--recordings", str(folder), "--out", str(built)])
    assert run.code == 0, run.err
    new = load_map(str(built))
    for name, path in world.directed_paths.items():
        assert new.directed_paths[name].length_m == pytest.approx(path.length_m, rel=0.04)

    # The tour driven on the paper's floor, localized on the recorded map from a
    # uniform start: sure and right once the first (partial) segment and the one
    # after it (a straight path looks like its reverse) are behind it.
    assert paper_tour.run.code == 0
    run = cli(["localize", str(paper_tour.log), "--map", str(built), "--json"])
    assert run.code == 0, run.err
    tour = [s["true_path"] for s in paper_tour.run.json()["steps"]]
    for step, truth in list(zip(run.json()["steps"], tour, strict=True))[2:]:
        assert step["path"] == truth and step["p_path"] >= 0.9, step


@pytest.mark.slow
def test_a_recording_that_does_not_reach_a_crossroad_writes_nothing(tmp_path: Path) -> None:
    scenario = write_scenario(tmp_path, "faults:\n  - {kind: wheel_drop, from_s: 2}\n")
    out = tmp_path / "a1.csv"
    run = cli(["record", "a1", "--sim", "--map", PAPER, "--scenario", scenario, "--out", str(out)])
    assert run.code == 1
    assert "wheel_drop" in run.err and "nothing written" in run.err
    assert not out.exists()


def test_record_usage_errors(tmp_path: Path) -> None:
    out = str(tmp_path / "x.csv")
    unknown = cli(["record", "z1", "--sim", "--map", PAPER, "--out", out])
    assert unknown.code == 2 and "no directed path" in unknown.err
    no_map = cli(["record", "a1", "--sim", "--out", out])
    assert no_map.code == 2 and "needs --map" in no_map.err
    no_folder = cli(
        ["record", "a1", "--sim", "--map", PAPER, "--out", str(tmp_path / "no" / "x.csv")]
    )
    assert no_folder.code == 2 and "no such folder" in no_folder.err
    sim_only = cli(["record", "a1", "--port", "/dev/null", "--seed", "3", "--out", out])
    assert sim_only.code == 2 and "--seed is for the virtual Roomba" in sim_only.err

"""Calibration by EM (localize/calibrate.py) and what a user gets from `roomba-dsl
calibrate`: files the other commands take, errors that name the log."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from roomba_dsl.cli import main
from roomba_dsl.errors import TripLogError
from roomba_dsl.localize.bayes import ACTIONS
from roomba_dsl.localize.calibrate import calibrate
from roomba_dsl.localize.profile import load_profile
from roomba_dsl.localize.reliabilities import TURNS
from roomba_dsl.localize.triplog import LogSegment, write_trip_log
from roomba_dsl.map.load import load_map
from roomba_dsl.map.model import Map
from roomba_dsl.sim.foreign_floor import ForeignFloor
from roomba_dsl.sim.world import NoiseWorld
from tests.calibration_trips import PROFILE, TRUE_TABLE, walks, with_table, world_walks
from tests.conftest import DATA, MAPS

INVALID = sorted((DATA / "calibrate" / "invalid").glob("*.jsonl"))


def test_em_recovers_the_floors_table_within_its_uncertainty(paper_map: Map) -> None:
    truth = with_table(paper_map, TRUE_TABLE)
    logs = walks(paper_map, truth, 12, 30)
    result = calibrate(paper_map, PROFILE, [(n, s) for n, s, _ in logs])
    z = np.abs(result.table - TRUE_TABLE) / result.table_sd
    assert np.all(z < 3.0), z
    # It moved from the map's Table 1 (0.75 straight on) to the floor's 0.83.
    assert abs(result.table[0, 2] - 0.83) < abs(0.75 - 0.83)
    assert result.log_likelihood_after > result.log_likelihood_before
    assert all(b >= a - 1e-6 * result.crossroads for a, b in itertools.pairwise(result.history))
    # The project's noise model turns with about 4.4 degrees of spread (docs/localization.md).
    assert 3.0 < result.after.turn_spread_deg < 6.0
    assert result.rotation_fitted
    assert not [f for f in result.figures if f.written is not None]  # no crossroad differs
    names = tuple(paper_map.directed_paths)
    hits = [
        np.argmax(p, axis=1)[1:] == [names.index(r) for r in route[1:]]
        for p, (_, _, route) in zip(result.expectation.smoothed, logs, strict=True)
    ]
    assert np.mean(np.concatenate(hits)) > 0.98


def test_without_measurable_rotations_the_spread_is_kept(paper_map: Map) -> None:
    logs = walks(paper_map, paper_map, 4, 8)
    # Every record jumps: no crossroad's rotation can be measured.
    trips = [
        (n, [(a, s + np.array([0, 5.0 * k, 0, 0])) for k, (a, s) in enumerate(segs)])
        for n, segs, _ in logs
    ]
    result = calibrate(paper_map, PROFILE, trips)
    assert result.rotations == 0 and not result.rotation_fitted
    assert result.after.turn_spread_deg == PROFILE.localization.turn_spread_deg
    values = [result.after.tau_m, result.after.gate_m, result.after.turn_floor]
    assert all(math.isfinite(v) and v > 0 for v in values)
    assert np.all(np.isfinite(result.table))


@pytest.mark.parametrize("world", [ForeignFloor(), NoiseWorld()], ids=["foreign", "noise"])
def test_the_marks_reading_errors_are_recovered_from_the_logs_stripes(
    world: ForeignFloor | NoiseWorld,
) -> None:
    """The foreign floor reads marks worse than the profile says (it was not tuned on):
    calibrate finds its rates; on the profile's own floor it keeps the profile's."""
    the_map = load_map(str(MAPS / "marked.yaml"))
    logs = world_walks(world, the_map, 30, 40)
    result = calibrate(the_map, PROFILE, [trip for trip, _ in logs])
    if isinstance(world, ForeignFloor):
        truth = (world.mark_miss_p, world.mark_miscount_p, world.mark_false_p)
    else:
        truth = tuple(getattr(PROFILE.marks, f.key) for f in result.marks.figures)
    for f, true in zip(result.marks.figures, truth, strict=True):
        assert abs(f.estimate - true) < 3 * f.sd, f
        assert abs(getattr(result.after.marks, f.key) - true) < 3 * f.sd, f
        assert f.readings > 300
    differs = {f.key for f in result.marks.figures if f.differs}
    if isinstance(world, ForeignFloor):
        assert {"miss_p", "miscount_p"} <= differs  # three times the profile's: plain to see
    else:
        assert not differs  # the profile's own floor keeps the profile's rates
    # Marks are evidence for the smoother too: every arrival read is counted once.
    read = sum(s is not None for (_, _, stripes), _ in logs for s in stripes)
    assert result.expectation.mark_counts.sum() == pytest.approx(read)


def test_logs_without_a_marked_arrival_keep_the_profiles_rates(paper_map: Map) -> None:
    logs = walks(paper_map, paper_map, 4, 30)
    # A robot that reads marks on an unmarked floor: 0 at every arrival.
    trips = [(n, segments, [0] * len(segments)) for n, segments, _ in logs]
    result = calibrate(paper_map, PROFILE, trips)
    assert result.after.marks == PROFILE.marks
    miss, miscount, false = result.marks.figures
    assert miss.readings == miscount.readings == 0 and not miss.differs
    assert false.readings == pytest.approx(120) and not false.differs
    assert calibrate(paper_map, PROFILE, [t[:2] for t in trips]).after.marks == PROFILE.marks


def test_every_bad_trip_is_named_at_once(paper_map: Map) -> None:
    good = walks(paper_map, paper_map, 1, 30)[0]
    trips = [("good.jsonl", good[1]), ("short.jsonl", good[1][:1]), ("also.jsonl", good[1][:1])]
    with pytest.raises(TripLogError) as caught:
        calibrate(paper_map, PROFILE, trips)
    message = str(caught.value)
    assert "short.jsonl: 1 segment" in message and "also.jsonl: 1 segment" in message
    assert "good.jsonl" not in message


# -- the command ------------------------------------------------------------------------


@pytest.mark.parametrize("log", INVALID, ids=[p.stem for p in INVALID])
def test_a_log_that_cannot_be_calibrated_on_is_named(
    log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "fit.yaml"
    code = main(["calibrate", "--map", str(MAPS / "paper.yaml"), str(log), "--out", str(out)])
    assert code == 1
    expected = log.with_suffix(".expected").read_text("utf-8").strip()
    assert expected.replace("FILE", str(log)) in capsys.readouterr().err
    assert not out.exists()  # never a profile, let alone one of NaNs


@pytest.fixture(scope="module")
def floor_logs(tmp_path_factory: pytest.TempPathFactory, warehouse_map: Map) -> list[str]:
    folder = tmp_path_factory.mktemp("floor")
    truth = with_table(warehouse_map, TRUE_TABLE)
    files = []
    for name, segments, _ in walks(warehouse_map, truth, 6, 30):
        path = folder / f"{name}.jsonl"
        write_trip_log(str(path), [LogSegment(a, s) for a, s in segments])
        files.append(str(path))
    return files


def test_calibrate_writes_a_profile_and_a_map_the_other_commands_take(
    floor_logs: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    source = MAPS / "warehouse.yaml"
    before = source.read_bytes()
    profile, new_map = tmp_path / "floor.yaml", tmp_path / "warehouse-fitted.yaml"
    args = ["calibrate", "--map", str(source), *floor_logs, "--out", str(profile)]
    assert main([*args, "--update-map", str(new_map), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert source.read_bytes() == before  # the input map is not touched
    fitted = load_profile(str(profile))
    for key, value in report["sensing"]["after"].items():
        assert getattr(fitted.localization, key) == pytest.approx(value, rel=1e-5)
    assert report["log_likelihood"]["after"] > report["log_likelihood"]["before"]
    assert report["crossroads"] == 6 * 29
    table = load_map(str(new_map)).reliability
    for action, row in report["table"].items():
        for turn, p in row["p"].items():
            assert table[ACTIONS[[a.word for a in ACTIONS].index(action)]][
                TURNS[[t.value for t in TURNS].index(turn)]
            ] == pytest.approx(p, abs=1e-4)
        assert row["crossings"] > 0 and row["crossroads"] > 0
    # The map's own override at A2 (left turns fail more often there) rests on too few
    # crossings in these logs to refit: it is kept as the map had it.
    (a2,) = [f for f in report["per_crossroad"] if f["crossroad"] == "A2" and f["action"] == "left"]
    assert a2["crossings"] < 20 and a2["reason"].startswith("kept")
    kept = load_map(str(new_map)).reliability_at("A2")
    assert kept == load_map(str(source)).reliability_at("A2") | {
        a: table[a] for a in ACTIONS if a is not ACTIONS[2]
    }
    trip = floor_logs[0]
    assert main(["localize", "--map", str(new_map), trip, "--profile", str(profile)]) == 0
    mission = tmp_path / "go.mission"
    mission.write_text(f'map "{new_map}"\nstart on a1\ngo to W1\n', "utf-8")
    assert main(["dry-run", str(mission), "--profile", str(profile), "--trials", "5"]) == 0
    text_args = [*args[:-1], str(tmp_path / "again.yaml")]
    assert main(text_args) == 0
    shown = capsys.readouterr().out
    assert "p(turn | action) on the whole map" in shown and "log-likelihood" in shown


@pytest.mark.parametrize("target", ["map", "trip", "profile-out"])
def test_calibrate_never_writes_over_its_inputs(
    floor_logs: list[str], tmp_path: Path, target: str
) -> None:
    source = tmp_path / "warehouse.yaml"
    source.write_bytes((MAPS / "warehouse.yaml").read_bytes())
    before = {f: Path(f).read_bytes() for f in [str(source), *floor_logs]}
    out = str(tmp_path / "p.yaml")
    args = ["calibrate", "--map", str(source), *floor_logs[:3], "--out", out]
    if target == "map":
        args += ["--update-map", str(source)]
    elif target == "trip":
        args[-1] = floor_logs[0]
    else:
        args += ["--update-map", out]
    assert main(args) == 2
    assert {f: Path(f).read_bytes() for f in before} == before


def test_update_map_in_place_only_when_asked(floor_logs: list[str], tmp_path: Path) -> None:
    source = tmp_path / "warehouse.yaml"
    source.write_bytes((MAPS / "warehouse.yaml").read_bytes())
    args = ["calibrate", "--map", str(source), *floor_logs, "--out", str(tmp_path / "p.yaml")]
    assert main([*args, "--update-map", str(source), "--in-place"]) == 0
    assert load_map(str(source)).reliability != load_map(str(MAPS / "warehouse.yaml")).reliability


def test_calibrate_reads_the_executors_logs(tmp_path: Path) -> None:
    mission = (
        Path(__file__).resolve().parent.parent / "examples" / "missions" / "paper-rounds.mission"
    )
    logs = []
    for seed in range(4):
        log = tmp_path / f"run{seed}.jsonl"
        assert main(["dry-run", str(mission), "--seed", str(seed), "--log", str(log)]) in (0, 1)
        logs.append(str(log))
    out = tmp_path / "p.yaml"
    assert main(["calibrate", "--map", str(MAPS / "paper.yaml"), *logs, "--out", str(out)]) == 0
    assert load_profile(str(out)).localization.tau_m > 0


JUNK = {
    "binary": b"\x00\xff\xfe\x13\x37" * 50,
    "empty": b"",
    "events-only": b'{"event": "end", "outcome": "success"}\n',
    "yaml": b"version: 1\ncrossroads: [\n",
}


@pytest.mark.parametrize(
    ("argv", "code"),
    [
        (["{binary}"], 1),
        (["{empty}"], 1),
        (["{events-only}"], 1),
        (["{good}", "--map", "{yaml}"], 1),
        (["{good}", "--map", "{folder}/missing.yaml"], 2),
        (["{good}", "--out", "{folder}"], 2),
        (["{good}", "--out", "{folder}/no-such-folder/p.yaml"], 2),
        (["{good}", "--prior-strength", "nan"], 2),
        (["{good}", "--prior-strength", "0"], 2),
        (["{good}", "--profile", "{yaml}"], 1),
    ],
    ids=lambda case: " ".join(case) if isinstance(case, list) else str(case),
)
def test_bad_input_is_a_clear_error(
    argv: list[str],
    code: int,
    floor_logs: list[str],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    files = {"folder": str(tmp_path), "good": floor_logs[0]}
    for name, data in JUNK.items():
        (tmp_path / name).write_bytes(data)
        files[name] = str(tmp_path / name)
    args = [a.format(**files) for a in argv]
    if "--map" not in args:
        args += ["--map", str(MAPS / "warehouse.yaml")]
    if "--out" not in args:
        args += ["--out", str(tmp_path / "p.yaml")]
    assert main(["calibrate", *args]) == code
    err = capsys.readouterr().err
    assert err.startswith("error") or "error[" in err, err
    assert "internal error" not in err
    assert not (tmp_path / "p.yaml").exists()


def test_calibrate_writes_the_marks_reading_errors_it_found(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    the_map = load_map(str(MAPS / "marked.yaml"))
    files = []
    for (name, segments, stripes), _ in world_walks(ForeignFloor(), the_map, 30, 40):
        path = tmp_path / f"{name}.jsonl"
        records = [LogSegment(a, s, stripes=k) for (a, s), k in zip(segments, stripes, strict=True)]
        write_trip_log(str(path), records)
        files.append(str(path))
    out = tmp_path / "floor.yaml"
    args = ["calibrate", "--map", str(MAPS / "marked.yaml"), *files, "--out", str(out)]
    assert main([*args, "--json"]) == 0
    report = json.loads(capsys.readouterr().out)["marks"]
    fitted = load_profile(str(out)).marks
    for key, figure in report.items():
        assert getattr(fitted, key) == pytest.approx(figure["after"], abs=1e-6)  # 6 digits
        assert figure["before"] == getattr(PROFILE.marks, key)
    assert report["miss_p"]["differs"] and fitted.miss_p > 2 * PROFILE.marks.miss_p
    assert main([*args[:-1], str(tmp_path / "again.yaml")]) == 0
    shown = capsys.readouterr().out
    assert "tape marks" in shown and "miss_p" in shown and "differs from the profile's" in shown

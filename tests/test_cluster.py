"""`dry-run MISSION... --cluster ADDRESS` against a Dask LocalCluster on the loopback
address: the same JSON as a local run of the same seeds, one row or object per mission,
Ctrl-C keeps an unbroken run of seeds, and a bad address or a missing extra is a usage
error in bounded time, never a traceback."""

from __future__ import annotations

import gc
import importlib.metadata
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from distributed import LocalCluster

from roomba_dsl.cli import main
from roomba_dsl.errors import ClusterError
from roomba_dsl.execute.cluster import blocks, sweep_on_cluster
from roomba_dsl.execute.dryrun import DryRun
from roomba_dsl.execute.sweep import sweep_here
from roomba_dsl.localize.profile import load_profile
from roomba_dsl.mission.load import compile_mission_file
from tests.conftest import ROOT

MISSIONS = ROOT / "examples" / "missions"
ROUNDS = str(MISSIONS / "paper-rounds.mission")  # the paper map
DELIVER = str(MISSIONS / "deliver.mission")  # the warehouse map: each mission its own
LOOPBACK_ANY_PORT = "127.0.0.1:0"
"""Where a test scheduler serves HTTP (it does even without a dashboard): never the
default 8787, which another cluster on this machine may hold."""


def _local_cluster(workers: int) -> LocalCluster:
    """A scheduler and single-thread workers on 127.0.0.1 (threads of this process, but
    every task and result goes over TCP, pickled, as to another machine)."""
    return LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=False,
        host="127.0.0.1",
        protocol="tcp",
        dashboard_address=LOOPBACK_ANY_PORT,
    )


@pytest.fixture(scope="module")
def cluster() -> Iterator[str]:
    """Two workers, for the module's tests."""
    with _local_cluster(2) as local:
        yield local.scheduler_address


def _dry(mission: str) -> DryRun:
    compiled = compile_mission_file(mission, None)
    return DryRun.prepare(compiled.plan, compiled.the_map, load_profile())


def _json(capsys: pytest.CaptureFixture[str], *argv: str) -> object:
    assert main(["dry-run", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_cluster_json_is_the_local_json_of_the_same_seeds(
    cluster: str, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = (ROUNDS, "--trials", "300", "--seed", "7")
    local = _json(capsys, *argv)
    assert _json(capsys, *argv, "--cluster", cluster) == local
    assert isinstance(local, dict) and local["trials"] == 300 and "mission" not in local


def test_blocks_from_two_workers_merge_into_the_local_run(cluster: str) -> None:
    runs = [(ROUNDS, _dry(ROUNDS)), (DELIVER, _dry(DELIVER))]
    # Blocks of 40: three whole ones and a short one per mission, finishing in any order.
    done = sweep_on_cluster(cluster, runs, 150, 11, connect_timeout_s=10, block_trials=40)
    assert [(part.mission, part.complete) for part in done] == [(ROUNDS, True), (DELIVER, True)]
    assert [part.summary for part in done] == [run.trials(150, 11)[0] for _, run in runs]


def test_several_missions_make_a_list_of_todays_objects(
    cluster: str, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = (ROUNDS, DELIVER, "--trials", "60", "--seed", "3")
    alone = [_json(capsys, mission, *argv[2:]) for mission in (ROUNDS, DELIVER)]
    expected = [{"mission": m, **doc} for m, doc in zip((ROUNDS, DELIVER), alone, strict=True)]
    assert _json(capsys, *argv) == expected
    assert _json(capsys, *argv, "--cluster", cluster) == expected


def test_several_missions_print_a_row_each(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["dry-run", ROUNDS, DELIVER, "--trials", "30"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "2 missions, 30 trials each, closed loop, seeds 0..29"
    assert lines[1].split()[:3] == ["mission", "trials", "success"]
    rows = [line.split() for line in lines[2:]]
    assert [(row[0], row[1]) for row in rows] == [(ROUNDS, "30"), (DELIVER, "30")]


def test_a_wrong_mission_among_several_stops_before_any_trial(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    wrong = tmp_path / "wrong.mission"
    wrong.write_text(f'map "{ROOT / "maps" / "paper.yaml"}"\nstart on d2\ngo to nowhere\n')
    assert main(["dry-run", ROUNDS, str(wrong), "--trials", "50"]) == 1
    out, err = capsys.readouterr()
    assert out == "" and f"{wrong}:3:" in err


def test_blocks_cover_the_seeds_in_order() -> None:
    assert blocks(range(5, 12), 3) == [range(5, 8), range(8, 11), range(11, 12)]
    assert blocks(range(0, 4), 4) == [range(0, 4)]


def _ctrl_c_after(calls: int, *, real: bool) -> Callable[[int, int], None]:
    """A progress callback that presses Ctrl-C at its ``calls``-th call: a real SIGINT
    to this process, or the KeyboardInterrupt it raises."""
    seen = 0

    def progress(done: int, total: int) -> None:
        nonlocal seen
        seen += 1
        if seen >= calls:
            if real:
                os.kill(os.getpid(), signal.SIGINT)
            else:
                raise KeyboardInterrupt

    return progress


@pytest.mark.parametrize("real", [False, True], ids=["raised", "sigint"])
def test_ctrl_c_cancels_the_blocks_and_keeps_an_unbroken_run_of_seeds(
    cluster: str, real: bool
) -> None:
    dry = _dry(ROUNDS)
    done = sweep_on_cluster(
        cluster,
        [(ROUNDS, dry)],
        2000,
        0,
        _ctrl_c_after(4, real=real),
        connect_timeout_s=10,
        block_trials=50,
    )
    [part] = done
    assert not part.complete
    n = part.summary.trials
    assert 50 <= n < 2000 and n % 50 == 0  # whole blocks from seed 0 on
    assert part.summary == dry.trials(n, 0, workers=1)[0]


def test_ctrl_c_in_a_local_sweep_starts_no_more_missions() -> None:
    runs = [(ROUNDS, _dry(ROUNDS)), (DELIVER, _dry(DELIVER))]
    done = sweep_here(runs, 300, 0, _ctrl_c_after(2, real=False))
    assert [part.mission for part in done] == [ROUNDS]
    # Ctrl-C finishes the trials in flight (here all 300 fit in the slots) and stops.
    assert not done[0].complete and 0 < done[0].summary.trials <= 300


def _closed_port() -> int:
    """A loopback port nobody listens on (bound for a moment, then let go)."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port: int = probe.getsockname()[1]
    return port


# distributed leaves the refused socket to the collector (a ResourceWarning where a
# test collects it, harmless in a command that exits): it is collected here.
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_an_unreachable_scheduler_is_a_usage_error_in_bounded_time(
    capsys: pytest.CaptureFixture[str],
) -> None:
    address = f"tcp://127.0.0.1:{_closed_port()}"
    started = time.monotonic()
    argv = [ROUNDS, "--trials", "50", "--cluster", address, "--connect-timeout", "0.5"]
    assert main(["dry-run", *argv]) == 2
    assert time.monotonic() - started < 5
    out, err = capsys.readouterr()
    assert out == ""
    assert f"error: cannot reach the Dask scheduler at {address} within 0.5 s" in err
    assert "hint: start `dask scheduler`" in err and "Traceback" not in err
    gc.collect()


def test_a_scheduler_without_workers_says_so(capsys: pytest.CaptureFixture[str]) -> None:
    with _local_cluster(0) as empty:
        argv = [ROUNDS, "--trials", "50", "--cluster", empty.scheduler_address]
        assert main(["dry-run", *argv, "--connect-timeout", "0.2"]) == 2
    err = capsys.readouterr().err
    assert "has no workers" in err and "hint: start `dask worker tcp://127.0.0.1:" in err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        ([ROUNDS, "--trials", "9", "--cluster", "foo://x"], "not a scheduler address"),
        ([ROUNDS, "--cluster", "tcp://127.0.0.1:1"], "--cluster shares out Monte Carlo"),
        ([ROUNDS, DELIVER, "--log", "t.jsonl"], "--log writes one mission's trip log"),
        ([ROUNDS, DELIVER, "--plot", "h.png", "--trials", "9"], "--plot draws one mission"),
        ([ROUNDS, "--trials", "9", "--cluster", "x", "--connect-timeout", "0"], "out of range"),
    ],
)
def test_bad_options_are_usage_errors_before_any_work(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["dry-run", *argv]) == 2
    out, err = capsys.readouterr()
    assert out == "" and message in err


def test_an_output_folder_that_is_missing_is_refused_before_connecting(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plot = tmp_path / "no" / "such" / "h.png"
    # 600 s to connect: were the address tried first, this test would not end.
    argv = [ROUNDS, "--trials", "9", "--plot", str(plot), "--cluster", "tcp://127.0.0.1:1"]
    assert main(["dry-run", *argv, "--connect-timeout", "600"]) == 2
    assert "create the folder first" in capsys.readouterr().err


def test_without_the_extra_cluster_names_the_pip_command(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # how Python marks "not importable"
    # The mission does not exist: the missing extra is said first, before any work.
    argv = ["missing.mission", "--trials", "50", "--cluster", "tcp://127.0.0.1:8786"]
    assert main(["dry-run", *argv]) == 2
    err = capsys.readouterr().err
    assert "error: --cluster needs Dask distributed, which is not installed" in err
    assert "hint: pip install 'roomba-dsl[cluster]'" in err and "Traceback" not in err


def _worker_with_roomba_dsl(version: str, scheduler: str, folder: Path) -> subprocess.Popen[bytes]:
    """`dask worker SCHEDULER` in its own process whose roomba-dsl says it is ``version``
    (its metadata first on the path, as on a machine with another install)."""
    info = folder / f"roomba_dsl-{version}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: roomba-dsl\nVersion: {version}\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(folder), str(ROOT)])}
    argv = ["-m", "distributed.cli.dask_worker", scheduler, "--nthreads", "1", "--no-nanny"]
    return subprocess.Popen(
        [sys.executable, *argv, "--dashboard-address", LOOPBACK_ANY_PORT],
        env=env,
        cwd=folder,  # not the checkout, whose own metadata would come first
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def test_a_worker_with_another_roomba_dsl_is_refused_before_any_trial(tmp_path: Path) -> None:
    with _local_cluster(0) as empty:
        worker = _worker_with_roomba_dsl("0.0.1", empty.scheduler_address, tmp_path)
        try:
            with pytest.raises(ClusterError) as caught:
                sweep_on_cluster(
                    empty.scheduler_address, [(ROUNDS, _dry(ROUNDS))], 50, 0, connect_timeout_s=60
                )
        finally:
            worker.terminate()
            worker.wait(timeout=30)
    mine = importlib.metadata.version("roomba-dsl")
    assert f"the workers must run roomba-dsl {mine}, as here: tcp://" in str(caught.value)
    assert "has 0.0.1" in str(caught.value)
    assert f"install roomba-dsl {mine} on those workers" in (caught.value.hint or "")


def test_a_scheduler_lost_mid_run_is_an_error_in_bounded_time() -> None:
    local = _local_cluster(1)
    closed = False

    def lose_the_scheduler(done: int, total: int) -> None:
        nonlocal closed
        if not closed:
            closed = True
            local.close()

    started = time.monotonic()
    try:
        with pytest.raises(ClusterError, match="the cluster dropped the trials"):
            sweep_on_cluster(
                local.scheduler_address,
                [(ROUNDS, _dry(ROUNDS))],
                2000,
                0,
                lose_the_scheduler,
                connect_timeout_s=5,
                block_trials=20,
            )
    finally:
        local.close()
    assert closed and time.monotonic() - started < 60

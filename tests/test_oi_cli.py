"""`roomba-dsl oi decode` and the argument errors of `roomba-dsl sim-robot`."""

from __future__ import annotations

import json
import random
from pathlib import Path

import pytest

from roomba_dsl.cli import main
from roomba_dsl.map.load import load_map
from roomba_dsl.robot import capture, oi
from roomba_dsl.robot.link import Link
from roomba_dsl.sim.device import build_device
from roomba_dsl.sim.serve import start_in_thread

ROOT = Path(__file__).resolve().parent.parent
PAPER = str(ROOT / "maps" / "paper.yaml")
IDS = (7, 29, 43)


def frames_bytes(count: int, start: int = 0) -> tuple[bytes, list[dict[int, int]]]:
    values = [{7: i % 3, 29: 1900 + i, 43: (65530 + i * 19) % 65536} for i in range(start, count)]
    return b"".join(oi.encode_frame(IDS, v) for v in values), values


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


def test_decode_json_lines_with_packets(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    data, values = frames_bytes(20)
    size = oi.frame_length(IDS)
    noisy = b"\x13\x00junk" + data[: 5 * size] + b"\x13\x13" + data[5 * size :] + b"\x13\x07"
    path = tmp_path / "capture.bin"
    path.write_bytes(noisy)
    code, out, err = run(capsys, "oi", "decode", str(path), "--json", "--packets", "7,29,43")
    assert code == 0
    rows = [json.loads(line) for line in out.splitlines()]
    assert rows == [{str(k): v for k, v in row.items()} for row in values]
    assert f"20 frames, {len(noisy) - len(data)} of {len(noisy)}" in err


def test_decode_finds_the_stream_command_in_a_two_way_capture(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    first, v1 = frames_bytes(5)
    later = oi.encode_frame((35,), {35: 3}) * 4
    data = (
        oi.encode_all([oi.START, oi.FULL, oi.Stream(IDS)])
        + first
        + oi.encode(oi.DriveDirect(100, 100))
        + oi.encode(oi.Stream((35,)))
        + later
    )
    path = tmp_path / "two-way.bin"
    path.write_bytes(data)
    code, out, _ = run(capsys, "oi", "decode", str(path), "--json")
    assert code == 0
    rows = [json.loads(line) for line in out.splitlines()]
    assert rows[:5] == [{str(k): v for k, v in row.items()} for row in v1]
    assert rows[5:] == [{"35": 3}] * 4


def test_decode_table_output(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    data, _ = frames_bytes(3)
    path = tmp_path / "c.bin"
    path.write_bytes(oi.encode(oi.Stream(IDS)) + data)
    code, out, _ = run(capsys, "oi", "decode", str(path))
    lines = out.splitlines()
    assert code == 0
    assert lines[0] == "# packets 7,29,43 from byte 5"
    assert lines[1].split() == ["offset", "7", "29", "43"]
    assert lines[2].split() == ["5", "0", "1900", "65530"]


def test_a_148_inside_sensor_data_is_not_taken_for_a_stream_command() -> None:
    # A frame whose payload reads "148 1 43": a Stream command of packet 43, but no
    # frame of that list follows it, so it is not believed.
    values = {7: 0, 29: 0x9401, 43: 0x2300}
    data = oi.encode(oi.Stream(IDS)) + oi.encode_frame(IDS, values) * 3
    assert any(ids == (43,) for _, _, ids in capture.find_stream_commands(data))
    decoded = capture.decode(data)
    assert [s.packet_ids for s in decoded.segments] == [IDS]
    assert len(decoded.frames) == 3


# pyserial's spy handler never closes the file it writes (its output outlives the port).
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_a_spy_hexdump_of_a_real_session_decodes(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    world = load_map(PAPER)
    dev = build_device(world, "a1")
    spy = tmp_path / "spy.txt"
    got = []
    with (
        start_in_thread(dev, time_scale=20) as running,
        Link(f"spy://{running.url}?file={spy}", time_scale=20) as link,
    ):
        link.start_stream((35, 43, 44))
        for frame in link.frames():
            link.drive(100, 100)
            got.append(dict(frame.values))
            if len(got) == 30:
                break
    code, out, err = run(capsys, "oi", "decode", str(spy), "--json")
    assert code == 0
    rows = [{int(k): v for k, v in json.loads(line).items()} for line in out.splitlines()]
    assert rows[: len(got)] == got  # every frame the link saw, in order
    assert "(spy capture)" in err


def test_decode_recovers_frames_from_line_noise() -> None:
    rng = random.Random(3)
    data, values = frames_bytes(300)
    noisy = bytearray(data)
    for _ in range(40):  # flip 40 random bits
        noisy[rng.randrange(len(noisy))] ^= 1 << rng.randrange(8)
    decoded = capture.decode(bytes(noisy), IDS)
    good = [dict(f.values) for f in decoded.frames]
    assert all(v in values for v in good)
    assert len(good) >= 300 - 40


@pytest.mark.parametrize(
    ("argv", "code", "message"),
    [
        (["--packets", "7,99"], 2, "unknown sensor packet id 99"),
        (["--packets", "7,x"], 2, "'x' is not a packet id"),
        (["--packets", ",".join(["7"] * 300)], 2, "300 packets would carry 600 bytes"),
        (["--packets", "7," + "9" * 5000], 2, "unknown sensor packet id 9999"),
        (["--packets", "7,\u00b2"], 2, "'\u00b2' is not a packet id"),
        (["--packets", "100,100,100,100"], 2, "length byte n can say at most 255"),
        (["--max-bytes", "0"], 2, "--max-bytes: 0 is out of range"),
        (["--max-bytes", "1e3"], 2, "expected a whole number from 1 to"),
        ([], 2, "no Stream command"),
    ],
)
def test_decode_usage_errors(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, argv: list[str], code: int, message: str
) -> None:
    path = tmp_path / "c.bin"
    path.write_bytes(frames_bytes(2)[0])
    got, _, err = run(capsys, "oi", "decode", str(path), *argv)
    assert got == code and message in err


def test_decode_missing_empty_and_frameless_captures(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    code, _, err = run(capsys, "oi", "decode", str(tmp_path / "nope.bin"))
    assert code == 2 and "no such capture file" in err
    empty = tmp_path / "empty.bin"
    empty.write_bytes(b"")
    code, _, err = run(capsys, "oi", "decode", str(empty), "--packets", "7")
    assert code == 1 and "the capture is empty" in err
    junk = tmp_path / "junk.bin"
    junk.write_bytes(bytes(range(256)))
    code, _, err = run(capsys, "oi", "decode", str(junk), "--packets", "7")
    assert code == 1 and "no valid stream frame for packets 7 in 256 bytes" in err


@pytest.mark.parametrize(
    ("argv", "code", "message"),
    [
        (["--pty", "--start", "q7"], 2, "no directed path 'q7'"),
        (["--pty", "--start", "A:X"], 2, "'X' is not a branch"),
        (["--tcp", "localhost"], 2, "expected HOST:PORT"),
        (["--tcp", "localhost:" + "9" * 5000], 2, "expected HOST:PORT"),
        (["--tcp", "localhost:\u00b2"], 2, "expected HOST:PORT"),
        (["--tcp", "localhost:65536"], 2, "expected HOST:PORT"),
        (["--pty", "--speed", "0"], 2, "--speed: 0 is out of range"),
        (["--pty", "--seed", "-1"], 2, "--seed: -1 is out of range"),
        (["--pty", "--scenario", "missing.yaml"], 2, "no such scenario file"),
    ],
)
def test_sim_robot_argument_errors(
    capsys: pytest.CaptureFixture[str], argv: list[str], code: int, message: str
) -> None:
    got, out, err = run(capsys, "sim-robot", "--map", PAPER, *argv)
    assert got == code and message in err
    assert out == ""  # no port was announced


def test_sim_robot_bad_scenario_shows_diagnostics(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    scenario = tmp_path / "bad.yaml"
    scenario.write_text("faults:\n  - {kind: melt}\n")
    code, _, err = run(capsys, "sim-robot", "--map", PAPER, "--pty", "--scenario", str(scenario))
    assert code == 1
    assert f"{scenario}:2:" in err
    assert "error[S004]: faults.0.kind: unknown fault kind 'melt'" in err


def test_sim_robot_bad_map(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, _, err = run(capsys, "sim-robot", "--map", str(tmp_path / "no.yaml"), "--pty")
    assert code == 2 and "no such map file" in err

"""Trip logs: round trips, event records, and errors that name the line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from roomba_dsl.errors import TripLogError, UsageError
from roomba_dsl.localize.triplog import (
    Segment,
    format_trip_log,
    parse_trip,
    parse_trip_log,
    read_trip_log,
    write_trip_log,
)
from roomba_dsl.map.model import Action
from tests.conftest import DATA

INVALID = sorted((DATA / "triplogs" / "invalid").glob("*.jsonl"))

ROWS = [[0.0, 0.0, 0.0, 0.0], [1.0, 0.5, 0.0, 0.0]]


def _line(**record: object) -> str:
    return json.dumps(record)


finite = st.floats(-1e4, 1e4, allow_nan=False)


@settings(max_examples=40, deadline=None)
@given(
    actions=st.lists(st.sampled_from(list(Action)), max_size=5),
    xy=hnp.arrays(np.float64, st.tuples(st.integers(2, 20), st.just(3)), elements=finite),
)
def test_format_then_parse_round_trips(actions: list[Action], xy: np.ndarray) -> None:
    samples = np.column_stack([np.arange(len(xy)) * 0.015, xy])
    segments = [Segment(None, samples)] + [Segment(a, samples + 1.0) for a in actions]
    back = parse_trip_log("t.jsonl", format_trip_log(segments))
    assert [s.action for s in back] == [s.action for s in segments]
    for original, parsed in zip(segments, back, strict=True):
        np.testing.assert_allclose(parsed.samples, original.samples, atol=1e-4)


def test_the_stripes_read_are_kept_and_absent_is_not_read() -> None:
    segments = [Segment(None, np.array(ROWS), stripes=0), Segment(Action.LEFT, np.array(ROWS))]
    back = parse_trip_log(
        "t.jsonl", format_trip_log([*segments, Segment(Action.BACK, np.array(ROWS), stripes=3)])
    )
    assert [s.stripes for s in back] == [0, None, 3]
    assert all("stripes" not in s.extra for s in back)


def test_event_records_are_skipped_and_extra_keys_kept() -> None:
    text = "\n".join(
        [
            _line(action=None, samples=ROWS, crossroad="A"),
            _line(event="obstacle", t=3.0),
            "",
            _line(action="left", samples=ROWS),
        ]
    )
    segments = parse_trip_log("t.jsonl", text)
    assert [s.action for s in segments] == [None, Action.LEFT]
    assert segments[0].extra == {"crossroad": "A"}
    assert [s.line for s in segments] == [1, 4]


@pytest.mark.parametrize("path", INVALID, ids=lambda p: p.name)
def test_malformed_logs_name_the_line(path: Path) -> None:
    expected = path.with_suffix(".expected").read_text("utf-8").strip()
    with pytest.raises(TripLogError) as caught:
        read_trip_log(str(path))
    assert str(caught.value).startswith(expected.replace("FILE", str(path), 1))


def test_a_log_knows_whether_its_run_ended() -> None:
    segment = _line(action=None, samples=ROWS)
    executor = parse_trip("t.jsonl", segment + "\n" + _line(event="replan") + "\n")
    assert executor.unfinished and executor.events == 1
    ended = parse_trip("t.jsonl", segment + "\n" + _line(event="end", outcome="success"))
    assert ended.ended and not ended.unfinished
    # Segments alone (as `record` and synthetic logs are written): nothing to say.
    assert not parse_trip("t.jsonl", segment).unfinished


def test_files_are_written_and_read(tmp_path: Path) -> None:
    file = tmp_path / "trip.jsonl"
    write_trip_log(str(file), [Segment(None, np.array(ROWS)), Segment(Action.BACK, np.array(ROWS))])
    assert [s.action for s in read_trip_log(str(file))] == [None, Action.BACK]
    with pytest.raises(UsageError, match="no such trip log"):
        read_trip_log(str(tmp_path / "missing.jsonl"))
    (tmp_path / "bin.jsonl").write_bytes(b'{"action": null}\n\xff\xfe')
    with pytest.raises(TripLogError, match=r"bin\.jsonl:2: not UTF-8"):
        read_trip_log(str(tmp_path / "bin.jsonl"))

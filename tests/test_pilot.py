"""The pilot's state: its fast update is ``_replace``, field for field."""

from __future__ import annotations

from typing import Any, get_type_hints

from roomba_dsl.execute.pilot import PilotState, _Changes, _update


def test_the_changes_name_and_type_every_field_of_the_state() -> None:
    assert get_type_hints(_Changes) == get_type_hints(PilotState)
    assert tuple(get_type_hints(_Changes)) == PilotState._fields


def test_an_update_is_replace() -> None:
    state = PilotState(leg=1, queue=(), via_done=2, crossroads=3, budget=40, expect="d1")
    new: dict[str, Any] = {
        "leg": 5,
        "queue": (object(),),  # any steps: only their place is checked
        "via_done": 6,
        "crossroads": 7,
        "budget": 8,
        "replans": 9,
        "localize_steps": 10,
        "leg_started": True,
        "drive_index": 11,
        "expect": None,
        "on_chain": False,
        "missed": "c2",
    }
    assert set(new) == set(PilotState._fields)
    for name, value in new.items():
        assert _update(state, **{name: value}) == state._replace(**{name: value})
    assert _update(state, **new) == PilotState(**new)
    assert _update(state) == state

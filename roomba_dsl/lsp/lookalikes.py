"""W501 in the editor: the stations of a map being edited the robot may not confirm.

The localisability check of ``roomba-dsl validate`` (the filter's model run ahead of
time, with the shipped robot profile), on the editor's text of a map that loaded. It
costs about 0.04 s of CPU on a generated 30x30 grid and 0.5 s on the 100x100 one
(``benchmarks/bench_lookalike_paths.py``), so the server
runs it after publishing the map's other diagnostics, drops it when a newer text is
waiting, and skips maps of more than :data:`MAX_PATHS` directed paths (``validate``
checks those).
"""

from __future__ import annotations

from functools import cache
from typing import TYPE_CHECKING

from roomba_dsl.errors import Diagnostic
from roomba_dsl.lsp.toolchain import Map

if TYPE_CHECKING:
    from roomba_dsl.localize.profile import RobotProfile

MAX_PATHS = 12_000
"""The most directed paths a map may have for the editor to check its stations (a 55x55
grid; the check there costs about 0.15 s)."""


def checks_stations(the_map: Map) -> bool:
    """Whether the editor checks this map's stations: it has some, and is not too big."""
    return bool(the_map.stations) and len(the_map.directed_paths) <= MAX_PATHS


def station_warnings(the_map: Map, text: str, file: str) -> tuple[Diagnostic, ...]:
    """W501 for each station the robot may not confirm on arrival, at its crossroad's
    line in ``text`` (the map file ``file`` as the editor has it)."""
    # numpy and the filter: only once a map with stations is open.
    from roomba_dsl.execute.pilot import PilotConfig
    from roomba_dsl.localize.lint import Need, warn
    from roomba_dsl.localize.localisability import LookalikeModel
    from roomba_dsl.map.locate import crossroad_spans

    profile = _profile()
    model = LookalikeModel.build(the_map, profile)
    arrive = PilotConfig().arrive_confidence
    crossroads = list(dict.fromkeys(the_map.stations.values()))
    needs = [Need(c, arrive) for c in crossroads]
    spans = crossroad_spans(file, text.encode("utf-8"), crossroads)
    names = {crossroad: name for name, crossroad in the_map.stations.items()}
    found, _ = warn(model, needs, profile.marks, spans, stations=names)
    return tuple(found)


@cache
def _profile() -> RobotProfile:
    from roomba_dsl.localize.profile import load_profile

    return load_profile()

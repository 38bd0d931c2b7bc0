"""The library functions the editor tools use, imported in this one place.

The language server and ``fmt`` depend on the toolchain's public functions only (parse,
check, plan, load a map), never on the command line's helpers. When a module of the
library moves, this file is the one to change.
"""

from __future__ import annotations

from roomba_dsl.map.load import load_map_bytes, load_map_with_warnings
from roomba_dsl.map.model import DEFAULT_STRIPES, Action, Map
from roomba_dsl.map.yamlio import Located, load_yaml
from roomba_dsl.mission import ast
from roomba_dsl.mission.ast import KEYWORDS, mission_name
from roomba_dsl.mission.check import UNITS, CheckedMission, check_mission
from roomba_dsl.mission.compile import mission_map_path
from roomba_dsl.mission.model import Cost, Plan, Step
from roomba_dsl.mission.parse import decode_mission, grammar_keywords, grammar_text, parse_mission
from roomba_dsl.mission.plan import build_plan_checked

__all__ = [
    "DEFAULT_STRIPES",
    "KEYWORDS",
    "UNITS",
    "Action",
    "CheckedMission",
    "Cost",
    "Located",
    "Map",
    "Plan",
    "Step",
    "ast",
    "build_plan_checked",
    "check_mission",
    "decode_mission",
    "grammar_keywords",
    "grammar_text",
    "load_map_bytes",
    "load_map_with_warnings",
    "load_yaml",
    "mission_map_path",
    "mission_name",
    "parse_mission",
]

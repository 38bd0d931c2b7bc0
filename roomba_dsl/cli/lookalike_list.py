"""`validate --lookalikes`: the classes of directed paths the filter cannot tell apart.

Shell code: it asks the library (:mod:`roomba_dsl.localize.lookalike_paths`) for the
listing, locates each path in the map file, and hands back the W503 warnings, the text
to print and the JSON to carry; the command prints them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from roomba_dsl.errors import Diagnostic, Span
from roomba_dsl.execute.pilot import PilotConfig
from roomba_dsl.localize.localisability import LookalikeModel
from roomba_dsl.localize.lookalike_paths import (
    LookalikeClass,
    LookalikePaths,
    lookalike_paths,
    symmetry_warnings,
)
from roomba_dsl.localize.profile import RobotProfile
from roomba_dsl.map.locate import crossroad_spans, path_spans
from roomba_dsl.map.model import Map

CLASSES_SHOWN = 20
"""Classes printed; ``--json`` carries them all."""
PATHS_SHOWN = 8
"""Paths printed of each class."""


@dataclass(frozen=True, slots=True)
class Listing:
    """What `--lookalikes` found in one map file."""

    file: str
    found: LookalikePaths
    spans: Mapping[str, Span]
    """Each listed directed path's place: its path's key in the file."""
    warnings: tuple[Diagnostic, ...]
    """W503, one per set of places no history however long tells apart."""

    def text(self) -> str:
        """A block per class (largest first), each path at its file:line:col."""
        found = self.found
        segments = found.depth + 1
        by = ", ".join(str(n) for n in found.alike_by_segments)
        over = ", ".join(str(k + 2) for k in range(len(found.alike_by_segments)))
        counts = f"alike pairs over {over} segments: {by}"
        if not found.classes:
            return (
                f"{self.file}: no two paths arriving at different crossroads look alike "
                f"over {segments} segments ({counts})\n"
            )
        lines = [
            f"{self.file}: {len(found.classes)} class(es) of paths no history of {segments} "
            f"segments tells apart, arriving at different crossroads ({counts})"
        ]
        for number, shown in enumerate(found.classes[:CLASSES_SHOWN], start=1):
            lines += self._block(number, shown)
        if len(found.classes) > CLASSES_SHOWN:
            lines.append(f"... and {len(found.classes) - CLASSES_SHOWN} more (--json lists all)")
        return "\n".join(lines) + "\n"

    def _block(self, number: int, shown: LookalikeClass) -> list[str]:
        places = ", ".join(shown.crossroads[:PATHS_SHOWN])
        if len(shown.crossroads) > PATHS_SHOWN:
            places += f" and {len(shown.crossroads) - PATHS_SHOWN} more"
        always = "; no history however long tells them apart" if shown.permanent else ""
        out = [
            f"  class {number}: {len(shown.paths)} paths to {places} "
            f"({shown.pairs} alike pair(s)){always}"
        ]
        ends = zip(shown.paths, shown.destinations, strict=True)
        for path, crossroad in list(ends)[:PATHS_SHOWN]:
            out.append(f"    {self.spans[path]}: {path} (to {crossroad})")
        if len(shown.paths) > PATHS_SHOWN:
            out.append(f"    ... and {len(shown.paths) - PATHS_SHOWN} more paths")
        return out

    def to_json(self) -> dict[str, Any]:
        found = self.found
        return {
            "file": self.file,
            "segments": found.depth + 1,
            "alike_pairs_by_segments": {
                str(k + 2): n for k, n in enumerate(found.alike_by_segments)
            },
            "classes": [
                {
                    "size": len(c.paths),
                    "pairs": c.pairs,
                    "permanent": c.permanent,
                    "crossroads": list(c.crossroads),
                    "paths": [
                        {
                            "name": path,
                            "crossroad": crossroad,
                            "file": self.spans[path].file,
                            "line": self.spans[path].line,
                            "column": self.spans[path].column,
                        }
                        for path, crossroad in zip(c.paths, c.destinations, strict=True)
                    ],
                }
                for c in found.classes
            ],
        }


def lookalike_listing(file: str, data: bytes, the_map: Map, profile: RobotProfile) -> Listing:
    """The listing of the map ``the_map`` read from ``file`` (whose bytes are ``data``),
    alike at the confidence the pilot needs to confirm an arrival."""
    model = LookalikeModel.build(the_map, profile)
    found = lookalike_paths(model, PilotConfig().arrive_confidence)
    listed = [p for c in found.classes for p in c.paths]
    paths = {the_map.directed_paths[p].path for p in listed}
    by_path = path_spans(file, data, paths)
    spans = {p: by_path[the_map.directed_paths[p].path] for p in listed}
    places = {c for cls in found.classes for c in cls.crossroads}
    warnings = symmetry_warnings(found, crossroad_spans(file, data, places))
    return Listing(file, found, spans, tuple(warnings))

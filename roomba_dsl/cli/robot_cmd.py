"""Commands of this area (filled in by its issue)."""

from __future__ import annotations

from typing import Any


def register(top: Any, groups: dict[str, Any]) -> None:
    """Add this module's sub-commands to the parser."""
    del top, groups

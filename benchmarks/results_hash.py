"""Check: a speed change left the dry-run's numbers bit for bit as they were.

For every example mission (examples/missions/*.mission), closed and open loop where the
mission allows it: the lock-step results of ``DryRun.trials(300, 7)`` (one process: every trial's
:class:`RunResult`, which the summary is made from) and
three single trials (seeds 0 to 2, the executor on a TopologicalRobot), hashed (SHA-256
of their repr; floats print exactly). Run it before and after a change and compare the
lines; ``--save FILE`` / ``--check FILE`` do the comparison.

    .venv/bin/python benchmarks/results_hash.py [--save FILE | --check FILE]
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from collections.abc import Callable
from pathlib import Path

from roomba_dsl.errors import RoombaDslError
from roomba_dsl.execute.dryrun import DryRun
from roomba_dsl.execute.pool import run_lockstep
from roomba_dsl.localize.profile import load_profile
from roomba_dsl.mission.load import compile_mission_file

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = sorted((ROOT / "examples" / "missions").glob("*.mission"))


def _digest(value: object) -> str:
    return hashlib.sha256(repr(value).encode()).hexdigest()[:16]


def lines() -> list[str]:
    """One line per mission and loop: its name and the two hashes."""
    profile = load_profile()
    out = []
    for mission in MISSIONS:
        compiled = compile_mission_file(str(mission), None)
        for open_loop in (False, True):
            loop = "open" if open_loop else "closed"
            try:
                run = DryRun.prepare(compiled.plan, compiled.the_map, profile, open_loop=open_loop)
            except RoombaDslError as exc:  # open loop with `start unknown`
                out.append(f"{mission.name} {loop}: not run ({type(exc).__name__})")
                continue
            results, complete = run_lockstep(run, range(7, 307))
            singles = [run.trial(seed, keep_reports=True) for seed in range(3)]
            out.append(
                f"{mission.name} {loop}: trials {_digest((results, complete))} "
                f"singles {_digest(singles)}"
            )
    return out


def main() -> int:
    return check_lines(lines, __doc__.splitlines()[0])


def check_lines(make: Callable[[], list[str]], description: str) -> int:
    """Print ``make()``'s lines; ``--save FILE`` keeps them, ``--check FILE`` compares
    (exit 1 if any differ). Also what benchmarks/sparse_hash.py runs."""
    parser = argparse.ArgumentParser(description=description)
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--save", type=Path, metavar="FILE")
    group.add_argument("--check", type=Path, metavar="FILE")
    args = parser.parse_args()
    got = make()
    print("\n".join(got))
    if args.save:
        args.save.write_text("\n".join(got) + "\n")
    if args.check:
        want = args.check.read_text().splitlines()
        differ = [g for g, w in zip(got, want, strict=True) if g != w]
        print(f"{len(differ)} of {len(got)} differ" if differ else "all identical")
        return 1 if differ else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())

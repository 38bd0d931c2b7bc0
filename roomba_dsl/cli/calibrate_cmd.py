"""`roomba-dsl calibrate`: trip logs of a floor ▶ a fitted robot profile (and map table)."""

from __future__ import annotations

import argparse
import json
import math
import os
from typing import TYPE_CHECKING, Any

from roomba_dsl.cli.progress import Progress
from roomba_dsl.errors import UsageError

if TYPE_CHECKING:
    from roomba_dsl.localize.calibrate import Calibration, CrossroadFigure
    from roomba_dsl.localize.mark_rates import RateFigure
    from roomba_dsl.localize.profile import RobotProfile

FITTED_KEYS = ("tau_m", "gate_m", "turn_spread_deg", "turn_floor")


def register(top: Any, groups: dict[str, Any]) -> None:
    """Add `calibrate`."""
    del groups
    p = top.add_parser(
        "calibrate",
        help="fit the sensing profile and turn reliabilities to a floor's trip logs",
        description="Fit the shape likelihood (tau_m, gate_m), the rotation spread "
        "(turn_spread_deg, turn_floor), the tape marks' reading errors (miss_p, "
        "miscount_p, false_p, from the logs' stripes) and p(turn | action) to unlabeled "
        "trip logs of one map, by EM over the filter's forward-backward smoothing, and write the "
        "profile (for --profile of localize, dry-run and run). Exit 0 ok, 1 a trip log "
        "or map is wrong or too short to calibrate on, 2 a file cannot be read or written.",
    )
    p.add_argument("trips", nargs="+", metavar="TRIP.jsonl", help="trip logs driven on MAP")
    p.add_argument("--map", required=True, metavar="MAP", help="the map the trips were driven on")
    p.add_argument("--out", required=True, metavar="PROFILE.yaml", help="the profile to write")
    p.add_argument("--profile", metavar="FILE", help="profile to start from (default: Roomba 521)")
    p.add_argument(
        "--update-map",
        metavar="NEW.yaml",
        help="also write MAP with the fitted p(turn | action): the map's table, and a "
        "crossroad's own columns where its crossings show it differs",
    )
    p.add_argument(
        "--in-place",
        action="store_true",
        help="let --update-map name MAP itself (by default it must be a new file)",
    )
    p.add_argument(
        "--prior-strength",
        type=float,
        default=None,
        metavar="K",
        help="pseudo-crossings pulling each crossroad's table toward the map's (default 20)",
    )
    p.add_argument("--json", action="store_true", help="print the fit as JSON")
    p.set_defaults(handler=_calibrate)


def _calibrate(args: argparse.Namespace) -> int:
    # Imported here: other commands start without numpy and the filter.
    from roomba_dsl.localize.calibrate import PRIOR_STRENGTH, calibrate
    from roomba_dsl.localize.profile import load_profile, write_profile
    from roomba_dsl.localize.triplog import read_trip
    from roomba_dsl.map.load import load_map

    prior = PRIOR_STRENGTH if args.prior_strength is None else args.prior_strength
    if not (math.isfinite(prior) and prior > 0):
        raise UsageError(f"--prior-strength {args.prior_strength}: a number of crossings above 0")
    _check_outputs(args)
    the_map = load_map(args.map)
    base = load_profile(args.profile)
    trips = []
    for file in args.trips:
        segments = read_trip(file).segments
        trips.append(
            (file, [(s.action, s.samples) for s in segments], [s.stripes for s in segments])
        )
    progress = Progress()
    try:
        result = calibrate(the_map, base, trips, prior_strength=prior, progress=progress.em_step)
    finally:
        progress.done()
    note = (
        f"fitted by `roomba-dsl calibrate` from {len(trips)} trip logs "
        f"({result.crossroads} crossroads) on map {the_map.name}"
    )
    document = _map_document(args, result) if args.update_map else None  # checked first
    write_profile(args.out, _profile_text(result, base, note))
    if document is not None:
        from roomba_dsl.localize.mapupdate import write_map_document

        write_map_document(document, args.update_map, f"Turn reliabilities {note}.")
    if args.json:
        print(json.dumps(_to_json(args, the_map.name, result), indent=1))
    else:
        _print(args, the_map.name, len(the_map.directed_paths), result)
    return 0


def _profile_text(result: Calibration, base: RobotProfile, note: str) -> str:
    from roomba_dsl.localize.mark_rates import RATES
    from roomba_dsl.localize.profile import profile_text

    comments = {
        ("localization", key): f"was {getattr(result.before, key):.6g}" for key in FITTED_KEYS
    }
    for f in result.marks.figures:
        comments["marks", f.key] = f"was {f.profile:.6g}" if f.differs else _mark_reason(f)
    keep = [("localization", key) for key in FITTED_KEYS] + [("marks", k) for k in RATES]
    return profile_text(result.profile(base), keep=keep, comments=comments, header=[note])


def _map_document(args: argparse.Namespace, result: Calibration) -> dict[str, Any]:
    from roomba_dsl.localize.mapupdate import document_with_reliability

    return document_with_reliability(args.map, result.map_table(), result.overrides())


def _check_outputs(args: argparse.Namespace) -> None:
    """Before any work: each output can be written where it is asked, and never over an
    input (unless --in-place for the map) nor over the other output."""
    for option, path in (("--out", args.out), ("--update-map", args.update_map)):
        if path and os.path.isdir(path):
            raise UsageError(f"{option} {path}: is a folder", hint="name the file to write")
        if path and not os.path.isdir(os.path.dirname(os.path.abspath(path))):
            raise UsageError(f"{option} {path}: no such folder to write it in")
    inputs = {os.path.realpath(f): f for f in [*args.trips, args.map, args.profile] if f}
    out = os.path.realpath(args.out)
    if out in inputs:
        raise UsageError(
            f"--out {args.out}: would overwrite the input {inputs[out]}", hint="write a new file"
        )
    if args.update_map:
        new = os.path.realpath(args.update_map)
        same_map = new == os.path.realpath(args.map)
        if new == out or (new in inputs and not (same_map and args.in_place)):
            raise UsageError(
                f"--update-map {args.update_map}: would overwrite "
                f"{args.out if new == out else inputs[new]}",
                hint="write a new file (or add --in-place to replace MAP itself)",
            )


def _print(args: argparse.Namespace, map_name: str, paths: int, result: Calibration) -> None:
    gain = (result.log_likelihood_after - result.log_likelihood_before) / max(result.crossroads, 1)
    print(
        f"calibrate: {len(args.trips)} trip logs on map {map_name} ({paths} directed paths): "
        f"{result.segments} segments, {result.crossroads} crossroads between them, "
        f"{result.rotations} rotations measured"
    )
    print(
        f"EM: {len(result.history)} E-steps; log-likelihood {result.log_likelihood_before:,.1f} "
        f"-> {result.log_likelihood_after:,.1f} ({gain:+.3f} per crossroad)"
    )
    _print_sensing(result)
    _print_marks(result)
    _print_table(result)
    _print_crossroads(result.figures)
    print(f"\nwrote {args.out}")
    if args.update_map:
        count = len(result.overrides())
        print(f"wrote {args.update_map} (the fitted table; {_columns(count)})")


def _print_sensing(result: Calibration) -> None:
    print(f"\n{'sensing':<17} {'start':>8} {'fitted':>8}")
    for key in FITTED_KEYS:
        notes = [b.removeprefix(f"{key} ") for b in result.at_bounds if b.startswith(key)]
        if key.startswith("turn") and not result.rotation_fitted:
            notes.append("not fitted: too few rotations measured")
        print(
            f"  {key:<15} {getattr(result.before, key):>8.4g} {getattr(result.after, key):>8.4g}"
            + (f"   ({'; '.join(notes)})" if notes else "")
        )


def _print_marks(result: Calibration) -> None:
    """The reading rates: each estimate, what it rests on and what the profile got."""
    print(f"\n{'tape marks':<17} {'start':>8} {'fitted':>8}   estimate ± sd, from readings")
    for f in result.marks.figures:
        print(
            f"  {f.key:<15} {f.profile:>8.4g} {f.written:>8.4g}   "
            f"{f.estimate:.4f}±{f.sd:.4f}, {f.events:.0f} of {f.readings:.0f} "
            f"{f.decided_by}: {_mark_reason(f)}"
        )


def _mark_reason(f: RateFigure) -> str:
    if f.differs:
        return "differs from the profile's"
    if f.readings < 1:
        return "kept: none in the logs"
    return "kept: agrees with the profile's"


def _print_table(result: Calibration) -> None:
    from roomba_dsl.localize.bayes import ACTIONS
    from roomba_dsl.localize.reliabilities import TURNS

    print("\np(turn | action) on the whole map, ± standard deviation")
    header = "".join(f"{t.value:<13}" for t in TURNS)
    print(f"  {'action':<9}{header}{'crossings':>9} {'crossroads':>10}")
    for a, action in enumerate(ACTIONS):
        cells = "".join(
            f"{f'{result.table[a, t]:.3f}±{result.table_sd[a, t]:.3f}':<13}"
            for t in range(len(TURNS))
        )
        print(
            f"  {action.word:<9}{cells}{result.crossings[a]:>9.0f} {result.crossroads_used[a]:>10}"
        )


def _columns(count: int) -> str:
    if count == 1:
        return "1 crossroad with columns of its own"
    return f"{count} crossroads with columns of their own"


def _print_crossroads(figures: tuple[CrossroadFigure, ...]) -> None:
    """The crossroads whose figures the new map carries or changes."""
    from roomba_dsl.localize.reliabilities import TURNS

    shown = [f for f in figures if f.written is not None or "dropped" in f.reason]
    own = {f.crossroad for f in figures if f.written is not None}
    print(
        f"\nper crossroad: {_columns(len(own))} "
        f"({sum(f.written is not None for f in figures)} of {len(figures)} crossroad-action "
        "pairs; the rest use the map's table)"
    )
    for f in shown:
        values = f.written if f.written is not None else f.p
        cells = "  ".join(f"{t.value} {p:.2f}" for t, p in zip(TURNS, values, strict=True))
        print(
            f"  {f.crossroad} {f.action.word:<8} {cells}  ({f.crossings:.0f} crossings): {f.reason}"
        )


def _to_json(args: argparse.Namespace, map_name: str, result: Calibration) -> dict[str, Any]:
    from roomba_dsl.localize.bayes import ACTIONS
    from roomba_dsl.localize.reliabilities import TURNS

    def cells(values: Any) -> dict[str, float]:
        return {t.value: round(float(v), 6) for t, v in zip(TURNS, values, strict=True)}

    return {
        "map": map_name,
        "trips": list(args.trips),
        "segments": result.segments,
        "crossroads": result.crossroads,
        "rotations": result.rotations,
        "e_steps": len(result.history),
        "log_likelihood": {
            "before": round(result.log_likelihood_before, 4),
            "after": round(result.log_likelihood_after, 4),
            "history": [round(v, 4) for v in result.history],
        },
        "sensing": {
            "before": {k: getattr(result.before, k) for k in FITTED_KEYS},
            "after": {k: round(getattr(result.after, k), 6) for k in FITTED_KEYS},
            "rotation_fitted": result.rotation_fitted,
            "at_bounds": list(result.at_bounds),
        },
        "marks": {
            f.key: {
                "before": f.profile,
                "after": round(f.written, 6),
                "estimate": round(f.estimate, 6),
                "sd": round(f.sd, 6),
                "readings": round(f.readings, 3),
                "errors": round(f.events, 3),
                "differs": f.differs,
            }
            for f in result.marks.figures
        },
        "table": {
            action.word: {
                "p": cells(result.table[a]),
                "sd": cells(result.table_sd[a]),
                "crossings": round(float(result.crossings[a]), 3),
                "crossroads": int(result.crossroads_used[a]),
            }
            for a, action in enumerate(ACTIONS)
        },
        "per_crossroad": [
            {
                "crossroad": f.crossroad,
                "action": f.action.word,
                "p": cells(f.p),
                "sd": cells(f.sd),
                "crossings": round(f.crossings, 3),
                "written": None if f.written is None else cells(f.written),
                "reason": f.reason,
            }
            for f in result.figures
        ],
        "out": args.out,
        "update_map": args.update_map,
    }

"""The E-step (localize/smoother.py) against a dense forward-backward written apart."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from roomba_dsl.localize.bayes import ACTIONS
from roomba_dsl.localize.marks import UNEXPLAINED_P, stripe_probabilities
from roomba_dsl.localize.profile import MarkParams, profile_from_values
from roomba_dsl.localize.reliabilities import TURNS, Reliabilities
from roomba_dsl.localize.shape import ReferenceBank, log_likelihoods, match_costs
from roomba_dsl.localize.smoother import Model, Sensing, Smoother
from roomba_dsl.localize.turns import RotationLikelihood, TurnGeometry, trip_rotations
from roomba_dsl.map.load import load_map
from roomba_dsl.map.model import Map
from roomba_dsl.sim.stripes import read_stripes
from tests.calibration_trips import PROFILE, broken, walks
from tests.conftest import MAPS


def naive_expectation(the_map: Map, sensing: Sensing, kidnap: float, trips: list, readings: list):
    """Dense forward-backward written apart: every pair of states, linear space,
    ``Map.p_turn`` for the transitions, each stripe reading weighting the paths by the
    reading table. Returns (log-likelihood, smoothed, counts, mark counts)."""
    names = tuple(the_map.directed_paths)
    n = len(names)
    geometry = TurnGeometry.build(the_map, names)
    rotation = RotationLikelihood(math.radians(sensing.turn_spread_deg), sensing.turn_floor)
    bank = ReferenceBank.build(the_map, PROFILE.localization.resample_points)
    total, smoothed = 0.0, []
    counts = np.zeros((n, len(ACTIONS), len(TURNS)))
    table = np.maximum(stripe_probabilities(sensing.marks), UNEXPLAINED_P)
    truth = np.array([the_map.arrival_mark(name) for name in names])
    marks = np.zeros_like(table)
    for (_, segments), reads in zip(trips, readings, strict=True):
        emit = []
        for (_, samples), read in zip(segments, reads, strict=True):
            j = match_costs(bank, samples[:, 1:3])
            likelihood = np.exp(log_likelihoods(j, sensing.tau_m, sensing.gate_m))
            stripes = 1.0 if read is None else table[truth, read]
            emit.append(n * likelihood / likelihood.sum() * stripes)
        rotations = trip_rotations([s for _, s in segments])
        moves = [None]
        for k in range(1, len(segments)):
            action, measured = segments[k][0], rotations[k]
            move = np.zeros((n, n))
            for i in range(n):
                for q in range(n):
                    p = the_map.p_turn(names[i], action, names[q])
                    rho = 1.0
                    if measured is not None and p > 0:
                        nominal = geometry.nominal_rad(np.array([i]), np.array([q]))
                        rho = float(np.exp(rotation.log_likelihood(measured, nominal))[0])
                    move[i, q] = (1 - kidnap) * p * rho + kidnap / n * (
                        1 / (2 * math.pi) if measured is not None else 1.0
                    )
            moves.append(move)
        alpha = [emit[0] / n]
        scale = [alpha[0].sum()]
        alpha[0] = alpha[0] / scale[0]
        for k in range(1, len(segments)):
            a = (alpha[-1] @ moves[k]) * emit[k]
            scale.append(a.sum())
            alpha.append(a / a.sum())
        beta = [np.ones(n)]
        for k in range(len(segments) - 1, 0, -1):
            beta.insert(0, moves[k] @ (emit[k] * beta[0]) / scale[k])
        total += float(np.sum(np.log(scale)))
        smoothed.append(np.array([a * b for a, b in zip(alpha, beta, strict=True)]))
        for p, read in zip(smoothed[-1], reads, strict=True):
            for i in range(n):
                if read is not None:
                    marks[truth[i], read] += p[i]
        for k in range(1, len(segments)):
            action = ACTIONS.index(segments[k][0])
            for i in range(n):
                for q in range(n):
                    p = the_map.p_turn(names[i], segments[k][0], names[q])
                    if p == 0:
                        continue
                    real = moves[k][i, q] - kidnap / n * (
                        1 / (2 * math.pi) if rotations[k] is not None else 1.0
                    )
                    xi = alpha[k - 1][i] * real * emit[k][q] * beta[k][q] / scale[k]
                    turn = TURNS.index(the_map.turn(names[i], names[q]))
                    counts[i, action, turn] += xi
    return total, smoothed, counts, marks


def stripe_readings(the_map: Map, walked: list, marks: MarkParams) -> list:
    """Per trip, the count read at the end of each segment (None: the map has no marks;
    one reading left out, as a log that missed it)."""
    if not the_map.arrival_marks:
        return [[None] * len(route) for _, _, route in walked]
    rng = np.random.default_rng(5)
    out = [
        [read_stripes(the_map.arrival_mark(p), marks, rng) for p in route] for *_, route in walked
    ]
    out[0][2] = None
    return out


@pytest.mark.parametrize("kidnap", [0.02, 0.0])
@pytest.mark.parametrize("map_name", ["paper", "warehouse", "marked"])
def test_expectation_matches_the_naive_forward_backward(map_name: str, kidnap: float) -> None:
    the_map = load_map(str(MAPS / f"{map_name}.yaml"))
    profile = profile_from_values("p", {"localization": {"kidnap_p": kidnap}})
    walked = walks(the_map, the_map, 4, 7)
    trips = [(name, segments) for name, segments, _ in walked]
    trips[1] = (trips[1][0], broken(trips[1][1], 3))  # one crossroad without a rotation
    # Soft enough that every state matters; marks read badly, so that odd readings occur.
    marks = replace(PROFILE.marks, miss_p=0.2, miscount_p=0.3, false_p=0.1)
    sensing = Sensing(0.2, 3.0, 9.0, 0.05, marks)
    readings = stripe_readings(the_map, walked, marks)
    cal = Smoother.build(the_map, profile)
    evidence = [
        cal.evidence(name, segments, reads)
        for (name, segments), reads in zip(trips, readings, strict=True)
    ]
    assert np.isnan(evidence[1].rotations_rad[3])
    model = Model(sensing, Reliabilities.of_map(the_map, cal.crossroads))
    got = cal.expect(model, evidence)
    log_likelihood, smoothed, counts, mark_counts = naive_expectation(
        the_map, sensing, kidnap, trips, readings
    )
    assert got.log_likelihood == pytest.approx(log_likelihood, rel=1e-9, abs=1e-9)
    for mine, theirs in zip(got.smoothed, smoothed, strict=True):
        np.testing.assert_allclose(mine, theirs, atol=1e-10)
    np.testing.assert_allclose(got.turn_counts, counts, atol=1e-10)
    np.testing.assert_allclose(got.mark_counts, mark_counts, atol=1e-10)
    read = sum(r is not None for reads in readings for r in reads)
    assert got.mark_counts.sum() == pytest.approx(read)
    # Every crossroad's pair posterior is a distribution (kidnap share aside).
    crossroads = sum(len(s) - 1 for _, s in trips)
    assert got.turn_counts.sum() == pytest.approx(crossroads * (1 - kidnap), rel=0.05)

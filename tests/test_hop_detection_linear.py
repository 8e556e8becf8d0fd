"""Hop detection is linear in the log (analyze/hopping.py `_excursions`): the same excursions as
a per-lift-off scan of the later edges (the definition), and a million samples of foot noise
around the lift threshold — an edge at almost every sample — go through it at once."""

import numpy as np

from pneumactl.analyze.hopping import LIFT_M, MIN_FLIGHT_S, _excursions


def _by_definition(t, up):
    edges = np.flatnonzero(np.diff(up.astype(np.int8))) + 1
    out = []
    for s in edges[~up[edges - 1] & up[edges]]:
        after = edges[edges > s]
        if not len(after):
            break
        if t[after[0]] - t[s] >= MIN_FLIGHT_S:
            out.append((int(s), int(after[0])))
    return out


def test_the_same_excursions_as_the_definition():
    rng = np.random.default_rng(4)
    for n, hold in ((2000, 1), (5000, 40), (3000, 200)):
        t = np.arange(n) * 1e-3
        up = np.repeat(rng.random(n // hold + 1) < 0.5, hold)[:n]  # runs of `hold` samples
        up[0] = rng.random() < 0.5
        assert _excursions(t, up) == _by_definition(t, up)
    t = np.arange(10) * 1e-3
    assert _excursions(t, np.zeros(10, bool)) == [] and _excursions(t, np.ones(10, bool)) == []


def test_a_million_samples_of_foot_noise_at_the_threshold():
    n = 1_000_000
    t = np.arange(n) * 1e-3
    y = LIFT_M + 1e-4 * np.random.default_rng(5).standard_normal(n)  # white noise around the lift threshold
    out = _excursions(t, y > LIFT_M)
    assert all(t[e] - t[s] >= MIN_FLIGHT_S for s, e in out)  # (and it returns: a scan per lift-off took minutes)

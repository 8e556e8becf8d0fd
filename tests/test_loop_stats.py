"""The live run's loop summary is kept in fixed-size histograms (run/loop_stats.py), so a run's
memory does not grow with its length; its percentiles match the exact ones of every row within
the histogram's 1.2 % bin width, and merging the statistics of two runs equals adding both."""

import numpy as np

from pneumactl.run.loop_stats import EDGES_S, LoopStats


def _rows(n, seed):
    rng = np.random.default_rng(seed)
    period = 1e-3 + np.abs(rng.standard_cauchy(n)) * 5e-6  # a pacer's heavy-tailed jitter
    compute = rng.lognormal(np.log(80e-6), 0.4, n)
    late = (period - 1e-3 > 2e-4).astype(float)
    return np.column_stack([np.arange(n) * 1e-3, period, np.zeros(n), compute, late, np.zeros(n)])


def test_percentiles_match_the_exact_ones_within_a_bin():
    rows = _rows(200_000, 1)
    stats = LoopStats(1e-3)
    for block in np.array_split(rows, 2000):  # as the loop hands them over, 100 rows at a time
        stats.add(block)
    err = np.abs(rows[1:, 1] - 1e-3)
    for q in (50, 99, 99.9):
        exact = np.percentile(err, q)
        assert abs(stats.period_error_s(q) / exact - 1) < 0.012, q
    assert abs(stats.compute_s(99) / np.percentile(rows[:, 3], 99) - 1) < 0.012
    s = stats.summary()
    assert s["period_error_max_s"] == err.max() and s["late_fraction"] == np.mean(rows[:, 4] > 0)
    assert s["last_cycle_t_s"] == rows[-1, 0]


def test_memory_is_fixed_whatever_the_length():
    stats = LoopStats(1e-3)
    size = stats._err.nbytes + stats._compute.nbytes
    for k in range(50):
        stats.add(_rows(10_000, k))
    assert stats._err.nbytes + stats._compute.nbytes == size == 2 * 8 * (len(EDGES_S) + 1)
    assert stats.n == 500_000


def test_merging_two_runs_is_adding_both():
    a, b = _rows(5000, 2), _rows(7000, 3)
    both = LoopStats(1e-3)
    both.add(np.vstack([a, b]))
    merged = LoopStats(1e-3)
    merged.add(a)
    second = LoopStats(1e-3)
    second.add(b)
    merged = merged.merge(second)
    # the second run's first period is nominal in its own statistics, so one row differs at most
    assert abs(int(merged._err.sum()) - int(both._err.sum())) <= 1
    assert merged.n == both.n and merged.late == both.late and merged.err_max_s == both.err_max_s

"""The live loop's timing summary, accumulated as the run goes: fixed-size histograms, so a
24-hour run costs the same memory as a 10-second one (keeping every `/loop/timing` row cost
48 bytes a cycle: +170 MB an hour at 1 kHz)."""

from __future__ import annotations

import numpy as np

# 1 ns ... 100 s, 200 bins a decade: a percentile read off a bin is within 1.2 % of the exact one
EDGES_S = np.logspace(-9, 2, 11 * 200 + 1)


class LoopStats:
    """Period error |period - dt|, compute time, late and missed counts of a live run's cycles."""

    def __init__(self, dt: float):
        self.dt = dt
        self.n = 0  # cycles seen
        self.late = 0  # cycles flagged late
        self.missed = 0  # whole periods skipped
        self.err_max_s = 0.0
        self.last_t_s = float("nan")
        self._err = np.zeros(len(EDGES_S) + 1, dtype=np.int64)
        self._compute = np.zeros(len(EDGES_S) + 1, dtype=np.int64)

    def add(self, rows: np.ndarray) -> None:
        """Rows of /loop/timing: (t_s, period_s, wake_error_s, compute_s, late, missed)."""
        if not len(rows):
            return
        periods = rows[1:, 1] if self.n == 0 else rows[:, 1]  # the first cycle's period is nominal
        err = np.abs(periods - self.dt)
        self._err += np.bincount(np.searchsorted(EDGES_S, err), minlength=len(self._err))
        self._compute += np.bincount(np.searchsorted(EDGES_S, rows[:, 3]), minlength=len(self._compute))
        if len(err):
            self.err_max_s = max(self.err_max_s, float(err.max()))
        self.n += len(rows)
        self.late += int(np.count_nonzero(rows[:, 4] > 0))
        self.missed += int(rows[:, 5].sum())
        self.last_t_s = float(rows[-1, 0])

    def merge(self, other: "LoopStats") -> "LoopStats":
        out = LoopStats(self.dt)
        out.n, out.late, out.missed = self.n + other.n, self.late + other.late, self.missed + other.missed
        out.err_max_s = max(self.err_max_s, other.err_max_s)
        out.last_t_s = other.last_t_s if other.n else self.last_t_s
        out._err, out._compute = self._err + other._err, self._compute + other._compute
        return out

    @staticmethod
    def _percentile(hist: np.ndarray, q: float, top: float) -> float:
        total = int(hist.sum())
        if total == 0:
            return float("nan")
        i = int(np.searchsorted(np.cumsum(hist), q / 100.0 * total, side="left"))
        if i == 0:
            return 0.0  # below a nanosecond
        if i >= len(EDGES_S):
            return top
        return float(min(np.sqrt(EDGES_S[i - 1] * EDGES_S[i]), top))  # the bin's geometric middle

    def period_error_s(self, q: float) -> float:
        return self._percentile(self._err, q, self.err_max_s)

    def compute_s(self, q: float) -> float:
        return self._percentile(self._compute, q, float("inf"))

    def summary(self) -> dict:
        """The run summary's `loop` object (docs/json.md); empty for a run of under 3 cycles."""
        if self.n < 3:
            return {}
        return {"period_error_p50_s": self.period_error_s(50), "period_error_p99_s": self.period_error_s(99),
                "period_error_p999_s": self.period_error_s(99.9), "period_error_max_s": self.err_max_s,
                "late_fraction": self.late / self.n, "missed_cycles": self.missed, "last_cycle_t_s": self.last_t_s,
                "compute_p99_s": self.compute_s(99)}

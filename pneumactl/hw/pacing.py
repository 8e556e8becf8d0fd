"""Software pacing for drivers without a hardware sample clock: sleep, then spin.

`time.sleep` overshoots by tens of microseconds (and by milliseconds when the
virtual machine is descheduled), so the pacer sleeps until a margin before the
deadline and spins on `perf_counter` for the rest.  Deadlines are a fixed grid
(start + k * period): a late cycle does not shift the ones after it, and when a
whole period is lost the grid skips ahead and the skipped periods are counted.
"""

from __future__ import annotations

import time

from .base import Cycle

SPIN_MARGIN_S = 300e-6  # sleep until this long before the deadline, then spin
LATE_TOLERANCE = 0.2  # a cycle starting more than 20 % of a period after its deadline is late


class SleepSpinPacer:
    def __init__(self, clock=time.perf_counter, sleep=time.sleep):
        self.clock, self.sleep = clock, sleep
        self.period = 0.0
        self.t0 = 0.0
        self.k = 0

    def start(self, period_s: float) -> None:
        self.period = period_s
        self.t0 = self.clock()
        self.k = 0

    def wait(self) -> Cycle:
        """Block until the next deadline of the grid; say whether it was met."""
        if self.k == 0:
            self.k = 1
            return Cycle(0.0, False, 0)
        deadline = self.t0 + self.k * self.period
        now = self.clock()
        if deadline - now > SPIN_MARGIN_S:
            self.sleep(deadline - now - SPIN_MARGIN_S)
        while self.clock() < deadline:
            pass
        now = self.clock()
        lag = now - deadline
        missed = int(lag // self.period) if lag >= self.period else 0
        self.k += 1 + missed
        return Cycle((self.k - 1) * self.period, lag > LATE_TOLERANCE * self.period, missed)

"""Interlocks of a live run, from the recipe's [limits] and sensor ranges.

Checked every cycle on what the rig measured (never on plant truth): position,
pressure and force limits; sensor dropout (not a number, volts outside the
sensor's output range, a reading that stops changing); too many consecutive late
cycles.  The first that trips ends the run: the loop puts the outputs safe in the
same cycle.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit
from ..control.measurement import F_A, P_A, P_B, X_M

RANGE_MARGIN_V = 0.25  # volts beyond a sensor's output span that mean a fault, not a reading


# what _check_cycle found; the index says which sensor
OK, LATE, NOT_A_NUMBER, OUT_OF_RANGE, STUCK, POSITION, PRESSURE, FORCE, POSITION_NAN = range(9)


@njit(cache=True)
def _check_cycle(volts, v_lo, v_hi, previous, same, max_stuck, x, x_min, x_max, has_position,
                 p_a, p_b, p_max, has_pressure, f_a, f_max):
    """One cycle's sensor and limit checks, in the order a trip is reported: compiled, since
    the same checks as numpy array operations took 20-75 us of a 1 ms cycle."""
    n = volts.shape[0]
    for i in range(n):
        if not np.isfinite(volts[i]):
            return NOT_A_NUMBER, i
    for i in range(n):
        if volts[i] < v_lo[i] or volts[i] > v_hi[i]:
            return OUT_OF_RANGE, i
    stuck = -1
    for i in range(n):
        same[i] = same[i] + 1 if volts[i] == previous[i] else 0
        previous[i] = volts[i]
        if stuck < 0 and same[i] >= max_stuck:
            stuck = i
    if stuck >= 0:
        return STUCK, stuck
    if has_position and not (x_min <= x <= x_max):
        return POSITION, 0
    if has_pressure:
        if max(p_a, p_b) > p_max:
            return PRESSURE, 0
        if abs(f_a) > f_max:
            return FORCE, 0
    if not np.isfinite(x):
        return POSITION_NAN, 0
    return OK, 0


class Interlocks:
    def __init__(self, rig, sensor_names: tuple[str, ...]):
        lim = rig.limits
        self.x_min, self.x_max, self.p_max, self.f_max = lim.x_min_m, lim.x_max_m, lim.p_max_pa, lim.f_max_n
        self.max_late = lim.max_consecutive_late_cycles
        self.max_stuck = lim.max_stuck_cycles
        self.names = sensor_names
        lo = [min(rig.sensors[n].volts_low_v, rig.sensors[n].volts_high_v) - RANGE_MARGIN_V for n in sensor_names]
        hi = [max(rig.sensors[n].volts_low_v, rig.sensors[n].volts_high_v) + RANGE_MARGIN_V for n in sensor_names]
        self.v_lo, self.v_hi = np.array(lo), np.array(hi)
        self.has_position = any(rig.sensors[n].measures == "x" for n in sensor_names)
        self.has_pressure = any(rig.sensors[n].measures in ("p_a", "p_b") for n in sensor_names)
        self.previous = np.full(len(sensor_names), np.nan)
        self.same = np.zeros(len(sensor_names), dtype=np.int64)
        self._f_max = np.inf if self.f_max is None else float(self.f_max)
        self.late_run = 0
        self.late_total = 0

    def check(self, volts: np.ndarray, meas: np.ndarray, late: bool, missed: int) -> str | None:
        """The reason to trip, or None."""
        self.late_total += int(late) + missed
        self.late_run = self.late_run + 1 + missed if (late or missed) else 0
        if self.late_run > self.max_late:
            return f"{self.late_run} consecutive late control cycles (limit {self.max_late})"
        code, i = _check_cycle(volts, self.v_lo, self.v_hi, self.previous, self.same, self.max_stuck,
                               meas[X_M], self.x_min, self.x_max, self.has_position, meas[P_A], meas[P_B],
                               self.p_max, self.has_pressure, meas[F_A], self._f_max)
        if code == OK:
            return None
        return self._reason(code, i, volts, meas)

    def _reason(self, code: int, i: int, volts: np.ndarray, meas: np.ndarray) -> str:
        if code == NOT_A_NUMBER:
            return f"sensor {self.names[i]} dropout: its reading is not a number"
        if code == OUT_OF_RANGE:
            return (f"sensor {self.names[i]} dropout: {volts[i]:.3f} V is outside its output range "
                    f"({self.v_lo[i] + RANGE_MARGIN_V:g}..{self.v_hi[i] - RANGE_MARGIN_V:g} V)")
        if code == STUCK:
            return f"sensor {self.names[i]} dropout: the same reading {self.max_stuck} cycles in a row"
        if code == POSITION:
            return (f"position {meas[X_M] * 1e3:.2f} mm outside the limits "
                    f"{self.x_min * 1e3:g}..{self.x_max * 1e3:g} mm")
        if code == PRESSURE:
            p = max(meas[P_A], meas[P_B])
            return f"pressure {p / 1e5:.3f} bar(abs) above the limit {self.p_max / 1e5:g} bar"
        if code == FORCE:
            return f"actuator force {meas[F_A]:.1f} N beyond the limit +-{self.f_max:g} N"
        return "position is not a number"

"""Interlocks of a live run, from the recipe's [limits] and sensor ranges.

Checked every cycle on what the rig measured (never on plant truth): position,
pressure and force limits; sensor dropout (not a number, volts outside the
sensor's output range, a reading that stops changing); too many consecutive late
cycles.  The first that trips ends the run: the loop puts the outputs safe in the
same cycle.
"""

from __future__ import annotations

import math

import numpy as np

from ..control.measurement import F_A, P_A, P_B, X_M

RANGE_MARGIN_V = 0.25  # volts beyond a sensor's output span that mean a fault, not a reading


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
        self.late_run = 0
        self.late_total = 0

    def check(self, volts: np.ndarray, meas: np.ndarray, late: bool, missed: int) -> str | None:
        """The reason to trip, or None."""
        self.late_total += int(late) + missed
        self.late_run = self.late_run + 1 + missed if (late or missed) else 0
        if self.late_run > self.max_late:
            return f"{self.late_run} consecutive late control cycles (limit {self.max_late})"
        bad = np.flatnonzero(~np.isfinite(volts))
        if bad.size:
            return f"sensor {self.names[bad[0]]} dropout: its reading is not a number"
        out = np.flatnonzero((volts < self.v_lo) | (volts > self.v_hi))
        if out.size:
            i = out[0]
            return (f"sensor {self.names[i]} dropout: {volts[i]:.3f} V is outside its output range "
                    f"({self.v_lo[i] + RANGE_MARGIN_V:g}..{self.v_hi[i] - RANGE_MARGIN_V:g} V)")
        same = volts == self.previous
        self.same = np.where(same, self.same + 1, 0)
        self.previous = volts.copy()
        stuck = np.flatnonzero(self.same >= self.max_stuck)
        if stuck.size:
            return f"sensor {self.names[stuck[0]]} dropout: the same reading {self.max_stuck} cycles in a row"
        if self.has_position and not (self.x_min <= meas[X_M] <= self.x_max):
            return (f"position {meas[X_M] * 1e3:.2f} mm outside the limits "
                    f"{self.x_min * 1e3:g}..{self.x_max * 1e3:g} mm")
        if self.has_pressure:
            p = max(meas[P_A], meas[P_B])
            if p > self.p_max:
                return f"pressure {p / 1e5:.3f} bar(abs) above the limit {self.p_max / 1e5:g} bar"
            if self.f_max is not None and abs(meas[F_A]) > self.f_max:
                return f"actuator force {meas[F_A]:.1f} N beyond the limit +-{self.f_max:g} N"
        if not math.isfinite(meas[X_M]):
            return "position is not a number"
        return None

"""Interlocks of a live run, from the recipe's [limits] and sensor ranges.

Checked every cycle on what the rig measured (never on plant truth): the travel of
every position the rig measures (slide or housing, the hopper's foot, a second axis), each
chamber's pressure, the actuator and contact forces; sensor dropout (not a number, volts outside the
sensor's output range, a reading that stops changing); too many consecutive late
cycles.  The first that trips ends the run: the loop puts the outputs safe in the
same cycle.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit
from ..control.measurement import F_A, F_EXT, MEAS_FIELDS, X_M, Y_M, extra_measurement_fields

RANGE_MARGIN_V = 0.25  # volts beyond a sensor's output span that mean a fault, not a reading


# what _check_cycle found; the index says which sensor or which limit
OK, LATE, NOT_A_NUMBER, OUT_OF_RANGE, STUCK, LIMIT, POSITION_NAN = range(7)


@njit(cache=True)
def _check_cycle(volts, v_lo, v_hi, previous, same, max_stuck, meas, slots, lo, hi, x, over, grace):
    """One cycle's sensor and limit checks, in the order a trip is reported: compiled, since
    the same checks as numpy array operations took 20-75 us of a 1 ms cycle. Limit k holds
    meas[slots[k]] within lo[k] ... hi[k], or is outside for at most grace[k] cycles in a row
    (over[k] counts them)."""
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
    for k in range(slots.shape[0]):
        v = meas[slots[k]]
        if lo[k] <= v <= hi[k]:
            over[k] = 0
        else:
            over[k] += 1
            if over[k] > grace[k]:
                return LIMIT, k
    if not np.isfinite(x):
        return POSITION_NAN, 0
    return OK, 0


def _limits(rig, measures: set[str]) -> list[tuple[int, float, float, str]]:
    """(measurement slot, low, high, kind) of every limit the rig's sensors can watch: the housing
    or slide travel, the hopper's foot, a second axis, each chamber's pressure, the actuator force
    and the contact force of a load cell."""
    lim = rig.limits
    fields = MEAS_FIELDS + extra_measurement_fields(rig)
    out = []
    if "x" in measures:
        out.append((X_M, lim.x_min_m, lim.x_max_m, "position"))
    if "y" in measures and (lim.y_min_m is not None or lim.y_max_m is not None):
        out.append((Y_M, -np.inf if lim.y_min_m is None else lim.y_min_m,
                    np.inf if lim.y_max_m is None else lim.y_max_m, "foot position"))
    if "z" in measures and lim.z_min_m is not None and lim.z_max_m is not None:
        out.append((fields.index("z_m"), lim.z_min_m, lim.z_max_m, "z position"))
    for chamber in ("a", "b", "c", "d"):
        if f"p_{chamber}" in measures:
            out.append((fields.index(f"p_{chamber}_pa"), -np.inf, lim.p_max_pa, f"pressure {chamber}"))
    f_max = np.inf if lim.f_max_n is None else float(lim.f_max_n)
    if {"p_a", "p_b"} <= measures:
        out.append((F_A, -f_max, f_max, "actuator force"))
    f_contact = f_max if lim.f_contact_max_n is None else float(lim.f_contact_max_n)
    if "f_ext" in measures:
        out.append((F_EXT, -f_contact, f_contact, "contact force"))
    if "f_z" in measures:
        out.append((fields.index("f_z_n"), -f_contact, f_contact, "z contact force"))
    return out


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
        self.limits = _limits(rig, {rig.sensors[n].measures for n in sensor_names})
        self.slots = np.array([k[0] for k in self.limits], dtype=np.int64)
        self.lo = np.array([k[1] for k in self.limits], dtype=float)
        self.hi = np.array([k[2] for k in self.limits], dtype=float)
        # a load cell's contact force may pass its limit for an impact's spike (limits.contact_overload);
        # every other limit trips on the first cycle beyond it
        spike = int(round(lim.contact_overload_s * rig.control_rate_hz))
        self.grace = np.array([spike if kind.endswith("contact force") else 0 for *_, kind in self.limits],
                              dtype=np.int64)
        self.over = np.zeros(len(self.limits), dtype=np.int64)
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
        code, i = _check_cycle(volts, self.v_lo, self.v_hi, self.previous, self.same, self.max_stuck, meas,
                               self.slots, self.lo, self.hi, meas[X_M], self.over, self.grace)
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
        if code == LIMIT:
            slot, lo, hi, kind = self.limits[i]
            v = meas[slot]
            if kind.endswith("position"):
                return f"{kind} {v * 1e3:.2f} mm outside the limits {lo * 1e3:g}..{hi * 1e3:g} mm"
            if kind.startswith("pressure"):
                return f"{kind} {v / 1e5:.3f} bar(abs) above the limit {hi / 1e5:g} bar"
            held = f" for {self.over[i]} cycles (limits.contact_overload allows {self.grace[i]})" if self.grace[i] else ""
            return f"{kind} {v:.1f} N beyond the limit +-{hi:g} N{held}"
        return "position is not a number"

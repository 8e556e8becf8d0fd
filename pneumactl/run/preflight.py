"""`pneumactl rigs check`: what a lab runs before the first live run on a rig.

Opens every configured device through the same driver a run would use, puts every
output in its safe state first, reads each sensor a few cycles on the driver's own
clock (volts, SI value, inside the sensor's output span or not), times the I/O of a
control cycle paced at the rig's rate, says whether a hardware output watchdog
guards the valves, and closes (outputs safe again).  Nothing here is a control law:
the valves are only ever written their safe values.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..hw.base import DeviceLost, DriverFault, put_safe
from .interlocks import RANGE_MARGIN_V

READ_CYCLES = 5  # readings per sensor shown
TIMED_CYCLES = 200  # paced cycles timed for the achievable rate

_DISPLAY = {"position": (1e3, "mm"), "pressure": (1e-3, "kPa abs"), "force": (1.0, "N")}


@dataclass
class SensorCheck:
    name: str
    channel: str
    quantity: str
    volts_mean_v: float
    volts_min_v: float
    volts_max_v: float
    value_si: float  # mean, SI (m, Pa abs, N)
    span_v: tuple[float, float]
    in_range: bool


@dataclass
class PreflightResult:
    rig: str
    driver: str
    control_rate_hz: float
    sensors: list[SensorCheck]
    valves: list[dict]
    watchdog: str
    watchdog_present: bool
    io_p50_s: float
    io_p99_s: float
    period_p50_s: float
    late_cycles: int
    missed_cycles: int
    timed_cycles: int
    notes: list[str] = field(default_factory=list)

    @property
    def achievable_rate_hz(self) -> float:
        return 1.0 / self.io_p99_s if self.io_p99_s > 0 else float("inf")

    @property
    def ok(self) -> bool:
        return all(s.in_range for s in self.sensors)

    def to_json(self) -> dict:
        return {
            "rig": self.rig, "driver": self.driver, "ok": self.ok, "control_rate_hz": self.control_rate_hz,
            "sensors": [{"name": s.name, "channel": s.channel, "quantity": s.quantity, "volts_mean_v": s.volts_mean_v,
                         "volts_min_v": s.volts_min_v, "volts_max_v": s.volts_max_v, "value_si": s.value_si,
                         "span_low_v": s.span_v[0], "span_high_v": s.span_v[1], "in_range": s.in_range}
                        for s in self.sensors],
            "valves_safe": self.valves, "watchdog": self.watchdog, "watchdog_present": self.watchdog_present,
            "io_p50_s": self.io_p50_s, "io_p99_s": self.io_p99_s, "achievable_rate_hz": self.achievable_rate_hz,
            "period_p50_s": self.period_p50_s, "late_cycles": self.late_cycles, "missed_cycles": self.missed_cycles,
            "timed_cycles": self.timed_cycles, "notes": self.notes,
        }


def display_value(quantity: str, value_si: float) -> tuple[float, str]:
    scale, unit = _DISPLAY.get(quantity, (1.0, "SI"))
    return value_si * scale, unit


def preflight(rig, driver, clock=time.perf_counter, timed_cycles: int = TIMED_CYCLES) -> PreflightResult:
    dt = 1.0 / rig.control_rate_hz
    safe = [vb.safe_voltage_v if vb.safe_state is None else int(vb.safe_state) for vb in rig.valves
            if vb.name in driver.outputs]
    def confirm_safe(when: str) -> None:
        outcome = put_safe(driver)
        if not outcome.ok:
            cls = DeviceLost if outcome.device_lost else DriverFault
            raise cls(f"{when}, the outputs' safe values were refused: " + "; ".join(outcome.refused))

    driver.open()
    try:
        confirm_safe("after opening")
        driver.start(dt)
        readings = []
        io, periods, late, missed = [], [], 0, 0
        t_prev = None
        for k in range(READ_CYCLES + timed_cycles):
            cycle = driver.wait()
            t0 = clock()
            volts = np.asarray(driver.read(), dtype=float)
            if driver.outputs:
                driver.write(safe)  # the cycle's write, always the safe value
            t1 = clock()
            if k < READ_CYCLES:
                readings.append(volts)
                continue
            io.append(t1 - t0)
            if t_prev is not None:
                periods.append(t0 - t_prev)
            t_prev = t0
            late += int(cycle.late)
            missed += cycle.missed
        confirm_safe("at the end of the check")
    finally:
        driver.close()
    v = np.array(readings)
    sensors = []
    for i, name in enumerate(driver.inputs):
        s = rig.sensors[name]
        lo, hi = sorted((s.volts_low_v, s.volts_high_v))
        col = v[:, i]
        inside = bool(np.all(np.isfinite(col)) and np.all(col >= lo - RANGE_MARGIN_V) and np.all(col <= hi + RANGE_MARGIN_V))
        sensors.append(SensorCheck(name, s.channel, s.quantity, float(np.mean(col)), float(np.min(col)),
                                   float(np.max(col)), float(s.to_si(np.mean(col))), (lo, hi), inside))
    valves = [{"name": vb.name, "channel": vb.channel or f"{vb.charge_line},{vb.exhaust_line}",
               "safe": (f"{vb.safe_voltage_v:g} V" if vb.safe_state is None else vb.safe_state.name.lower())}
              for vb in rig.valves if vb.name in driver.outputs]
    watchdog = str(getattr(driver, "watchdog", "none (the driver does not say)"))
    notes = []
    if getattr(driver, "name", "") == "sim" and not getattr(driver, "modelled", True):
        notes.append(f"the simulated rig has no plant for {rig.name} yet: it stands still (positions 0, chambers "
                     "at atmosphere); a run on it is refused")
    io_arr = np.array(io) if io else np.zeros(1)
    return PreflightResult(rig.name, driver.name, rig.control_rate_hz, sensors, valves, watchdog,
                           not watchdog.startswith("none"), float(np.percentile(io_arr, 50)),
                           float(np.percentile(io_arr, 99)), float(np.median(periods)) if periods else float("nan"),
                           late, missed, len(io), notes)

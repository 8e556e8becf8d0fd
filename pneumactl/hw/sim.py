"""The embedded simulated rig: the simulation engine's plant running against the wall
clock behind the driver contract.

It speaks volts exactly as a DAQ does: `read` returns ADC volts of every sensor of
the recipe (through its scaling, with noise and quantisation), `write` takes valve
volts and saturates them.  Between calls the plant is integrated over the wall time
that really passed, with the last command held, so a late loop sees the physics
move on as on hardware.  Faults can be injected for testing the interlocks.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..plant.cylinder import P_A, P_B, X
from ..sim.engine import make_plant, plant_valve, spool_lag
from ..sim.sensors import scaling_table, true_to_volts
from .base import Cycle, describe_rig_channels
from .pacing import SleepSpinPacer

SUBSTEP_S = 200e-6  # the converged RK4 step of the simulation engine (5 kHz)


@dataclass
class SimFault:
    """An injected fault: from ``at_s`` on (since start)."""

    kind: str  # "nan", "out_of_range", "stuck", "offset" (sensor volts), "push" (force on the rod), "stall" (loop)
    at_s: float
    sensor: str = ""
    value: float = 0.0  # offset [V], push force [N], stall duration [s]
    _done: bool = field(default=False, repr=False)


def models_rig(rig) -> bool:
    """Whether the simulated rig has a plant for this rig (today: one cylinder, one 4-way proportional valve)."""
    return len(rig.valves) == 1 and rig.valves[0].connection == "4-way" and rig.valves[0].safe_state is None


class SimDriver:
    name = "sim"
    watchdog = "none needed (simulated rig: the driver itself puts the outputs safe)"

    def __init__(self, rig, x0_m: float = 0.0, seed: int = 0, noise: bool = True, faults: list[SimFault] | None = None,
                 clock=time.perf_counter, pacer: SleepSpinPacer | None = None, at_rest: bool = False):
        """``at_rest``: a rig without a plant model yet is served standing still (positions 0,
        chambers at atmosphere, no contact force), enough for `rigs check`, never for a run."""
        self.rig = rig
        self.inputs = tuple(rig.sensors)
        self.outputs = tuple(vb.name for vb in rig.valves)
        self.modelled = models_rig(rig)
        if not self.modelled and not at_rest:
            from ..errors import UsageError

            raise UsageError(f"rig {rig.name}: the sim driver models one 4-way valve on one cylinder")
        if not self.modelled:
            self._init_at_rest(seed, noise, clock, pacer)
            return
        self.x0_m, self.seed, self.noise = x0_m, seed, noise
        self.faults = list(faults or [])
        self.clock = clock
        self.pacer = pacer or SleepSpinPacer(clock=clock)
        self.valve = rig.valves[0]
        self.table = scaling_table(rig, self.inputs)
        truth = {"x": X, "p_a": P_A, "p_b": P_B}
        self.sources = [truth.get(rig.sensors[n].measures, -1) for n in self.inputs]
        self.command_v = self.valve.safe_voltage_v
        # the plant's own valve (a measured characteristic where the recipe gives one) and spool lag
        self._lut_u, self._lut_a, self._spool_tau = plant_valve(rig)
        self._u_spool = self.command_v
        self._area = self._area_for(self.command_v)
        self.writes = 0  # commands written (safe ones included)
        self.last_written: list[tuple[float, float, int]] = []  # (t_s, volts, reads so far), newest last
        self.reads = 0  # read() calls: one per control cycle
        self.first_fault_read: int | None = None  # the read that first carried an injected sensor fault
        self.opened = self.started = False
        self._stuck: dict[int, float] = {}

    def _init_at_rest(self, seed, noise, clock, pacer) -> None:
        self.seed, self.noise, self.faults, self.clock = seed, noise, [], clock
        self.pacer = pacer or SleepSpinPacer(clock=clock)
        self.table = scaling_table(self.rig, self.inputs)
        p_atm = self.rig.air.p_atm_pa
        rest = {"p_a": p_atm, "p_b": p_atm}  # the safe states vent or seal at atmosphere
        self._rest_values = np.array([rest.get(self.rig.sensors[n].measures, 0.0) for n in self.inputs])
        self.writes, self.reads, self.last_written = 0, 0, []
        self.opened = self.started = False

    def _area_for(self, volts: float) -> float:
        u = min(max(volts, self._lut_u[0]), self._lut_u[-1])  # the valve's input saturates
        return float(np.interp(u, self._lut_u, self._lut_a))

    def describe(self):
        return describe_rig_channels(self.rig, self.inputs, self.outputs)

    def open(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        self._normals = np.zeros((0, len(self.inputs)))
        self._noise_i = 0
        self._true = np.zeros(len(self.inputs))
        self._volts = np.zeros(len(self.inputs))
        if not self.modelled:
            self.plant = None
            self.opened = True
            return
        self.plant = make_plant(self.rig, self.x0_m, 1)
        # compile/load the kernels now, not in the first control cycle
        saved = self.plant.s.copy()
        self.plant.advance_for(0.0, 0.0, SUBSTEP_S, 1)
        self.plant.s[:] = saved
        true_to_volts(self._true, self.table, np.zeros(len(self.inputs)), self._volts)
        self.opened = True

    def start(self, period_s: float) -> None:
        self.period = period_s
        self.pacer.start(period_s)
        self.t_start = self.pacer.t0
        self.t_plant = self.t_start
        self.started = True

    def now_s(self) -> float:
        return self.clock() - self.t_start

    def wait(self) -> Cycle:
        cycle = self.pacer.wait()
        for f in self.faults:
            if f.kind == "stall" and not f._done and cycle.t_s >= f.at_s:
                f._done = True
                time.sleep(f.value)  # the process was descheduled: cycles are lost
        return cycle

    def _advance(self) -> None:
        if self.plant is None:
            return
        now = self.clock()
        elapsed = now - self.t_plant
        if elapsed <= 0.0:
            return
        u_mean, self._u_spool = spool_lag(self.command_v, self._u_spool, elapsed, self._spool_tau)
        self._area = self._area_for(u_mean)
        self.plant.advance_for(self._area, -self._area, elapsed, max(1, int(round(elapsed / SUBSTEP_S))))
        self.t_plant = now

    def read(self) -> np.ndarray:
        self._advance()
        self.reads += 1
        t = self.now_s()
        for f in self.faults:
            if f.kind == "push" and t >= f.at_s:
                self.plant.set_external_force(f.value)
        if self.plant is None:
            self._true[:] = self._rest_values
        else:
            s = self.plant.s
            for i, src in enumerate(self.sources):
                self._true[i] = s[src] if src >= 0 else 0.0
        if self._noise_i >= len(self._normals):  # noise drawn a thousand cycles at a time
            self._normals = self.rng.standard_normal((1000, len(self.inputs))) * (1.0 if self.noise else 0.0)
            self._noise_i = 0
        true_to_volts(self._true, self.table, self._normals[self._noise_i], self._volts)
        self._noise_i += 1
        volts = self._volts.copy()
        if not self.faults:
            return volts
        for f in self.faults:
            if t < f.at_s or f.kind in ("push", "stall"):
                continue
            i = self.inputs.index(f.sensor)
            if self.first_fault_read is None:
                self.first_fault_read = self.reads
            if f.kind == "nan":
                volts[i] = np.nan
            elif f.kind == "out_of_range":
                volts[i] = self.table[i, 4] + 1.0  # beyond the ADC's range: a broken wire on a driven input
            elif f.kind == "stuck":
                volts[i] = self._stuck.setdefault(i, volts[i])
            elif f.kind == "offset":
                volts[i] += f.value
        return volts

    def write(self, commands) -> None:
        if self.plant is None:  # at rest: the commands are taken, nothing moves
            self._record(float(commands[0]))
            return
        self._advance()  # the old command acted until now
        u = float(commands[0])
        self.command_v = min(max(u, self._lut_u[0]), self._lut_u[-1])  # acts from now (the spool follows)
        self._record(self.command_v)

    def safe(self) -> None:
        if not self.opened:
            return
        if self.plant is None:
            vb = self.rig.valves[0]
            self._record(vb.safe_voltage_v if vb.safe_state is None else float(int(vb.safe_state)))
            return
        if self.started:
            self._advance()
        self.command_v = self.valve.safe_voltage_v  # ch. II A1: 5 V closes the valve
        self._area = self._area_for(self.command_v)
        self._record(self.command_v)

    def _record(self, volts: float) -> None:
        self.writes += 1
        self.last_written.append((self.now_s() if self.started else 0.0, volts, self.reads))
        del self.last_written[:-16]

    def close(self) -> None:
        self.safe()
        self.opened = False

    # for tests and the display: the plant's true position
    @property
    def true_x_m(self) -> float:
        return float(self.plant.s[X])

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

from ..physics.valves import SolenoidState
from ..plant.base import build_plant
from ..plant.valve_set import ValveSet
from ..rig.scaling import scaling_table, true_to_volts
from .base import Cycle, SafeOutcome, describe_rig_channels, safe_label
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


class SimDriver:
    name = "sim"
    watchdog = "none needed (simulated rig: the driver itself puts the outputs safe)"

    def __init__(self, rig, x0_m: float = 0.0, seed: int = 0, noise: bool = True, faults: list[SimFault] | None = None,
                 clock=time.perf_counter, pacer: SleepSpinPacer | None = None, at_rest: bool = False,
                 plant_options: dict | None = None):
        """The rig's own plant model (`[rig] plant`) with its valves; ``plant_options`` as a
        scenario gives them (start, wall, hand). ``at_rest``: kept for `rigs check`, which only
        reads the sensors (every rig has a plant now)."""
        self.rig = rig
        self.inputs = tuple(rig.sensors)
        self.outputs = tuple(vb.name for vb in rig.valves)
        self.x0_m, self.seed, self.noise = x0_m, seed, noise
        self.options = {"x0_m": x0_m, **(plant_options or {})}
        self.faults = list(faults or [])
        self.clock = clock
        self.pacer = pacer or SleepSpinPacer(clock=clock)
        self.table = scaling_table(rig, self.inputs)
        self.plant = build_plant(rig, 1, self.options)
        self.valves = ValveSet(rig, self.plant.chambers)
        self.sources = [self.plant.sensor_source(rig.sensors[n].measures) for n in self.inputs]
        self.command = self.valves.safe.copy()
        self.writes = 0  # commands written (safe ones included)
        self.last_written: list[tuple[float, float, int]] = []  # (t_s, first output, reads so far), newest last
        self.reads = 0  # read() calls: one per control cycle
        self.first_fault_read: int | None = None  # the read that first carried an injected sensor fault
        self.opened = self.started = False
        self._stuck: dict[int, float] = {}
        self._safe_labels = [safe_label(vb) for vb in rig.valves]  # formatted once: the trip path is timed

    def describe(self):
        return describe_rig_channels(self.rig, self.inputs, self.outputs)

    def open(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        self._normals = np.zeros((0, len(self.inputs)))
        self._noise_i = 0
        self._true = np.zeros(len(self.inputs))
        self._volts = np.zeros(len(self.inputs))
        self.plant = build_plant(self.rig, 1, self.options)
        # the rig at the scenario's start, its valves closed (as an offline run starts); safe()
        # puts each in its recipe's safe state
        self.valves.reset(closed=True)
        self.valves.prepare(self.plant.chamber_in)
        self.command = self.valves.state[:, 0].copy()
        # compile/load the kernels now, not in the first control cycle
        saved = self.plant.s.copy()
        self.valves.actuate(self.command, SUBSTEP_S, self.plant.chamber_in)
        self.plant.advance(0.0, SUBSTEP_S, 1)
        self.plant.s[:] = saved
        self.valves.reset(closed=True)
        self.plant.truth(0.0)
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
        now = self.clock()
        elapsed = now - self.t_plant
        if elapsed <= 0.0:
            return
        self.valves.actuate(self.command, elapsed, self.plant.chamber_in)  # spools and coils follow the command
        self.plant.advance(self.t_plant - self.t_start, elapsed, max(1, int(round(elapsed / SUBSTEP_S))))
        self.t_plant = now

    def read(self) -> np.ndarray:
        self._advance()
        self.reads += 1
        t = self.now_s()
        for f in self.faults:
            if f.kind == "push" and t >= f.at_s:
                self.plant.set_external_force(f.value)
        row = self.plant.truth(t)
        for i, src in enumerate(self.sources):
            self._true[i] = row[src] if src >= 0 else 0.0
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
        """One command per valve: volts (saturated as the valve does), or a solenoid state."""
        if self.started:
            self._advance()  # the old command acted until now
        self.command = self.valves.saturate([float(int(c)) if isinstance(c, SolenoidState) else c
                                             for c in commands])  # acts from now (the spool follows)
        self._record(self.command)

    def safe(self) -> SafeOutcome:
        if not self.opened:
            return SafeOutcome()
        if self.started:
            self._advance()
        self.command = self.valves.safe.copy()  # each valve's safe state: closed volts, sealed or exhaust
        self._record(self.command)
        return SafeOutcome(confirmed=list(self._safe_labels))

    def _record(self, command) -> None:
        self.writes += 1
        self.last_written.append((self.now_s() if self.started else 0.0, float(command[0]), self.reads))
        del self.last_written[:-16]

    def close(self) -> list[str]:
        self.safe()
        self.opened = False
        return []

    # for tests and the display: the plant's true position
    @property
    def true_x_m(self) -> float:
        return float(self.plant.truth(0.0)[self.plant.truth_index("x_m")])

"""LabJack T-series through `labjack-ljm` (extra: pneumactl[labjack]), paced by LJM's
interval timer (`startInterval` / `waitForNextInterval`, which reports skipped
intervals).  Channels are LJM register names: "AIN0", "DAC0", "FIO0"."""

from __future__ import annotations

import numpy as np

from ..physics.valves import SolenoidState
from .base import Cycle, HardwareUnavailable, describe_rig_channels, vendor_import

INTERVAL_HANDLE = 1


class LabjackDriver:
    name = "labjack"

    def __init__(self, rig, sensors: tuple[str, ...], valves: tuple[str, ...]):
        self.rig, self.inputs, self.outputs = rig, tuple(sensors), tuple(valves)
        self.bindings = [vb for vb in rig.valves if vb.name in self.outputs]
        self.handle = None
        self.in_names = [rig.sensors[n].channel for n in self.inputs]
        self.k = 0
        self.period = 0.0

    def describe(self):
        return describe_rig_channels(self.rig, self.inputs, self.outputs)

    def open(self) -> None:
        lj = vendor_import("labjack", "labjack")
        self.ljm = ljm = lj.ljm
        try:
            self.handle = ljm.openS("ANY", "ANY", "ANY")
        except Exception as exc:  # LJMError: no library, no device
            raise HardwareUnavailable(f"LabJack LJM: cannot open a device: {exc}") from None
        self.safe()

    def _out(self, commands) -> tuple[list[str], list[float]]:
        names, values = [], []
        for vb, c in zip(self.bindings, commands):
            if vb.safe_state is None:
                names.append(vb.channel)
                values.append(float(vb.valve.saturate(c)))
            else:
                st = SolenoidState(int(c))
                names += [vb.charge_line, vb.exhaust_line]
                values += [float(st == SolenoidState.CHARGE), float(st == SolenoidState.EXHAUST)]
        return names, values

    def start(self, period_s: float) -> None:
        self.period = period_s
        self.ljm.startInterval(INTERVAL_HANDLE, int(round(period_s * 1e6)))
        self.k = 0

    def wait(self) -> Cycle:
        skipped = int(self.ljm.waitForNextInterval(INTERVAL_HANDLE))
        self.k += 1 + skipped
        return Cycle((self.k - 1) * self.period, skipped > 0, skipped)

    def read(self) -> np.ndarray:
        return np.asarray(self.ljm.eReadNames(self.handle, len(self.in_names), self.in_names), dtype=float)

    def write(self, commands) -> None:
        names, values = self._out(commands)
        if names:
            self.ljm.eWriteNames(self.handle, len(names), names, values)

    def safe(self) -> None:
        if self.handle is None:
            return
        safe = [vb.safe_voltage_v if vb.safe_state is None else int(vb.safe_state) for vb in self.bindings]
        names, values = self._out(safe)
        if names:
            self.ljm.eWriteNames(self.handle, len(names), names, values)

    def close(self) -> None:
        if self.handle is None:
            return
        try:
            self.safe()
            if self.period:
                self.ljm.cleanInterval(INTERVAL_HANDLE)
        finally:
            self.ljm.close(self.handle)
            self.handle = None

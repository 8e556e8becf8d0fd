"""LabJack T-series through `labjack-ljm` (extra: pneumactl[labjack]).

The package's top-level `labjack` is an empty namespace: the API is `labjack.ljm`, which
loads the native LJM library when imported and, if it cannot, prints the reason and
leaves every call to fail later — so the load is checked here, once, and a missing
library is exit 69.  The loop is paced by LJM's interval timer (`startInterval` /
`waitForNextInterval`, which returns the number of intervals skipped).  Channels are
LJM register names ("AIN0", "DAC0", "FIO0"), checked before the device is opened.
"""

from __future__ import annotations

import contextlib
import io

import numpy as np

from ..physics.valves import SolenoidState
from ..rig.channels import check_rig_channels_for
from .base import Cycle, DriverFault, HardwareUnavailable, describe_rig_channels, vendor_import

INTERVAL_HANDLE = 1  # pneumactl's one LJM interval timer


def load_ljm():
    """`labjack.ljm` with its native library loaded, or HardwareUnavailable."""
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):  # ljm prints its load failure instead of raising it
        ljm = vendor_import("labjack.ljm", "labjack")
    if getattr(ljm.ljm, "_staticLib", None) is None:
        why = printed.getvalue().strip().split(": ", 1)[-1] or "the LJM library is not loaded"
        raise HardwareUnavailable(f"LabJack LJM: {why} (install LJM from labjack.com/ljm)")
    return ljm


class LabjackDriver:
    name = "labjack"
    watchdog = ("none: pneumactl does not program the T-series watchdog registers - a stopped loop "
                "leaves the outputs as last written")

    def __init__(self, rig, sensors: tuple[str, ...], valves: tuple[str, ...]):
        self.rig, self.inputs, self.outputs = rig, tuple(sensors), tuple(valves)
        self.bindings = [vb for vb in rig.valves if vb.name in self.outputs]
        self.handle = None
        self.interval_started = False
        self.in_names = [rig.sensors[n].channel for n in self.inputs]
        self.k = 0
        self.period = 0.0

    def describe(self):
        return describe_rig_channels(self.rig, self.inputs, self.outputs)

    def open(self) -> None:
        self.ljm = ljm = load_ljm()
        check_rig_channels_for("labjack", self.rig, self.inputs, self.outputs)
        try:
            self.handle = ljm.openS("ANY", "ANY", "ANY")
        except ljm.LJMError as exc:  # no device found, device busy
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
        self.interval_started = True
        self.k = 0

    def wait(self) -> Cycle:
        if self.k == 0:  # the first cycle starts at once, as the pacer's does
            self.k = 1
            return Cycle(0.0, False, 0)
        try:
            skipped = int(self.ljm.waitForNextInterval(INTERVAL_HANDLE))
        except self.ljm.LJMError as exc:
            raise DriverFault(f"LabJack LJM: {exc}") from None
        self.k += 1 + skipped
        return Cycle((self.k - 1) * self.period, skipped > 0, skipped)

    def read(self) -> np.ndarray:
        try:
            return np.asarray(self.ljm.eReadNames(self.handle, len(self.in_names), self.in_names), dtype=float)
        except self.ljm.LJMError as exc:
            raise DriverFault(f"LabJack LJM: {exc}") from None

    def write(self, commands) -> None:
        names, values = self._out(commands)
        if names:
            try:
                self.ljm.eWriteNames(self.handle, len(names), names, values)
            except self.ljm.LJMError as exc:
                raise DriverFault(f"LabJack LJM: {exc}") from None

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
        finally:
            try:
                if self.interval_started:
                    self.ljm.cleanInterval(INTERVAL_HANDLE)
                    self.interval_started = False
            finally:
                self.ljm.close(self.handle)
                self.handle = None

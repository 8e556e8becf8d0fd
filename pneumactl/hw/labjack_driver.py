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
from .base import (
    Cycle,
    DeviceLost,
    DriverFault,
    HardwareUnavailable,
    SafeOutcome,
    describe_rig_channels,
    one_line,
    safe_label,
    vendor_import,
)

INTERVAL_HANDLE = 1  # pneumactl's one LJM interval timer
# LJM error codes that say the device is gone (labjack.ljm.errorcodes): DEVICE_NOT_OPEN, DEVICE_DISCONNECTED,
# DEVICE_NOT_FOUND, RECONNECT_FAILED, CONNECTION_HAS_YIELDED_RECONNECT_FAILED, NO_RESPONSE_BYTES_RECEIVED
DEVICE_LOST = {1224, 1226, 1227, 1239, 1240, 1263}


def _why(exc) -> str:
    code = getattr(exc, "errorCode", None)
    return f"{code} {one_line(exc)}" if code is not None else one_line(exc)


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
        self.ljm = None
        self.interval_started = False
        self.in_names = [rig.sensors[n].channel for n in self.inputs]
        self.k = 0
        self.period = 0.0

    def describe(self):
        return describe_rig_channels(self.rig, self.inputs, self.outputs)

    def open(self) -> None:
        check_rig_channels_for("labjack", self.rig, self.inputs, self.outputs)  # a wiring error first (exit 2)
        self.ljm = ljm = load_ljm()
        try:
            self.handle = ljm.openS("ANY", "ANY", "ANY")
        except ljm.LJMError as exc:  # no device found, device busy
            raise HardwareUnavailable(f"LabJack LJM: cannot open a device: {exc}") from None
        first = self.safe()
        if not first.ok:
            self.close()
            raise HardwareUnavailable("LabJack LJM: the device refused the outputs' safe values: "
                                      + "; ".join(first.refused))

    def _out(self, commands) -> tuple[list[str], list[float]]:
        names, values = [], []
        for vb, c in zip(self.bindings, commands):
            n, v = self._one(vb, c)
            names += n
            values += v
        return names, values

    def start(self, period_s: float) -> None:
        self.period = period_s
        try:
            self.ljm.startInterval(INTERVAL_HANDLE, int(round(period_s * 1e6)))
        except self.ljm.LJMError as exc:
            raise self._fault("cannot start the interval timer", exc) from None
        self.interval_started = True
        self.k = 0

    def wait(self) -> Cycle:
        if self.k == 0:  # the first cycle starts at once, as the pacer's does
            self.k = 1
            return Cycle(0.0, False, 0)
        try:
            skipped = int(self.ljm.waitForNextInterval(INTERVAL_HANDLE))
        except self.ljm.LJMError as exc:
            raise self._fault("interval wait failed", exc) from None
        self.k += 1 + skipped
        return Cycle((self.k - 1) * self.period, skipped > 0, skipped)

    def read(self) -> np.ndarray:
        try:
            return np.asarray(self.ljm.eReadNames(self.handle, len(self.in_names), self.in_names), dtype=float)
        except self.ljm.LJMError as exc:
            raise self._fault("read failed", exc) from None

    def _fault(self, what: str, exc) -> DriverFault:
        cls = DeviceLost if getattr(exc, "errorCode", None) in DEVICE_LOST else DriverFault
        return cls(f"LabJack LJM: {what}: {_why(exc)}")

    def write(self, commands) -> None:
        names, values = self._out(commands)
        if names:
            try:
                self.ljm.eWriteNames(self.handle, len(names), names, values)
            except self.ljm.LJMError as exc:
                raise self._fault("write refused", exc) from None

    def safe(self) -> SafeOutcome:
        """All outputs in one eWriteNames; if the device refuses it, each output's registers on
        their own (eWriteName), so one refused register does not keep the others from safe."""
        if self.handle is None or not self.bindings:
            return SafeOutcome()
        safe = [vb.safe_voltage_v if vb.safe_state is None else int(vb.safe_state) for vb in self.bindings]
        names, values = self._out(safe)
        try:
            self.ljm.eWriteNames(self.handle, len(names), names, values)
            return SafeOutcome(confirmed=[safe_label(vb) for vb in self.bindings])
        except Exception:  # every vendor call can raise: try each output alone
            pass
        out = SafeOutcome()
        for vb, value in zip(self.bindings, safe):
            try:
                for name, v in zip(*self._one(vb, value)):
                    self.ljm.eWriteName(self.handle, name, v)
                out.confirmed.append(safe_label(vb))
            except Exception as exc:
                out.refused.append(f"{vb.name}: write refused by the LabJack ({_why(exc)})")
                out.device_lost |= getattr(exc, "errorCode", None) in DEVICE_LOST
        if out.refused:
            out.guard = "no output watchdog is programmed: the refused outputs stay as last written"
        return out

    def _one(self, vb, command) -> tuple[list[str], list[float]]:
        """The registers and values of one output's command."""
        if vb.safe_state is None:
            return [vb.channel], [float(vb.valve.saturate(command))]
        st = SolenoidState(int(command))
        return [vb.charge_line, vb.exhaust_line], [float(st == SolenoidState.CHARGE), float(st == SolenoidState.EXHAUST)]

    def close(self) -> list[str]:
        if self.handle is None:
            return []
        self.safe()
        notes = []
        for what, call in (("cleanInterval", lambda: self.ljm.cleanInterval(INTERVAL_HANDLE) if self.interval_started
                            else None), ("close", lambda: self.ljm.close(self.handle))):
            try:
                call()
            except Exception as exc:  # releasing is best effort once the outputs were written safe
                notes.append(f"LabJack LJM {what} failed ({_why(exc)})")
        self.interval_started = False
        self.handle = None
        return notes

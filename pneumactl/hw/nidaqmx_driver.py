"""NI-DAQmx through the official `nidaqmx` package (extra: pneumactl[ni]).

Analog inputs run hardware-timed single-point at the control rate: `wait` blocks on
the board's sample clock (`wait_for_next_sample_clock`, which reports a missed
clock), so the loop is paced by the hardware, not by the PC.  Analog outputs are
written once per cycle; a `WatchdogTask` drives every AO channel to its safe
voltage if the loop stops feeding it.  Digital lines drive solenoid valves
(charge, exhaust).
"""

from __future__ import annotations

import time

import numpy as np

from ..physics.valves import SolenoidState
from .base import Cycle, DriverFault, HardwareUnavailable, describe_rig_channels, vendor_import

WATCHDOG_TIMEOUT_S = 0.05  # the AO channels go safe 50 ms after the loop stops
# DAQmx errors that mean "this cycle missed its sample clock" (counted as late, not fatal)
MISSED_CLOCK_ERRORS = {-209800, -209801, -209802}


def _device(channel: str) -> str:
    return channel.split("/")[0]


class NidaqmxDriver:
    name = "nidaqmx"

    def __init__(self, rig, sensors: tuple[str, ...], valves: tuple[str, ...]):
        self.rig, self.inputs, self.outputs = rig, tuple(sensors), tuple(valves)
        self.bindings = [vb for vb in rig.valves if vb.name in self.outputs]
        self.ai = self.ao = self.do = self.watchdog = None
        self.t0 = 0.0
        self.k = 0
        self.period = 0.0

    def describe(self):
        return describe_rig_channels(self.rig, self.inputs, self.outputs)

    def open(self) -> None:
        self.nidaqmx = nidaqmx = vendor_import("nidaqmx", "ni")
        constants = vendor_import("nidaqmx.constants", "ni")
        try:
            if self.inputs:
                self.ai = nidaqmx.Task("pneumactl-ai")
                for name in self.inputs:
                    s = self.rig.sensors[name]
                    self.ai.ai_channels.add_ai_voltage_chan(s.channel, min_val=s.adc_low_v, max_val=s.adc_high_v)
            analog = [vb for vb in self.bindings if vb.safe_state is None]
            digital = [vb for vb in self.bindings if vb.safe_state is not None]
            if analog:
                self.ao = nidaqmx.Task("pneumactl-ao")
                for vb in analog:
                    self.ao.ao_channels.add_ao_voltage_chan(vb.channel, min_val=vb.valve.min_voltage_v,
                                                            max_val=vb.valve.max_voltage_v)
                self.ao.write([vb.safe_voltage_v for vb in analog])  # safe before the clock starts
                watchdog_mod = vendor_import("nidaqmx.system.watchdog", "ni")
                self.watchdog = watchdog_mod.WatchdogTask(_device(analog[0].channel), timeout=WATCHDOG_TIMEOUT_S)
                self.watchdog.cfg_watchdog_ao_expir_states([
                    watchdog_mod.AOExpirationState(physical_channel=vb.channel, expiration_state=vb.safe_voltage_v,
                                                   output_type=constants.WatchdogAOExpirState.VOLTAGE)
                    for vb in analog])
            if digital:
                self.do = nidaqmx.Task("pneumactl-do")
                for vb in digital:
                    self.do.do_channels.add_do_chan(f"{vb.charge_line},{vb.exhaust_line}")
                self.do.write(self._lines([vb.safe_state for vb in digital]))
            self.analog, self.digital = analog, digital
            self.constants = constants
        except HardwareUnavailable:
            raise
        except Exception as exc:  # DaqNotFoundError, DaqError: no driver, no device
            self.close()
            raise HardwareUnavailable(f"NI-DAQmx: cannot configure the device: {exc}") from None

    @staticmethod
    def _lines(states) -> list[bool]:
        out = []
        for st in states:
            out += [st == SolenoidState.CHARGE, st == SolenoidState.EXHAUST]
        return out

    def start(self, period_s: float) -> None:
        self.period = period_s
        if self.ai is not None:
            self.ai.timing.cfg_samp_clk_timing(1.0 / period_s,
                                               sample_mode=self.constants.AcquisitionType.HW_TIMED_SINGLE_POINT)
            self.ai.start()
        if self.watchdog is not None:
            self.watchdog.start()
        self.t0 = time.perf_counter()
        self.k = 0
        self.acquired = None

    def wait(self) -> Cycle:
        late, missed = False, 0
        if self.ai is not None:
            try:
                late = bool(self.ai.wait_for_next_sample_clock(timeout=10 * self.period + 1.0))
            except self.nidaqmx.errors.DaqError as exc:
                if exc.error_code not in MISSED_CLOCK_ERRORS:
                    raise DriverFault(f"NI-DAQmx: {exc}") from None
                late = True
            # the board's own count says how many sample clocks really passed
            acquired = int(self.ai.in_stream.total_samp_per_chan_acquired)
            missed = max(acquired - self.acquired - 1, 0) if self.acquired is not None else 0
            self.acquired = acquired
        self.k += missed
        t = self.k * self.period
        self.k += 1
        return Cycle(t, late or missed > 0, missed)

    def read(self) -> np.ndarray:
        try:
            values = self.ai.read()
        except self.nidaqmx.errors.DaqError as exc:
            if exc.error_code in MISSED_CLOCK_ERRORS:
                return np.full(len(self.inputs), np.nan)  # a dropout the interlocks will see
            raise DriverFault(f"NI-DAQmx: {exc}") from None
        return np.atleast_1d(np.asarray(values, dtype=float))

    def write(self, commands) -> None:
        analog_values, digital_states = [], []
        for vb, c in zip(self.bindings, commands):
            if vb.safe_state is None:
                analog_values.append(float(vb.valve.saturate(c)))
            else:
                digital_states.append(SolenoidState(int(c)))
        if self.ao is not None:
            self.ao.write(analog_values)
        if self.do is not None:
            self.do.write(self._lines(digital_states))
        if self.watchdog is not None:
            self.watchdog.reset_timer()  # the loop is alive

    def safe(self) -> None:
        if self.ao is not None:
            self.ao.write([vb.safe_voltage_v for vb in self.analog])
        if self.do is not None:
            self.do.write(self._lines([vb.safe_state for vb in self.digital]))

    def close(self) -> None:
        try:
            if self.ao is not None or self.do is not None:
                self.safe()
        finally:
            for task in (self.watchdog, self.ai, self.ao, self.do):
                if task is not None:
                    try:
                        task.close()
                    except Exception:
                        pass
            self.ai = self.ao = self.do = self.watchdog = None

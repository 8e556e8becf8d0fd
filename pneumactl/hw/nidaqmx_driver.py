"""NI-DAQmx through the official `nidaqmx` package (extra: pneumactl[ni]).

Analog inputs run hardware-timed single-point (HWTSP) at the control rate.  In that
mode a read waits for the board's next sample clock and returns the sample taken at
it, so `wait` *is* the read: the loop is paced by the hardware, not by the PC.  The
package has no wrapper for DAQmxWaitForNextSampleClock, and needs none.  A late loop
is reported by the read itself — as an error (or, where the task converts late errors,
a warning) with one of the codes in `LATE_CODES`.  After a late error the read is
repeated once, which waits for the next clock and so resynchronises the loop; only
then is the board's acquired-sample count read, to say how many clocks were missed.

Reads and writes go through the stream readers and writers, one native call each
(`Task.read`/`Task.write` query a dozen task properties per call).  Proportional valves
are analog outputs; each solenoid coil is one digital line in its own channel
(`LineGrouping.CHAN_PER_LINE`), so a list of booleans is one value per line.  A
`WatchdogTask` per device drives every analog output and digital line to its safe value
if the loop stops resetting it; a device that refuses a watchdog is reported, not fatal.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..physics.valves import SolenoidState
from ..rig.channels import check_rig_channels_for
from .base import Cycle, DriverFault, HardwareUnavailable, describe_rig_channels, vendor_import

WATCHDOG_TIMEOUT_S = 0.05  # outputs go safe 50 ms after the loop stops resetting the watchdog
# DAQmx codes that mean "the read came after its sample clock" (NI-DAQmx error reference)
READ_LATE = 209800  # ReadNotCompleteBeforeSampClk
MISSED_CLOCK = 209802  # WaitForNextSampClkDetectedMissedSampClk
MISSED_3_CLOCKS = 209803  # WaitForNextSampClkDetected3OrMoreSampClks
READ_MISSED_3_CLOCKS = 201027  # WaitForNextSampleClockOrReadDetected3OrMoreMissedSampClks
LATE_CODES = {READ_LATE, MISSED_CLOCK, MISSED_3_CLOCKS, READ_MISSED_3_CLOCKS}


def _device(channel: str) -> str:
    return channel.split("/")[0]


class NidaqmxDriver:
    name = "nidaqmx"

    def __init__(self, rig, sensors: tuple[str, ...], valves: tuple[str, ...]):
        self.rig, self.inputs, self.outputs = rig, tuple(sensors), tuple(valves)
        self.bindings = [vb for vb in rig.valves if vb.name in self.outputs]
        self.analog = [vb for vb in self.bindings if vb.safe_state is None]
        self.digital = [vb for vb in self.bindings if vb.safe_state is not None]
        # every attribute close() and safe() touch exists before open() can fail half-way
        self.ai = self.ao = self.do = None
        self.watchdogs: list = []
        self.watchdog = "none (not opened)"
        self._reader = self._ao_writer = self._do_writer = None
        self._buf = np.zeros(len(self.inputs))
        self._ao_buf = np.array([vb.safe_voltage_v for vb in self.analog], dtype=float)
        self._do_buf = np.zeros(2 * len(self.digital), dtype=bool)
        self.k = 0
        self.period = 0.0
        self.acquired = 0
        self.late_reads = 0

    def describe(self):
        return describe_rig_channels(self.rig, self.inputs, self.outputs)

    def open(self) -> None:
        self.nidaqmx = nidaqmx = vendor_import("nidaqmx", "ni")
        check_rig_channels_for("nidaqmx", self.rig, self.inputs, self.outputs)
        from nidaqmx import constants, errors, stream_readers, stream_writers

        self.constants, self.errors = constants, errors
        try:
            if self.inputs:
                self.ai = nidaqmx.Task("pneumactl-ai")
                for name in self.inputs:
                    s = self.rig.sensors[name]
                    self.ai.ai_channels.add_ai_voltage_chan(s.channel, min_val=s.adc_low_v, max_val=s.adc_high_v)
                self._reader = stream_readers.AnalogMultiChannelReader(self.ai.in_stream)
            if self.analog:
                self.ao = nidaqmx.Task("pneumactl-ao")
                for vb in self.analog:
                    self.ao.ao_channels.add_ao_voltage_chan(vb.channel, min_val=vb.valve.min_voltage_v,
                                                            max_val=vb.valve.max_voltage_v)
                self._ao_writer = stream_writers.AnalogMultiChannelWriter(self.ao.out_stream, auto_start=True)
            if self.digital:
                self.do = nidaqmx.Task("pneumactl-do")
                for vb in self.digital:
                    for line in (vb.charge_line, vb.exhaust_line):
                        self.do.do_channels.add_do_chan(line, line_grouping=constants.LineGrouping.CHAN_PER_LINE)
                self._do_writer = stream_writers.DigitalMultiChannelWriter(self.do.out_stream, auto_start=True)
            self.safe()  # safe before any clock or watchdog starts
            self._open_watchdogs()
        except (errors.DaqNotFoundError, errors.DaqNotSupportedError) as exc:
            self.close()
            raise HardwareUnavailable(f"NI-DAQmx: {exc}") from None
        except errors.DaqError as exc:  # no such device or channel, device in use, ...
            self.close()
            raise HardwareUnavailable(f"NI-DAQmx: cannot configure the device: {_first_line(exc)}") from None

    def _open_watchdogs(self) -> None:
        from nidaqmx.system.watchdog import AOExpirationState, DOExpirationState, WatchdogTask

        c = self.constants
        devices = sorted({_device(vb.channel) for vb in self.analog}
                         | {_device(line) for vb in self.digital for line in (vb.charge_line, vb.exhaust_line)})
        refused = []
        for dev in devices:
            try:
                wd = WatchdogTask(dev, timeout=WATCHDOG_TIMEOUT_S)
            except self.errors.DaqError as exc:
                refused.append(f"{dev} refused a watchdog ({_first_line(exc)})")
                continue
            self.watchdogs.append(wd)
            ao = [AOExpirationState(physical_channel=vb.channel, expiration_state=vb.safe_voltage_v,
                                    output_type=c.WatchdogAOExpirState.VOLTAGE)
                  for vb in self.analog if _device(vb.channel) == dev]
            do = [DOExpirationState(physical_channel=line, expiration_state=c.Level.HIGH if high else c.Level.LOW)
                  for vb in self.digital for line, high in zip((vb.charge_line, vb.exhaust_line), _lines(vb.safe_state))
                  if _device(line) == dev]
            if ao:
                wd.cfg_watchdog_ao_expir_states(ao)
            if do:
                wd.cfg_watchdog_do_expir_states(do)
        if not devices:
            self.watchdog = "none (no outputs)"
        elif refused:
            self.watchdog = "none: " + "; ".join(refused) + " - a stopped loop leaves the outputs as last written"
        else:
            self.watchdog = f"hardware watchdog on {', '.join(devices)}: outputs safe {WATCHDOG_TIMEOUT_S * 1e3:g} ms after the loop stops"

    def start(self, period_s: float) -> None:
        self.period = period_s
        if self.ai is not None:
            self.ai.timing.cfg_samp_clk_timing(1.0 / period_s,
                                               sample_mode=self.constants.AcquisitionType.HW_TIMED_SINGLE_POINT)
            self.ai.start()
        for wd in self.watchdogs:
            wd.start()
        self.k = 0
        self.acquired = 0

    def wait(self) -> Cycle:
        """The HWTSP read: returns at the next sample clock with that clock's sample."""
        if self.ai is None:
            raise DriverFault("NI-DAQmx: a driver without analog inputs cannot pace the loop")
        late = False
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", self.errors.DaqWarning)
            if not self._read_on_clock():
                # the loop fell behind and DAQmx refused the sample: read again, which waits
                # for the next clock and resynchronises (that clock is counted as missed)
                late = True
                if not self._read_on_clock():
                    self._buf[:] = np.nan  # still late: no sample this cycle, the dropout interlock decides
        for w in caught:
            if isinstance(w.message, self.errors.DaqWarning) and abs(w.message.error_code) in LATE_CODES:
                late = True  # the task converted the late error into a warning: the sample is good
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        missed = 0
        if late:
            self.late_reads += 1
            # only now ask the board how many sample clocks have really passed
            acquired = int(self.ai.in_stream.total_samp_per_chan_acquired)
            missed = max(acquired - self.acquired - 1, 0)
            self.acquired = acquired
        else:
            self.acquired += 1
        self.k += missed
        t = self.k * self.period
        self.k += 1
        return Cycle(t, late or missed > 0, missed)

    def _read_on_clock(self) -> bool:
        """One HWTSP read into the buffer; False when DAQmx reports it late as an error."""
        try:
            self._reader.read_one_sample(self._buf, timeout=10 * self.period + 1.0)
        except self.errors.DaqError as exc:
            if abs(exc.error_code) not in LATE_CODES:
                raise DriverFault(f"NI-DAQmx: {_first_line(exc)}") from None
            return False
        self._reader.verify_array_shape = False  # checked against the task once; the buffer never changes
        return True

    def read(self) -> np.ndarray:
        return self._buf.copy()

    def write(self, commands) -> None:
        ia = idd = 0
        for vb, c in zip(self.bindings, commands):
            if vb.safe_state is None:
                self._ao_buf[ia] = float(vb.valve.saturate(c))
                ia += 1
            else:
                self._do_buf[2 * idd], self._do_buf[2 * idd + 1] = _lines(SolenoidState(int(c)))
                idd += 1
        try:
            if self._ao_writer is not None:
                self._ao_writer.write_one_sample(self._ao_buf)
            if self._do_writer is not None:
                self._do_writer.write_one_sample_one_line(self._do_buf)
            for wd in self.watchdogs:
                wd.reset_timer()  # the loop is alive
        except self.errors.DaqError as exc:
            raise DriverFault(f"NI-DAQmx: {_first_line(exc)}") from None

    def safe(self) -> None:
        if self._ao_writer is not None:
            self._ao_buf[:] = [vb.safe_voltage_v for vb in self.analog]
            self._ao_writer.write_one_sample(self._ao_buf)
        if self._do_writer is not None:
            for i, vb in enumerate(self.digital):
                self._do_buf[2 * i], self._do_buf[2 * i + 1] = _lines(vb.safe_state)
            self._do_writer.write_one_sample_one_line(self._do_buf)

    def close(self) -> None:
        try:
            self.safe()
        finally:
            for task in (*self.watchdogs, self.ai, self.ao, self.do):
                if task is not None:
                    try:
                        task.close()
                    except Exception:  # closing is best effort; the safe write above is what matters
                        pass
            self.ai = self.ao = self.do = None
            self._reader = self._ao_writer = self._do_writer = None
            self.watchdogs = []


def _lines(state) -> tuple[bool, bool]:
    """(charge coil, exhaust coil) of a 3-position solenoid state (ch. IV §6)."""
    st = SolenoidState(int(state))
    return st == SolenoidState.CHARGE, st == SolenoidState.EXHAUST


def _first_line(exc: Exception) -> str:
    """DAQmx messages run to a dozen lines (task name, status code); the first says what."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__

"""NI-DAQmx through the official `nidaqmx` package (extra: pneumactl[ni]).

Analog inputs run hardware-timed single-point (HWTSP) at the control rate.  In that
mode a read waits for the board's next sample clock and returns the sample taken at
it, so `wait` *is* the read: the loop is paced by the hardware, not by the PC.  The
package has no wrapper for DAQmxWaitForNextSampleClock, and needs none.  A late loop
is reported by the read itself — as an error (or, where the task converts late errors,
a warning) with one of the codes in `LATE_ERRORS` / `LATE_WARNINGS`.  After a late error the read is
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

import time
import warnings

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

WATCHDOG_TIMEOUT_S = 0.05  # outputs go safe 50 ms after the loop stops resetting the watchdog
# DAQmx status codes (nidaqmx.error_codes): errors are negative, warnings positive.
# "The read came after its sample clock": as an error, or as a warning where the task converts late errors
LATE_ERRORS = {-209800, -209802, -209803, -201027}  # ReadNotCompleteBeforeSampClk, WaitForNextSampClkDetected-
#   MissedSampClk, -3OrMoreSampClks, WaitForNextSampleClockOrReadDetected3OrMoreMissedSampClks
LATE_WARNINGS = {209800, 209802}  # ReadNotCompleteBeforeSampClk, WaitForNextSampClkDetectedMissedSampClk
# "The device is gone": DevCannotBeAccessed, DeviceRemoved, DeviceNotUsableUntilUSBReplug, PALDeviceNotFound,
# DeviceNameNotFound_Routing, DriverDeviceGUIDNotFound_Routing
DEVICE_LOST = {-201003, -200045, -201190, -50300, -88717, -88705}
# "Refused because the watchdog expired": the outputs are already at their expiration (safe) states
WATCHDOG_EXPIRED = {-200678, -201434, -200712, -200681}  # Write/Config/InputCfg/RouteFailedBecauseWatchdogExpired


def _code(exc: Exception) -> int | None:
    return getattr(exc, "error_code", None)


def _why(exc: Exception) -> str:
    code = _code(exc)
    return f"{code} {one_line(exc)}" if code is not None else one_line(exc)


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
        self._last_good = np.full(len(self.inputs), np.nan)  # before any good sample: nothing to hold
        self._ao_buf = np.array([vb.safe_voltage_v for vb in self.analog], dtype=float)
        self._do_buf = np.zeros(2 * len(self.digital), dtype=bool)
        self.k = 0
        self.period = 0.0
        self.acquired = 0
        self.late_reads = 0
        self.read_timeout_s = 1.0
        self._watchdogs_started = False
        self._rely_on_watchdog = False  # a safe write was refused while the watchdog was armed

    def describe(self):
        return describe_rig_channels(self.rig, self.inputs, self.outputs)

    def open(self) -> None:
        check_rig_channels_for("nidaqmx", self.rig, self.inputs, self.outputs)  # a wiring error first (exit 2)
        self.nidaqmx = nidaqmx = vendor_import("nidaqmx", "ni")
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
            first = self.safe()  # safe before any clock or watchdog starts
            if not first.ok:
                self.close()
                cls = DeviceLost if first.device_lost else HardwareUnavailable
                raise cls("NI-DAQmx: the device refused the outputs' safe values: " + "; ".join(first.refused))
            self._open_watchdogs()
        except (errors.DaqNotFoundError, errors.DaqNotSupportedError) as exc:
            self.close()
            raise HardwareUnavailable(f"NI-DAQmx: {exc}") from None
        except errors.DaqError as exc:  # no such device or channel, device in use, ...
            self.close()
            raise HardwareUnavailable(f"NI-DAQmx: cannot configure the device: {one_line(exc)}") from None

    def _open_watchdogs(self) -> None:
        """One WatchdogTask per output device, cleared of any earlier expiry (an expired watchdog
        locks the device's outputs until cleared). Anything the device refuses is reported, not
        fatal: the run goes on with the outputs it cannot guard named in the start event."""
        from nidaqmx.system.watchdog import AOExpirationState, DOExpirationState, WatchdogTask

        c, DaqError = self.constants, self.errors.DaqError
        devices = sorted({_device(vb.channel) for vb in self.analog}
                         | {_device(line) for vb in self.digital for line in (vb.charge_line, vb.exhaust_line)})
        guarded, refused = [], []
        for dev in devices:
            try:
                wd = WatchdogTask(dev, timeout=WATCHDOG_TIMEOUT_S)
            except DaqError as exc:
                refused.append(f"{dev} refused a watchdog ({one_line(exc)})")
                continue
            try:
                wd.clear_expiration()  # a previous run's expiry would lock the outputs
            except DaqError as exc:
                refused.append(f"{dev} could not clear an earlier watchdog expiry ({_why(exc)})")
            ao = [AOExpirationState(physical_channel=vb.channel, expiration_state=vb.safe_voltage_v,
                                    output_type=c.WatchdogAOExpirState.VOLTAGE)
                  for vb in self.analog if _device(vb.channel) == dev]
            do = [DOExpirationState(physical_channel=line, expiration_state=c.Level.HIGH if high else c.Level.LOW)
                  for vb in self.digital for line, high in zip((vb.charge_line, vb.exhaust_line), _lines(vb.safe_state))
                  if _device(line) == dev]
            kinds = []
            for what, states, configure in (("analog outputs", ao, wd.cfg_watchdog_ao_expir_states),
                                            ("digital lines", do, wd.cfg_watchdog_do_expir_states)):
                if not states:
                    continue
                try:
                    configure(states)
                    kinds.append(what)
                except DaqError as exc:  # e.g. -200665: states not equal for the lines of one port
                    refused.append(f"{dev} refused the expiration states of its {what} ({_why(exc)})")
            if not kinds:
                _close_task(wd)
                continue
            self.watchdogs.append(wd)
            whole = len(kinds) == (bool(ao) + bool(do))
            guarded.append(dev if whole else f"{dev} ({' and '.join(kinds)} only)")
        if not devices:
            self.watchdog = "none (no outputs)"
        elif not guarded:
            self.watchdog = "none: " + "; ".join(refused) + " - a stopped loop leaves the outputs as last written"
        elif refused:
            self.watchdog = (f"partial: hardware watchdog on {', '.join(guarded)}, {WATCHDOG_TIMEOUT_S * 1e3:g} ms; "
                             + "; ".join(refused) + " - those outputs stay as last written if the loop stops")
        else:
            self.watchdog = (f"hardware watchdog on {', '.join(guarded)}: outputs safe "
                             f"{WATCHDOG_TIMEOUT_S * 1e3:g} ms after the loop stops")

    def start(self, period_s: float) -> None:
        self.period = period_s
        # a read that waits longer than the watchdog would let it expire under a loop that is alive
        self.read_timeout_s = 10 * period_s + 1.0
        if self.watchdogs:
            self.read_timeout_s = min(self.read_timeout_s, 0.8 * WATCHDOG_TIMEOUT_S)
        DaqError = self.errors.DaqError
        if self.ai is not None:
            try:
                self.ai.timing.cfg_samp_clk_timing(1.0 / period_s,
                                                   sample_mode=self.constants.AcquisitionType.HW_TIMED_SINGLE_POINT)
            except DaqError as exc:
                raise HardwareUnavailable(f"NI-DAQmx: the device refuses hardware-timed single-point sampling at "
                                          f"{1.0 / period_s:g} Hz ({_why(exc)})") from None
            try:
                self.ai.start()
            except DaqError as exc:
                raise self._fault("cannot start the sample clock", exc) from None
        for wd in self.watchdogs:
            try:
                wd.start()
            except DaqError as exc:
                raise self._fault("cannot start the output watchdog", exc) from None
            self._watchdogs_started = True
        self.k = 0
        self.acquired = 0

    def _fault(self, what: str, exc: Exception) -> DriverFault:
        """A vendor error during the run as one line; exit 69 when it says the device is gone."""
        cls = DeviceLost if _code(exc) in DEVICE_LOST else DriverFault
        return cls(f"NI-DAQmx: {what}: {_why(exc)}")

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
                    # late again: this cycle has no new sample, so the last one is held; the cycle
                    # is late, and the late-cycle interlock (not the dropout one) judges the streak
                    self._buf[:] = self._last_good
        for w in caught:
            if isinstance(w.message, self.errors.DaqWarning) and w.message.error_code in LATE_WARNINGS:
                late = True  # the task converted the late error into a warning: the sample is good
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        missed = 0
        if late:
            self.late_reads += 1
            # only now ask the board how many sample clocks have really passed
            try:
                acquired = int(self.ai.in_stream.total_samp_per_chan_acquired)
            except self.errors.DaqError as exc:
                raise self._fault("cannot read the sample count", exc) from None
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
            self._reader.read_one_sample(self._buf, timeout=self.read_timeout_s)
        except self.errors.DaqError as exc:
            if exc.error_code not in LATE_ERRORS:
                raise self._fault("read failed", exc) from None
            return False
        self._reader.verify_array_shape = False  # checked against the task once; the buffer never changes
        self._last_good[:] = self._buf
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
            if exc.error_code in WATCHDOG_EXPIRED:
                raise DriverFault(f"NI-DAQmx: the output watchdog expired (the loop did not reset it for "
                                  f"{WATCHDOG_TIMEOUT_S * 1e3:g} ms): the outputs are at their safe states "
                                  f"({_why(exc)})") from None
            raise self._fault("write refused", exc) from None

    def safe(self) -> SafeOutcome:
        """Each task's outputs to their safe values, the analog and digital tasks independently;
        what a device refuses is reported with what still guards it (the armed watchdog)."""
        out = SafeOutcome()
        if self._ao_writer is not None:
            self._ao_buf[:] = [vb.safe_voltage_v for vb in self.analog]
            out = out.merge(self._safe_write(self._ao_writer.write_one_sample, self._ao_buf, self.analog,
                                             lambda vb: (vb.channel,)))
        if self._do_writer is not None:
            for i, vb in enumerate(self.digital):
                self._do_buf[2 * i], self._do_buf[2 * i + 1] = _lines(vb.safe_state)
            out = out.merge(self._safe_write(self._do_writer.write_one_sample_one_line, self._do_buf, self.digital,
                                             lambda vb: (vb.charge_line, vb.exhaust_line)))
        if out.refused:
            if self.watchdogs and self._watchdogs_started:
                self._rely_on_watchdog = True
                out.guard = (f"relying on the hardware watchdog, {WATCHDOG_TIMEOUT_S * 1e3:g} ms "
                             "(left armed and not reset)")
            else:
                out.guard = "no hardware watchdog guards them: they stay as last written"
        return out

    def _safe_write(self, write, buf, bindings, lines_of) -> SafeOutcome:
        try:
            write(buf)
        except Exception as exc:  # every vendor call can raise; the other task is still tried
            devices = ", ".join(sorted({_device(line) for vb in bindings for line in lines_of(vb)}))
            code = _code(exc)
            if code in WATCHDOG_EXPIRED:  # the device itself already put them at the expiration states
                return SafeOutcome(confirmed=[f"{safe_label(vb)} (by {devices}'s expired watchdog)" for vb in bindings])
            return SafeOutcome(refused=[f"{vb.name}: write refused by {devices} ({_why(exc)})" for vb in bindings],
                               device_lost=code in DEVICE_LOST)
        return SafeOutcome(confirmed=[safe_label(vb) for vb in bindings])

    def close(self) -> list[str]:
        """Outputs safe once more, then the tasks cleared. A watchdog is cleared only once the
        outputs are known safe: if the safe write was refused, it is left to expire first."""
        notes = []
        last = self.safe() if (self._ao_writer is not None or self._do_writer is not None) else SafeOutcome()
        if not last.ok and self._rely_on_watchdog and self.watchdogs:
            time.sleep(2 * WATCHDOG_TIMEOUT_S)  # not reset: it expires and drives the expiration states
            for wd in self.watchdogs:
                try:
                    expired = bool(wd.expired)
                except Exception as exc:
                    notes.append(f"watchdog {_task_name(wd)}: its state cannot be read ({_why(exc)})")
                    continue
                notes.append(f"watchdog {_task_name(wd)}: expired, outputs at their safe states" if expired else
                             f"watchdog {_task_name(wd)}: did not expire; the outputs may hold their last command")
        for task in (*self.watchdogs, self.ai, self.ao, self.do):
            if task is not None:
                _close_task(task)
        self.ai = self.ao = self.do = None
        self._reader = self._ao_writer = self._do_writer = None
        self.watchdogs = []
        self._watchdogs_started = self._rely_on_watchdog = False
        return notes


def _task_name(task) -> str:
    try:
        return str(task.name)
    except Exception:
        return "?"


def _close_task(task) -> None:
    try:
        task.close()
    except Exception:  # closing is best effort; the safe write before it is what matters
        # the device is gone, so nidaqmx's "not explicitly closed" warning when the task object is
        # collected says nothing the run's own line has not: silenced, once a close has failed
        from nidaqmx.errors import DaqResourceWarning

        warnings.filterwarnings("ignore", message='Task of name ".*" was not explicitly closed',
                                category=DaqResourceWarning)


def _lines(state) -> tuple[bool, bool]:
    """(charge coil, exhaust coil) of a 3-position solenoid state (ch. IV §6)."""
    st = SolenoidState(int(state))
    return st == SolenoidState.CHARGE, st == SolenoidState.EXHAUST

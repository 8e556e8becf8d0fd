"""Measurement Computing boards through `uldaq` (extra: pneumactl[mcc]), e.g. the
PCIM-DDA06/16 analog-output board of the ch. II rig.

uldaq offers no hardware-timed single-point mode, so a board that paces the loop
uses the sleep-then-spin pacer; as an output-only board beside another input board
it is written once per cycle.  Channels are "board<N>/ai<k>" / "board<N>/ao<k>", N
being the index in uldaq's device inventory; a solenoid's coils are digital lines
"board<N>/port<P>/line<k>" (P: the index in the board's `get_port_types()`), each set to
output (`d_config_bit` on a bit-configurable port, `d_config_port` otherwise) and written
with `d_bit_out`.  Each channel gets the narrowest range
the board itself reports (`get_ranges`) that covers the recipe's span; a board
without the subsystem a recipe asks for (`get_ai_device()` / `get_ao_device()` give
None), a channel it does not have or a span none of its ranges covers is exit 69
with the reason.  uldaq exposes no output watchdog: a loop that stops leaves the
analog outputs where they were (said in `rigs check` and in a run's start event).
"""

from __future__ import annotations

import re

import numpy as np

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
from .pacing import SleepSpinPacer

# ULError values that say the board is gone: DEV_NOT_FOUND, DEV_NOT_CONNECTED (connection lost), DEAD_DEV
# (no longer responding), BAD_DEV_HANDLE (released under us)
DEVICE_LOST = {6, 7, 8, 2}


def _ul_code(exc) -> int | None:
    code = getattr(exc, "error_code", None)
    try:
        return int(code) if code is not None else None
    except (TypeError, ValueError):
        return None


def _parse(channel: str) -> tuple[int, str, int]:
    board, ch = channel.split("/")[:2]
    return int(board.removeprefix("board")), ch[:2], int(ch[2:])


def _parse_line(channel: str) -> tuple[int, int, int]:
    """board<N>/port<P>/line<k> -> (N, P, k)."""
    board, port, line = channel.split("/")
    return int(board.removeprefix("board")), int(port.removeprefix("port")), int(line.removeprefix("line"))


def _coils(state) -> tuple[int, int]:
    """(charge coil, exhaust coil) of a 3-position solenoid state (ch. IV §6)."""
    from ..physics.valves import SolenoidState

    st = SolenoidState(int(state))
    return int(st == SolenoidState.CHARGE), int(st == SolenoidState.EXHAUST)


def range_span_v(rng) -> tuple[float, float]:
    """The volts a uldaq `Range` covers, from its name (BIP10VOLTS: -10..10, UNI2PT5VOLTS: 0..2.5)."""
    m = re.fullmatch(r"(BIP|UNI)(\d*)(?:PT(\d+))?VOLTS", rng.name)
    if m is None:
        return (np.nan, np.nan)
    v = float(f"{m.group(2) or 0}.{m.group(3) or 0}")
    return (-v, v) if m.group(1) == "BIP" else (0.0, v)


def narrowest_range(ranges, lo_v: float, hi_v: float):
    """The smallest of a board's ranges that holds lo..hi volts, or None."""
    fits = [r for r in ranges if range_span_v(r)[0] <= lo_v + 1e-9 and range_span_v(r)[1] >= hi_v - 1e-9]
    return min(fits, key=lambda r: range_span_v(r)[1] - range_span_v(r)[0]) if fits else None


def _quiet_failed_release(ul_exception) -> None:
    """A board that is gone cannot be released; uldaq's DaqDevice.__del__ then tries again and
    prints the same ULException as an "Exception ignored" traceback.  The run has said it in its
    one line: that message alone is dropped (Python's unraisable hook), every other one kept."""
    import sys

    previous = sys.unraisablehook

    def hook(unraisable):
        if (isinstance(unraisable.exc_value, ul_exception)
                and getattr(unraisable.object, "__qualname__", "") == "DaqDevice.__del__"):
            return
        previous(unraisable)

    if getattr(previous, "__name__", "") != "hook":  # once
        sys.unraisablehook = hook


class UldaqDriver:
    name = "uldaq"
    watchdog = "none: uldaq boards have no output watchdog - a stopped loop leaves the analog outputs as last written"

    def __init__(self, rig, sensors: tuple[str, ...], valves: tuple[str, ...], paced: bool = True):
        self.rig, self.inputs, self.outputs = rig, tuple(sensors), tuple(valves)
        self.bindings = [vb for vb in rig.valves if vb.name in self.outputs]
        self.analog = [vb for vb in self.bindings if not vb.is_solenoid]
        self.digital = [vb for vb in self.bindings if vb.is_solenoid]
        self.paced = paced
        self.pacer = SleepSpinPacer()
        self.device = self.ai = self.ao = self.dio = None
        self._ai_args: list[tuple] = []
        self._ao_args: list[tuple] = []
        self._do_args: dict[str, tuple] = {}  # valve -> ((port type, bit) of the charge coil, of the exhaust coil)

    def describe(self):
        return describe_rig_channels(self.rig, self.inputs, self.outputs)

    def open(self) -> None:
        check_rig_channels_for("uldaq", self.rig, self.inputs, self.outputs)  # a wiring error first (exit 2)
        self.ul = ul = vendor_import("uldaq", "mcc")
        channels = ([self.rig.sensors[n].channel for n in self.inputs] + [vb.channel for vb in self.analog]
                    + [line for vb in self.digital for line in (vb.charge_line, vb.exhaust_line)])
        boards = sorted({int(c.split("/")[0].removeprefix("board")) for c in channels})
        if len(boards) != 1:
            raise HardwareUnavailable(f"uldaq: one board per driver, the recipe uses boards {boards}")
        (board,) = boards
        try:
            devices = ul.get_daq_device_inventory(ul.InterfaceType.ANY)
            if board >= len(devices):
                raise HardwareUnavailable(f"uldaq: board {board} not found ({len(devices)} device(s) present)")
            self.device = ul.DaqDevice(devices[board])
            self.device.connect()
            if self.inputs:
                self.ai = self.device.get_ai_device()
                if self.ai is None:
                    raise HardwareUnavailable(f"uldaq: {devices[board].product_name} has no analog inputs")
                self._ai_args = self._input_args()
            if self.analog:
                self.ao = self.device.get_ao_device()
                if self.ao is None:
                    raise HardwareUnavailable(f"uldaq: {devices[board].product_name} has no analog outputs")
                self._ao_args = self._output_args()
            if self.digital:
                self.dio = self.device.get_dio_device()
                if self.dio is None:
                    raise HardwareUnavailable(f"uldaq: {devices[board].product_name} has no digital I/O "
                                              "(the solenoid valves need digital lines)")
                self._do_args = self._line_args()
            first = self.safe()
            if not first.ok:
                raise HardwareUnavailable("uldaq: the board refused the outputs' safe values: "
                                          + "; ".join(first.refused))
        except HardwareUnavailable:
            self._release()
            raise
        except ul.ULException as exc:  # no device, device busy, bad channel
            self._release()
            raise HardwareUnavailable(f"uldaq: cannot open board {board}: {exc}") from None

    def _input_args(self) -> list[tuple]:
        ul, info = self.ul, self.ai.get_info()
        mode = ul.AiInputMode.SINGLE_ENDED
        n_chans, ranges = info.get_num_chans_by_mode(mode), info.get_ranges(mode)
        args = []
        for name in self.inputs:
            s = self.rig.sensors[name]
            ch = _parse(s.channel)[2]
            if ch >= n_chans:
                raise HardwareUnavailable(f"uldaq: {s.channel} does not exist ({n_chans} single-ended inputs)")
            rng = narrowest_range(ranges, s.adc_low_v, s.adc_high_v)
            if rng is None:
                raise HardwareUnavailable(f"uldaq: no input range of the board covers {s.adc_low_v:g}..{s.adc_high_v:g} V "
                                          f"(sensors.{name}; it has {', '.join(r.name for r in ranges)})")
            args.append((ch, mode, rng, ul.AInFlag.DEFAULT))
        return args

    def _output_args(self) -> list[tuple]:
        ul, info = self.ul, self.ao.get_info()
        n_chans, ranges = info.get_num_chans(), info.get_ranges()
        args = []
        for vb in self.analog:
            ch = _parse(vb.channel)[2]
            if ch >= n_chans:
                raise HardwareUnavailable(f"uldaq: {vb.channel} does not exist ({n_chans} analog outputs)")
            rng = narrowest_range(ranges, vb.valve.min_voltage_v, vb.valve.max_voltage_v)
            if rng is None:
                raise HardwareUnavailable(f"uldaq: no output range of the board covers {vb.valve.min_voltage_v:g}.."
                                          f"{vb.valve.max_voltage_v:g} V (valve {vb.name})")
            args.append((ch, rng, ul.AOutFlag.DEFAULT))
        return args

    def _line_args(self) -> dict[str, tuple]:
        """Each coil line as (port type, bit), its port or bit set to output."""
        ul, info = self.ul, self.dio.get_info()
        ports = info.get_port_types()
        configured = set()
        out = {}
        for vb in self.digital:
            coils = []
            for line in (vb.charge_line, vb.exhaust_line):
                _, p, bit = _parse_line(line)
                if p >= len(ports):
                    raise HardwareUnavailable(f"uldaq: {line} does not exist ({len(ports)} digital port(s))")
                port = ports[p]
                port_info = info.get_port_info(port)
                if bit >= port_info.number_of_bits:
                    raise HardwareUnavailable(f"uldaq: {line} does not exist ({port.name} has "
                                              f"{port_info.number_of_bits} bits)")
                if port_info.port_io_type == ul.DigitalPortIoType.IN:
                    raise HardwareUnavailable(f"uldaq: {line} is on {port.name}, an input-only port")
                if port_info.port_io_type == ul.DigitalPortIoType.BITIO:
                    self.dio.d_config_bit(port, bit, ul.DigitalDirection.OUTPUT)
                elif port_info.port_io_type == ul.DigitalPortIoType.IO and port not in configured:
                    self.dio.d_config_port(port, ul.DigitalDirection.OUTPUT)
                    configured.add(port)
                coils.append((port, bit))
            out[vb.name] = tuple(coils)
        return out

    def _set_coils(self, vb, state) -> None:
        for (port, bit), on in zip(self._do_args[vb.name], _coils(state)):
            self.dio.d_bit_out(port, bit, on)

    def start(self, period_s: float) -> None:
        self.pacer.start(period_s)

    def wait(self) -> Cycle:
        return self.pacer.wait()

    def _fault(self, what: str, exc) -> DriverFault:
        cls = DeviceLost if _ul_code(exc) in DEVICE_LOST else DriverFault
        return cls(f"uldaq: {what}: {one_line(exc)}")

    def read(self) -> np.ndarray:
        try:
            return np.array([self.ai.a_in(*a) for a in self._ai_args])
        except self.ul.ULException as exc:
            raise self._fault("read failed", exc) from None

    def write(self, commands) -> None:
        """One command per output valve: volts for a proportional valve, a solenoid state for the
        coil lines of a solenoid."""
        try:
            analog = iter(self._ao_args)
            for vb, c in zip(self.bindings, commands):
                if vb.is_solenoid:
                    self._set_coils(vb, c)
                else:
                    ch, rng, flag = next(analog)
                    self.ao.a_out(ch, rng, flag, float(vb.valve.saturate(c)))
        except self.ul.ULException as exc:
            raise self._fault("write refused", exc) from None

    def safe(self) -> SafeOutcome:
        """Every analog output and every coil written on its own: one refused channel does not
        keep the others from their safe values."""
        out = SafeOutcome()
        if self.ao is not None and self._ao_args:
            for (ch, rng, flag), vb in zip(self._ao_args, self.analog):
                out = out.merge(self._try(vb, lambda ch=ch, rng=rng, flag=flag, vb=vb:
                                          self.ao.a_out(ch, rng, flag, vb.safe_voltage_v)))
        if self.dio is not None and self._do_args:
            for vb in self.digital:
                out = out.merge(self._try(vb, lambda vb=vb: self._set_coils(vb, vb.safe_state)))
        if out.refused:
            out.guard = "uldaq boards have no output watchdog: the refused outputs stay as last written"
        return out

    def _try(self, vb, write) -> SafeOutcome:
        try:
            write()
        except Exception as exc:  # every vendor call can raise
            board = vb.channel.split("/")[0] if not vb.is_solenoid else vb.charge_line.split("/")[0]
            return SafeOutcome(refused=[f"{vb.name}: write refused by {board} ({one_line(exc)})"],
                               device_lost=_ul_code(exc) in DEVICE_LOST)
        return SafeOutcome(confirmed=[safe_label(vb)])

    def _release(self) -> None:
        if self.device is None:
            return
        try:
            if self.device.is_connected():
                self.device.disconnect()
        except Exception:  # releasing is best effort once the outputs are safe
            pass
        try:
            self.device.release()
        except Exception:
            _quiet_failed_release(self.ul.ULException)
        self.device = self.ai = self.ao = self.dio = None

    def close(self) -> list[str]:
        if self.device is None:
            return []
        self.safe()
        self._release()
        return []

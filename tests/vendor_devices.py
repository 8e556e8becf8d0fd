"""Stand-ins for the vendors' *native* layers, under their real Python packages.

The adapters are tested against the installed nidaqmx, labjack-ljm and uldaq packages;
only the layer those packages call into is replaced:
- nidaqmx: `nidaqmx.utils._select_interpreter` returns an autospec of
  `nidaqmx._base_interpreter.BaseInterpreter`, so a method the package does not have,
  or a call with the wrong arguments, fails; the board's behaviour (sample clock,
  late reads, watchdog support) is in the side effects;
- labjack-ljm: `labjack.ljm.ljm._staticLib`, the loaded LJM library, is an object with
  only the C functions of LJM's API that the wrapper calls;
- uldaq: `ctypes.CDLL`, while uldaq is imported afresh, gives a library object whose
  functions follow libuldaq's C API (return codes, out-parameters by reference).
Each fake records the native calls, so a test reads what reached the "hardware".
"""

from __future__ import annotations

import ctypes
import importlib
import sys
import warnings
from unittest import mock

import numpy as np

# --- NI-DAQmx ---------------------------------------------------------------------

NUM_CHANS_IN, TOTAL_ACQUIRED, NUM_CHANS_OUT, DO_BOOLEANS = 0x217B, 0x192A, 0x217E, 0x217F


DEV_CANNOT_BE_ACCESSED = -201003  # DAQmx: the device was unplugged or powered off
RESOURCE_RESERVED = -50103  # DAQmx: the specified resource is reserved (the outputs refused)
WRITE_FAILED_WATCHDOG_EXPIRED = -200678
SAMPLES_NOT_YET_AVAILABLE = -200284  # a read that timed out
INVALID_ATTRIBUTE_VALUE = -200077  # a property value the device does not support


class NiBoard:
    """A DAQmx device behind the interpreter.  ``late`` maps a read number (0-based) to
    what DAQmx does when the loop was late for it: ("error", code, clocks_missed) raises
    as the library interpreter does, ("warning", code, clocks_missed) warns and reads.
    ``volts``: a list, or a function of the read number.

    Faults, from a read number on: ``unplug_at`` (every native call fails with -201003),
    ``refuse_writes_at`` (every output write fails), ``expire_at`` (the watchdog has expired:
    the outputs are at their expiration states and writes fail with -200678), ``block_at``
    (that read waits out its timeout and fails, as a read of a stalled clock does);
    ``clock_refused``: hardware-timed single point is refused.  Once a fault has come, the
    watchdog also expires by itself when it runs and is not reset for its timeout (before it, a
    test machine's pause would expire it at random).  ``outputs`` holds the value each physical
    channel last received (by a write or an expiry)."""

    def __init__(self, volts=None, late=None, watchdog=True, present=True, unplug_at=None, refuse_writes_at=None,
                 expire_at=None, block_at=None, clock_refused=False, do_states_refused=False):
        from nidaqmx._base_interpreter import BaseInterpreter

        self.interp = mock.create_autospec(BaseInterpreter, instance=True)
        self.volts = volts
        self.late = dict(late or {})
        self.watchdog_supported, self.present = watchdog, present
        self.unplug_at, self.refuse_writes_at, self.expire_at = unplug_at, refuse_writes_at, expire_at
        self.block_at, self.clock_refused, self.do_states_refused = block_at, clock_refused, do_states_refused
        self.unplugged = False
        self.faulted = False  # a fault has come: from now on the watchdog's timer is watched
        self.outputs: dict[str, float] = {}  # physical channel -> the value it holds now
        self.expiration: dict[str, float] = {}  # physical channel -> its watchdog expiration state
        self.watchdog_handle = None
        self.watchdog_running = False
        self.watchdog_expired = False
        self.last_reset = None  # time.monotonic() of the last reset (or start) of the watchdog
        self.read_timeouts: list[float] = []
        self.watchdog_cleared_after = None  # seconds from the watchdog's last reset to its task's clear
        self.tasks: dict[int, dict] = {}
        self.next_handle = 100
        self.reads = 0
        self.acquired = 0
        self.log: list[tuple] = []  # (what, task name, values)
        i = self.interp
        i.create_task.side_effect = self._create_task
        i.get_task_attribute_string.side_effect = lambda h, attr: self.tasks[h]["name"]
        i.create_ai_voltage_chan.side_effect = self._chan("ai")
        i.create_ao_voltage_chan.side_effect = self._chan("ao")
        i.create_do_chan.side_effect = self._do_chan
        i.get_read_attribute_uint32.side_effect = self._read_u32
        i.get_read_attribute_uint64.side_effect = self._read_u64
        i.get_write_attribute_uint32.side_effect = self._write_u32
        i.read_analog_f64.side_effect = self._read
        i.write_analog_f64.side_effect = self._write("ao")
        i.write_digital_lines.side_effect = self._write("do")
        i.cfg_samp_clk_timing.side_effect = lambda h, rate, source, edge, mode, n: self.tasks[h].update(rate=rate, mode=mode)
        i.start_task.side_effect = lambda h: self.log.append(("start", self.tasks[h]["name"], None))
        i.clear_task.side_effect = self._clear
        i.create_watchdog_timer_task_ex.side_effect = self._watchdog
        i.cfg_watchdog_ao_expir_states.side_effect = (
            lambda h, names, states, types: self.log.append(("watchdog_ao", names, tuple(states))))
        i.cfg_watchdog_do_expir_states.side_effect = (
            lambda h, names, states: self.log.append(("watchdog_do", names, tuple(states))))
        i.control_watchdog_task.side_effect = lambda h, action: self.log.append(("watchdog_control", action, None))
        i.get_error_string.side_effect = lambda code: f"DAQmx status {code}"
        i.get_watchdog_attribute_bool.side_effect = lambda h, lines, attr: self._expired_now()
        for name in ("create_task", "create_ai_voltage_chan", "create_ao_voltage_chan", "create_do_chan",
                     "get_read_attribute_uint32", "get_read_attribute_uint64", "get_write_attribute_uint32",
                     "read_analog_f64", "write_analog_f64", "write_digital_lines", "cfg_samp_clk_timing", "start_task",
                     "create_watchdog_timer_task_ex", "cfg_watchdog_ao_expir_states",
                     "cfg_watchdog_do_expir_states", "control_watchdog_task", "get_watchdog_attribute_bool"):
            getattr(i, name).side_effect = self._unless_unplugged(getattr(i, name).side_effect)
        i.cfg_samp_clk_timing.side_effect = self._unless_unplugged(self._clock)
        i.control_watchdog_task.side_effect = self._unless_unplugged(self._control_watchdog)
        i.cfg_watchdog_do_expir_states.side_effect = self._unless_unplugged(self._do_expir)
        i.cfg_watchdog_ao_expir_states.side_effect = self._unless_unplugged(self._ao_expir)
        i.start_task.side_effect = self._unless_unplugged(self._start)

    def _unless_unplugged(self, f):
        def call(*a, **k):
            if self.unplugged:
                from nidaqmx.errors import DaqError

                self.log.append(("refused_unplugged", None, None))
                raise DaqError("Device cannot be accessed.", DEV_CANNOT_BE_ACCESSED)
            return f(*a, **k)
        return call

    def _clock(self, h, rate, source, edge, mode, n):
        from nidaqmx.errors import DaqError

        if self.clock_refused:
            raise DaqError("Requested value is not a supported value for this property.", INVALID_ATTRIBUTE_VALUE)
        self.tasks[h].update(rate=rate, mode=mode)

    def _start(self, h):
        import time

        self.log.append(("start", self.tasks[h]["name"], None))
        if h == self.watchdog_handle:
            self.watchdog_running, self.last_reset = True, time.monotonic()

    def _ao_expir(self, h, names, states, types):
        self.log.append(("watchdog_ao", names, tuple(states)))
        self.expiration.update(zip(_flat_lines(names), states))

    def _do_expir(self, h, names, states):
        from nidaqmx.errors import DaqError

        if self.do_states_refused:  # some devices want one state for every line of a port
            raise DaqError("Watchdog expiration state not equal for lines in a port.", -200665)
        self.log.append(("watchdog_do", names, tuple(states)))
        low_high = {10214: 0.0, 10192: 1.0}  # nidaqmx.constants.Level
        self.expiration.update(zip(_flat_lines(names), (low_high[int(v)] for v in states)))

    def _control_watchdog(self, h, action):
        import time

        from nidaqmx.errors import DaqError

        self.log.append(("watchdog_control", action, None))
        if action == 0:  # reset the timer
            if self._expired_now():
                raise DaqError("Watchdog timer expired: cannot reset it.", -200644)
            self.last_reset = time.monotonic()
        elif action == 1:  # clear the expiration
            self.watchdog_expired = False

    def _expired_now(self) -> bool:
        """The watchdog expires when it runs and nobody reset it for its timeout: the outputs
        then take their expiration states."""
        import time

        t = self.tasks.get(self.watchdog_handle, {})
        if (self.faulted and self.watchdog_running and not self.watchdog_expired and self.last_reset is not None
                and time.monotonic() - self.last_reset > t.get("timeout", float("inf"))):
            self._expire()
        return self.watchdog_expired

    def _expire(self) -> None:
        self.watchdog_expired = True
        self.outputs.update(self.expiration)
        self.log.append(("expired", None, None))

    def install(self, monkeypatch) -> None:
        import nidaqmx.utils

        if not self.present:
            from nidaqmx.errors import DaqNotFoundError

            def absent(*a, **k):
                raise DaqNotFoundError("Could not find an installation of NI-DAQmx.")

            monkeypatch.setattr(nidaqmx.utils, "_select_interpreter", absent)
        else:
            monkeypatch.setattr(nidaqmx.utils, "_select_interpreter", lambda *a, **k: self.interp)

    def _clear(self, h):
        import time

        from nidaqmx.errors import DaqError

        if h == self.watchdog_handle:
            self._expired_now()  # what the timer did before it was cleared (or its clear was attempted)
            self.watchdog_cleared_after = time.monotonic() - self.last_reset if self.last_reset else None
        if self.unplugged:
            raise DaqError("Device cannot be accessed.", DEV_CANNOT_BE_ACCESSED)
        self.log.append(("clear", self.tasks[h]["name"], None))
        if h == self.watchdog_handle:
            self.watchdog_running = False

    def _create_task(self, name):
        h = self.next_handle
        self.next_handle += 1
        self.tasks[h] = {"name": name, "ai": [], "ao": [], "do": []}
        return h, True

    def _chan(self, kind):
        def add(h, physical_channel, *args):
            self.tasks[h][kind].append(physical_channel)
        return add

    def _do_chan(self, h, lines, name, grouping):
        self.tasks[h]["do"].append((lines, grouping))

    def _read_u32(self, h, attr):
        if attr == NUM_CHANS_IN:
            return len(self.tasks[h]["ai"])
        raise AssertionError(f"unexpected read attribute {attr:#x}")

    def _read_u64(self, h, attr):
        assert attr == TOTAL_ACQUIRED
        return self.acquired

    def _write_u32(self, h, attr):
        t = self.tasks[h]
        if attr == NUM_CHANS_OUT:
            return len(t["ao"]) + len(t["do"])
        if attr == DO_BOOLEANS:  # one line per channel, unless all lines were grouped into one
            return max(len(lines.split(",")) if g == 1 else 1 for lines, g in t["do"])
        raise AssertionError(f"unexpected write attribute {attr:#x}")

    def _read(self, h, n, timeout, fill_mode, array):
        from nidaqmx.errors import DaqReadError, DaqWarning

        assert n == 1 and array.dtype == np.float64
        k = self.reads
        self.read_timeouts.append(timeout)
        if self.unplug_at is not None and k >= self.unplug_at:
            self.unplugged = self.faulted = True
            raise DaqReadError("Device cannot be accessed.", DEV_CANNOT_BE_ACCESSED, 0)
        if self.expire_at is not None and k >= self.expire_at and not self.watchdog_expired:
            self._expire()
        if self.block_at is not None and k == self.block_at:
            import time

            time.sleep(timeout)  # the clock stalled: the read waits its whole timeout
            raise DaqReadError("Some or all of the samples requested have not yet been acquired.",
                               SAMPLES_NOT_YET_AVAILABLE, 0)
        event = self.late.get(self.reads)
        self.reads += 1
        self.acquired += 1 + (event[2] if event else 0)
        if callable(self.volts):
            array[:] = self.volts(k)
        else:
            array[:] = self.volts if self.volts is not None else np.linspace(1.0, 2.0, array.size)
        if event and event[0] == "error":
            raise DaqReadError("Attempted to read a sample beyond the final sample acquired.", -event[1], 0)
        if event and event[0] == "warning":
            warnings.warn(DaqWarning("read not complete before sample clock", event[1]))
        return array, 1

    def _write(self, kind):
        def write(h, n, auto_start, timeout, layout, array):
            from nidaqmx.errors import DaqWriteError

            assert n == 1
            if self._expired_now():
                raise DaqWriteError("Write failed because the watchdog timer expired.", WRITE_FAILED_WATCHDOG_EXPIRED, 0)
            if self.refuse_writes_at is not None and self.reads >= self.refuse_writes_at:
                self.faulted = True
                self.log.append(("refused_write", self.tasks[h]["name"], None))
                raise DaqWriteError("The specified resource is reserved.", RESOURCE_RESERVED, 0)
            self.log.append((f"write_{kind}", self.tasks[h]["name"], tuple(array.tolist())))
            lines = self.tasks[h]["ao"] if kind == "ao" else [lines for lines, _ in self.tasks[h]["do"]]
            self.outputs.update(zip(lines, (float(v) for v in array.tolist())))
            return 1
        return write

    def _watchdog(self, device, name, timeout):
        from nidaqmx.errors import DaqError

        if not self.watchdog_supported:
            raise DaqError("The specified property is not supported by the device or is not applicable to the task.",
                           -200452)
        h = self.next_handle
        self.next_handle += 1
        self.tasks[h] = {"name": f"watchdog-{device}", "timeout": timeout, "ai": [], "ao": [], "do": []}
        self.log.append(("watchdog", device, timeout))
        self.watchdog_handle = h
        return h, True

    def writes(self, kind):
        return [e[2] for e in self.log if e[0] == f"write_{kind}"]


def _flat_lines(names: str) -> list[str]:
    """nidaqmx flattens channel lists ("Dev1/port0/line0:3"); one name per physical channel."""
    out = []
    for part in names.split(","):
        part = part.strip()
        head, _, last = part.rpartition("/")
        if ":" in last:
            prefix = last.rstrip("0123456789:")
            lo, hi = last[len(prefix):].split(":")
            out += [f"{head}/{prefix}{k}" for k in range(int(lo), int(hi) + 1)]
        else:
            out.append(part)
    return out


# --- LabJack LJM --------------------------------------------------------------------


LJME_RECONNECT_FAILED = 1239  # the device went away and LJM could not reach it again
LJME_MBE6_SLAVE_DEVICE_BUSY = 1206  # the device refused the write


class LjmLibrary:
    """The LJM C functions the `labjack.ljm` wrapper calls for pneumactl, with LJM's
    conventions: an int error code returned, results through pointers.

    ``volts``: a list, or a function of the read number.  Faults, counted in eReadNames calls
    (one a control cycle): ``unplug_at`` (from then on every call returns RECONNECT_FAILED),
    ``refuse_writes_at`` (eWriteNames / eWriteName return SLAVE_DEVICE_BUSY); ``interval_refused``
    (StartInterval fails).  ``outputs`` holds the value each register last received."""

    def __init__(self, devices=1, skip_at=None, volts=None, unplug_at=None, refuse_writes_at=None,
                 interval_refused=False):
        self.devices, self.skip_at, self.volts = devices, dict(skip_at or {}), volts
        self.calls: list[tuple] = []
        self.waits = 0
        self.reads = 0
        self.open_handles = set()
        self.unplug_at, self.refuse_writes_at, self.interval_refused = unplug_at, refuse_writes_at, interval_refused
        self.unplugged = False
        self.outputs: dict[str, float] = {}

    def __getattribute__(self, name):
        if name.startswith("LJM_") and name != "LJM_ErrorToString" and object.__getattribute__(self, "unplugged"):
            calls = object.__getattribute__(self, "calls")
            return lambda *a: calls.append(("refused_unplugged", name)) or LJME_RECONNECT_FAILED
        return object.__getattribute__(self, name)

    def install(self, monkeypatch) -> None:
        import labjack.ljm.ljm as ljm_mod

        monkeypatch.setattr(ljm_mod, "_staticLib", self)

    def LJM_OpenS(self, device_type, connection_type, identifier, handle_ref):
        self.calls.append(("OpenS", device_type, connection_type, identifier))
        if not self.devices:
            return 1227  # LJME_DEVICE_NOT_FOUND
        ctypes.cast(handle_ref, ctypes.POINTER(ctypes.c_int)).contents.value = 7
        self.open_handles.add(7)
        return 0

    def LJM_Close(self, handle):
        self.calls.append(("Close", handle))
        self.open_handles.discard(handle)
        return 0

    def LJM_ErrorToString(self, code, buffer):
        return None

    @staticmethod
    def _names(c_names, n):
        return [c_names[i].decode() for i in range(n)]

    def LJM_eReadNames(self, handle, n, c_names, values_ref, err_ref):
        names = self._names(c_names, n.value)
        k = self.reads
        self.reads += 1
        if self.unplug_at is not None and k >= self.unplug_at:
            self.unplugged = True
            return LJME_RECONNECT_FAILED
        self.calls.append(("eReadNames", names))
        vals = ctypes.cast(values_ref, ctypes.POINTER(ctypes.c_double * n.value)).contents
        volts = self.volts(k) if callable(self.volts) else self.volts
        for i in range(n.value):
            vals[i] = volts[i] if volts is not None else 1.0 + i
        return 0

    def _refusing(self) -> bool:
        return self.refuse_writes_at is not None and self.reads >= self.refuse_writes_at

    def LJM_eWriteNames(self, handle, n, names_ref, values_ref, err_ref):
        names = ctypes.cast(names_ref, ctypes.POINTER(ctypes.c_char_p * n.value)).contents
        vals = ctypes.cast(values_ref, ctypes.POINTER(ctypes.c_double * n.value)).contents
        if self._refusing():
            self.calls.append(("refused_write", [names[i].decode() for i in range(n.value)]))
            return LJME_MBE6_SLAVE_DEVICE_BUSY
        self.calls.append(("eWriteNames", [names[i].decode() for i in range(n.value)], list(vals)))
        self.outputs.update(zip([names[i].decode() for i in range(n.value)], list(vals)))
        return 0

    def LJM_eWriteName(self, handle, name, value):
        if self._refusing():
            self.calls.append(("refused_write", [name.decode()]))
            return LJME_MBE6_SLAVE_DEVICE_BUSY
        self.calls.append(("eWriteName", name.decode(), value.value))
        self.outputs[name.decode()] = value.value
        return 0

    def LJM_StartInterval(self, interval_handle, microseconds):
        if self.interval_refused:
            return 1221  # LJME_UNKNOWN_ERROR
        self.calls.append(("StartInterval", interval_handle.value, microseconds.value))
        return 0

    def LJM_WaitForNextInterval(self, interval_handle, skipped_ref):
        skipped = self.skip_at.get(self.waits, 0)
        self.waits += 1
        ctypes.cast(skipped_ref, ctypes.POINTER(ctypes.c_int32)).contents.value = skipped
        self.calls.append(("WaitForNextInterval", interval_handle.value))
        return 0

    def LJM_CleanInterval(self, interval_handle):
        self.calls.append(("CleanInterval", interval_handle.value))
        return 0

    def writes(self):
        return [(c[1], c[2]) for c in self.calls if c[0] == "eWriteNames"]


# --- uldaq --------------------------------------------------------------------------

# libuldaq's enum values (uldaq/ul_enums.py, uldaq/ul_c_interface.py)
RANGE_BIP10, RANGE_UNI10, RANGE_BIP5 = 5, 1005, 6  # Range
DEV_HAS_AI, DEV_HAS_AO, DEV_HAS_DIO = 1, 2, 3  # DevItemInfo
DIO_NUM_PORTS, DIO_PORT_TYPE, DIO_PORT_IO_TYPE, DIO_NUM_BITS = 1, 2, 3, 4  # DioInfoItem
FIRSTPORTA, FIRSTPORTB = 10, 11  # DigitalPortType
PORT_IO, PORT_BITIO = 3, 4  # DigitalPortIoType
AI_NUM_CHANS_BY_MODE, AI_NUM_SE_RANGES, AI_SE_RANGE = 3, 9, 11  # AiInfoItem
AO_NUM_CHANS, AO_NUM_RANGES, AO_RANGE = 2, 5, 6  # AoInfoItem


class UlLibrary:
    """libuldaq's C API for what pneumactl calls, with a board's subsystems and ranges.

    ``volts``: one value, or a function of (input channel, AIn call number).  Faults, counted
    in analog output writes (one a control cycle): ``unplug_at`` (from then on every function
    returns DEV_NOT_CONNECTED), ``refuse_writes_at`` (ulAOut / ulDBitOut return INTERNAL);
    counted in AIn calls: ``block_at`` {call: seconds} (that read takes so long).  ``outputs``
    holds the value each analog output channel last received."""

    ERR_BAD_RANGE = 13  # ULError.BAD_RANGE
    ERR_DEV_NOT_CONNECTED = 7  # ULError.DEV_NOT_CONNECTED: "Device not connected or connection lost"
    ERR_INTERNAL = 35  # ULError.INTERNAL

    def __init__(self, devices=1, has_ai=True, has_ao=True, ai_chans=8, ai_ranges=(RANGE_BIP10, RANGE_BIP5),
                 ao_chans=6, ao_ranges=(RANGE_UNI10, RANGE_BIP10), volts=4.0, has_dio=True,
                 dio_ports=((FIRSTPORTA, PORT_IO, 8), (FIRSTPORTB, PORT_BITIO, 8)), unplug_at=None,
                 refuse_writes_at=None, block_at=None):
        self.devices, self.has_ai, self.has_ao, self.has_dio = devices, has_ai, has_ao, has_dio
        self.dio_ports = dio_ports  # (DigitalPortType, DigitalPortIoType, bits) per port index
        self.ai_chans, self.ai_ranges, self.ao_chans, self.ao_ranges = ai_chans, ai_ranges, ao_chans, ao_ranges
        self.volts = volts
        self.calls: list[tuple] = []
        self.connected = False
        self.unplug_at, self.refuse_writes_at, self.block_at = unplug_at, refuse_writes_at, dict(block_at or {})
        self.unplugged = False
        self.aouts = 0  # ulAOut calls accepted or refused
        self.ains = 0
        self.outputs: dict[int, float] = {}

    def __getattr__(self, name):
        # uldaq sets argtypes/restype on every function at import; any other access is a bug
        if name.startswith("ul"):
            f = _CFunc(name, self)
            object.__setattr__(self, name, f)
            return f
        raise AttributeError(name)

    def call(self, name, *args):
        impl = getattr(type(self), "_" + name, None)
        if impl is None:
            raise AssertionError(f"libuldaq function {name} called, which the stand-in does not serve")
        if self.unplugged and name != "ulGetErrMsg":
            self.calls.append(("refused_unplugged", name))
            return self.ERR_DEV_NOT_CONNECTED
        return impl(self, *args)

    def _ulGetDaqDeviceInventory(self, interface, descriptors, n_ref):
        n = ctypes.cast(n_ref, ctypes.POINTER(ctypes.c_uint)).contents
        for i in range(self.devices):
            descriptors[i]._product_name = b"PCIM-DDA06/16"
            descriptors[i]._unique_id = f"0000{i}".encode()
        n.value = self.devices
        return 0

    def _ulCreateDaqDevice(self, descriptor):
        self.descriptor_type = type(descriptor)
        self.calls.append(("CreateDaqDevice", descriptor._product_name))
        return 42

    def _ulGetDaqDeviceDescriptor(self, handle, descriptor_ref):
        d = ctypes.cast(descriptor_ref, ctypes.POINTER(self.descriptor_type)).contents
        d._product_name, d._dev_interface = b"PCIM-DDA06/16", 1  # USB-class interface: no connection code
        return 0

    def _ulDevGetInfo(self, handle, item, index, value_ref):
        v = {DEV_HAS_AI: self.has_ai, DEV_HAS_AO: self.has_ao, DEV_HAS_DIO: self.has_dio}.get(int(item), 0)
        ctypes.cast(value_ref, ctypes.POINTER(ctypes.c_longlong)).contents.value = int(v)
        return 0

    def _ulConnectDaqDevice(self, handle):
        self.calls.append(("ConnectDaqDevice",))
        self.connected = True
        return 0

    def _ulIsDaqDeviceConnected(self, handle, ref):
        ctypes.cast(ref, ctypes.POINTER(ctypes.c_int)).contents.value = int(self.connected)
        return 0

    def _ulDisconnectDaqDevice(self, handle):
        self.calls.append(("DisconnectDaqDevice",))
        self.connected = False
        return 0

    def _ulReleaseDaqDevice(self, handle):
        self.calls.append(("ReleaseDaqDevice",))
        return 0

    @staticmethod
    def _subsystem_info(item, index, ref, counts, range_item, ranges):
        """ulAIGetInfo / ulAOGetInfo: a count, or the index-th supported range, into a long long."""
        item = int(item)
        v = ranges[index] if item == range_item else counts[item]
        ctypes.cast(ref, ctypes.POINTER(ctypes.c_longlong)).contents.value = v
        return 0

    def _ulAIGetInfo(self, handle, item, index, ref):
        counts = {AI_NUM_CHANS_BY_MODE: self.ai_chans, AI_NUM_SE_RANGES: len(self.ai_ranges)}
        return self._subsystem_info(item, index, ref, counts, AI_SE_RANGE, self.ai_ranges)

    def _ulAOGetInfo(self, handle, item, index, ref):
        counts = {AO_NUM_CHANS: self.ao_chans, AO_NUM_RANGES: len(self.ao_ranges)}
        return self._subsystem_info(item, index, ref, counts, AO_RANGE, self.ao_ranges)

    def _ulAIn(self, handle, channel, mode, rng, flags, data_ref):
        if int(rng) not in self.ai_ranges:
            return self.ERR_BAD_RANGE
        k = self.ains
        self.ains += 1
        if k in self.block_at:
            import time

            time.sleep(self.block_at[k])
        self.calls.append(("AIn", int(channel), int(rng)))
        v = self.volts(int(channel), k) if callable(self.volts) else self.volts
        ctypes.cast(data_ref, ctypes.POINTER(ctypes.c_double)).contents.value = v
        return 0

    def _ulAOut(self, handle, channel, rng, flags, data):
        if int(rng) not in self.ao_ranges:
            return self.ERR_BAD_RANGE
        k = self.aouts
        self.aouts += 1
        if self.unplug_at is not None and k >= self.unplug_at:
            self.unplugged = True
            self.calls.append(("refused_unplugged", "ulAOut"))
            return self.ERR_DEV_NOT_CONNECTED
        if self.refuse_writes_at is not None and k >= self.refuse_writes_at:
            self.calls.append(("refused_write", int(channel)))
            return self.ERR_INTERNAL
        self.calls.append(("AOut", int(channel), int(rng), float(data)))
        self.outputs[int(channel)] = float(data)
        return 0

    def _ulDIOGetInfo(self, handle, item, index, ref):
        item, index = int(item), int(index)
        if item == DIO_NUM_PORTS:
            v = len(self.dio_ports)
        else:
            port_type, io_type, bits = self.dio_ports[index]
            v = {DIO_PORT_TYPE: port_type, DIO_PORT_IO_TYPE: io_type, DIO_NUM_BITS: bits}[item]
        ctypes.cast(ref, ctypes.POINTER(ctypes.c_longlong)).contents.value = v
        return 0

    def _ulDConfigPort(self, handle, port_type, direction):
        self.calls.append(("DConfigPort", int(port_type), int(direction)))
        return 0

    def _ulDConfigBit(self, handle, port_type, bit, direction):
        self.calls.append(("DConfigBit", int(port_type), int(bit), int(direction)))
        return 0

    def _ulDBitOut(self, handle, port_type, bit, data):
        if self.refuse_writes_at is not None and self.aouts >= self.refuse_writes_at:
            return self.ERR_INTERNAL
        self.calls.append(("DBitOut", int(port_type), int(bit), int(data)))
        return 0

    def _ulGetErrMsg(self, code, buffer):
        # uldaq's ULException passes the code as a c_uint (ul_exception.py): read its value
        value = code.value if isinstance(code, ctypes._SimpleCData) else int(code)
        buffer.value = {7: b"Device not connected or connection lost", 35: b"Internal error"}.get(
            value, f"UL error {value}".encode())
        return 0

    def writes(self):
        return [c[1:] for c in self.calls if c[0] == "AOut"]


class _CFunc:
    """A C function of the stand-in library: accepts argtypes/restype like a ctypes one."""

    def __init__(self, name, lib):
        self.name, self.lib = name, lib
        self.argtypes = self.restype = None

    def __call__(self, *args):
        return self.lib.call(self.name, *args)


def _uldaq_modules() -> dict:
    return {m: mod for m, mod in sys.modules.items() if m == "uldaq" or m.startswith("uldaq.")}


def import_uldaq_with(lib: UlLibrary, monkeypatch):
    """Import the real uldaq package afresh, its `CDLL` giving ``lib`` (undo: `restore_uldaq`)."""
    for name in _uldaq_modules():
        del sys.modules[name]
    monkeypatch.setattr(ctypes, "CDLL", lambda path, *a, **k: lib)
    return importlib.import_module("uldaq")


def restore_uldaq(saved: dict) -> None:
    """Forget every uldaq module imported over a stand-in; put back what was there before."""
    for name in _uldaq_modules():
        del sys.modules[name]
    sys.modules.update(saved)


uldaq_modules = _uldaq_modules

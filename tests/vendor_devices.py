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


class NiBoard:
    """A DAQmx device behind the interpreter.  ``late`` maps a read number (0-based) to
    what DAQmx does when the loop was late for it: ("error", code, clocks_missed) raises
    as the library interpreter does, ("warning", code, clocks_missed) warns and reads."""

    def __init__(self, volts=None, late=None, watchdog=True, present=True):
        from nidaqmx._base_interpreter import BaseInterpreter

        self.interp = mock.create_autospec(BaseInterpreter, instance=True)
        self.volts = volts
        self.late = dict(late or {})
        self.watchdog_supported, self.present = watchdog, present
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
        i.clear_task.side_effect = lambda h: self.log.append(("clear", self.tasks[h]["name"], None))
        i.create_watchdog_timer_task_ex.side_effect = self._watchdog
        i.cfg_watchdog_ao_expir_states.side_effect = (
            lambda h, names, states, types: self.log.append(("watchdog_ao", names, tuple(states))))
        i.cfg_watchdog_do_expir_states.side_effect = (
            lambda h, names, states: self.log.append(("watchdog_do", names, tuple(states))))
        i.control_watchdog_task.side_effect = lambda h, action: self.log.append(("watchdog_control", action, None))
        i.get_error_string.side_effect = lambda code: f"DAQmx status {code}"

    def install(self, monkeypatch) -> None:
        import nidaqmx.utils

        if not self.present:
            from nidaqmx.errors import DaqNotFoundError

            def absent(*a, **k):
                raise DaqNotFoundError("Could not find an installation of NI-DAQmx.")

            monkeypatch.setattr(nidaqmx.utils, "_select_interpreter", absent)
        else:
            monkeypatch.setattr(nidaqmx.utils, "_select_interpreter", lambda *a, **k: self.interp)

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
        event = self.late.get(self.reads)
        self.reads += 1
        self.acquired += 1 + (event[2] if event else 0)
        array[:] = self.volts if self.volts is not None else np.linspace(1.0, 2.0, array.size)
        if event and event[0] == "error":
            raise DaqReadError("Attempted to read a sample beyond the final sample acquired.", -event[1], 0)
        if event and event[0] == "warning":
            warnings.warn(DaqWarning("read not complete before sample clock", event[1]))
        return array, 1

    def _write(self, kind):
        def write(h, n, auto_start, timeout, layout, array):
            assert n == 1
            self.log.append((f"write_{kind}", self.tasks[h]["name"], tuple(array.tolist())))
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
        return h, True

    def writes(self, kind):
        return [e[2] for e in self.log if e[0] == f"write_{kind}"]


# --- LabJack LJM --------------------------------------------------------------------


class LjmLibrary:
    """The LJM C functions the `labjack.ljm` wrapper calls for pneumactl, with LJM's
    conventions: an int error code returned, results through pointers."""

    def __init__(self, devices=1, skip_at=None, volts=None):
        self.devices, self.skip_at, self.volts = devices, dict(skip_at or {}), volts
        self.calls: list[tuple] = []
        self.waits = 0
        self.open_handles = set()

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
        self.calls.append(("eReadNames", names))
        vals = ctypes.cast(values_ref, ctypes.POINTER(ctypes.c_double * n.value)).contents
        for i in range(n.value):
            vals[i] = self.volts[i] if self.volts is not None else 1.0 + i
        return 0

    def LJM_eWriteNames(self, handle, n, names_ref, values_ref, err_ref):
        names = ctypes.cast(names_ref, ctypes.POINTER(ctypes.c_char_p * n.value)).contents
        vals = ctypes.cast(values_ref, ctypes.POINTER(ctypes.c_double * n.value)).contents
        self.calls.append(("eWriteNames", [names[i].decode() for i in range(n.value)], list(vals)))
        return 0

    def LJM_StartInterval(self, interval_handle, microseconds):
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
    """libuldaq's C API for what pneumactl calls, with a board's subsystems and ranges."""

    ERR_BAD_RANGE = 13  # ULError.BAD_RANGE

    def __init__(self, devices=1, has_ai=True, has_ao=True, ai_chans=8, ai_ranges=(RANGE_BIP10, RANGE_BIP5),
                 ao_chans=6, ao_ranges=(RANGE_UNI10, RANGE_BIP10), volts=4.0, has_dio=True,
                 dio_ports=((FIRSTPORTA, PORT_IO, 8), (FIRSTPORTB, PORT_BITIO, 8))):
        self.devices, self.has_ai, self.has_ao, self.has_dio = devices, has_ai, has_ao, has_dio
        self.dio_ports = dio_ports  # (DigitalPortType, DigitalPortIoType, bits) per port index
        self.ai_chans, self.ai_ranges, self.ao_chans, self.ao_ranges = ai_chans, ai_ranges, ao_chans, ao_ranges
        self.volts = volts
        self.calls: list[tuple] = []
        self.connected = False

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
        self.calls.append(("AIn", int(channel), int(rng)))
        ctypes.cast(data_ref, ctypes.POINTER(ctypes.c_double)).contents.value = self.volts
        return 0

    def _ulAOut(self, handle, channel, rng, flags, data):
        if int(rng) not in self.ao_ranges:
            return self.ERR_BAD_RANGE
        self.calls.append(("AOut", int(channel), int(rng), float(data)))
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
        self.calls.append(("DBitOut", int(port_type), int(bit), int(data)))
        return 0

    def _ulGetErrMsg(self, code, buffer):
        buffer.value = f"UL error {int(code)}".encode()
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

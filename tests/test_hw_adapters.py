"""The vendor adapters against stand-ins of the APIs they call: each stand-in module
records its calls, so the tests check what is called, with which arguments, in
which order — including the NI watchdog and the safe writes at the end."""

import enum
import sys
import types

import numpy as np
import pytest

from pneumactl.hw.base import HardwareUnavailable
from pneumactl.hw.factory import make_driver
from pneumactl.rig.recipe import load_rig


class Calls(list):
    def names(self):
        return [c[0] for c in self]


# --- nidaqmx -------------------------------------------------------------------


def fake_nidaqmx(calls: Calls, missed_at: set[int] = frozenset()):
    mod = types.ModuleType("nidaqmx")
    constants = types.ModuleType("nidaqmx.constants")
    errors = types.ModuleType("nidaqmx.errors")
    system = types.ModuleType("nidaqmx.system")
    watchdog = types.ModuleType("nidaqmx.system.watchdog")

    class AcquisitionType(enum.Enum):
        HW_TIMED_SINGLE_POINT = 12522

    class WatchdogAOExpirState(enum.Enum):
        VOLTAGE = 10322

    class DaqError(Exception):
        def __init__(self, msg, error_code):
            super().__init__(msg)
            self.error_code = error_code

    constants.AcquisitionType, constants.WatchdogAOExpirState = AcquisitionType, WatchdogAOExpirState
    errors.DaqError = DaqError

    class Chans:
        def __init__(self, task, kind):
            self.task, self.kind = task, kind

        def add_ai_voltage_chan(self, chan, min_val, max_val):
            calls.append(("add_ai_voltage_chan", self.task.name, chan, min_val, max_val))
            self.task.n += 1

        def add_ao_voltage_chan(self, chan, min_val, max_val):
            calls.append(("add_ao_voltage_chan", self.task.name, chan, min_val, max_val))

        def add_do_chan(self, lines):
            calls.append(("add_do_chan", self.task.name, lines))

    class Timing:
        def __init__(self, task):
            self.task = task

        def cfg_samp_clk_timing(self, rate, sample_mode):
            calls.append(("cfg_samp_clk_timing", self.task.name, rate, sample_mode))

    class InStream:
        def __init__(self, task):
            self.task = task

        @property
        def total_samp_per_chan_acquired(self):
            # the board skips one sample clock after the third cycle
            return self.task.cycle + (1 if self.task.cycle >= 4 else 0)

    class Task:
        def __init__(self, name=""):
            self.name, self.n, self.cycle = name, 0, 0
            self.in_stream = InStream(self)
            calls.append(("Task", name))
            self.ai_channels = self.ao_channels = self.do_channels = Chans(self, "")
            self.timing = Timing(self)

        def start(self):
            calls.append(("start", self.name))

        def wait_for_next_sample_clock(self, timeout):
            self.cycle += 1
            calls.append(("wait_for_next_sample_clock", self.name))
            if self.cycle in missed_at:
                raise DaqError("missed", -209802)
            return False

        def read(self):
            calls.append(("read", self.name))
            return [5.0, 2.0, 2.0][:self.n]  # mid-stroke, 2 bar gauge in both chambers

        def write(self, values):
            calls.append(("write", self.name, list(values)))

        def close(self):
            calls.append(("close", self.name))

    class AOExpirationState:
        def __init__(self, physical_channel, expiration_state, output_type):
            self.physical_channel, self.expiration_state, self.output_type = (physical_channel, expiration_state,
                                                                              output_type)

    class WatchdogTask:
        def __init__(self, device_name, timeout):
            calls.append(("WatchdogTask", device_name, timeout))

        def cfg_watchdog_ao_expir_states(self, states):
            calls.append(("cfg_watchdog_ao_expir_states",
                          [(s.physical_channel, s.expiration_state, s.output_type.name) for s in states]))

        def start(self):
            calls.append(("watchdog.start",))

        def reset_timer(self):
            calls.append(("watchdog.reset_timer",))

        def close(self):
            calls.append(("watchdog.close",))

    mod.Task, mod.constants, mod.errors, mod.system = Task, constants, errors, system
    watchdog.WatchdogTask, watchdog.AOExpirationState = WatchdogTask, AOExpirationState
    system.watchdog = watchdog
    return {"nidaqmx": mod, "nidaqmx.constants": constants, "nidaqmx.errors": errors, "nidaqmx.system": system,
            "nidaqmx.system.watchdog": watchdog}


def _cycle(drv, n, command=6.0):
    drv.start(1e-3)
    out = []
    for _ in range(n):
        c = drv.wait()
        out.append((c, drv.read()))
        drv.write([command])
    drv.close()
    return out


def test_nidaqmx_call_sequence_with_watchdog(monkeypatch):
    calls = Calls()
    for name, m in fake_nidaqmx(calls, missed_at={3}).items():
        monkeypatch.setitem(sys.modules, name, m)
    rig = load_rig("festo-slt20")  # AI and AO on the one NI card
    drv = make_driver("recipe", rig)
    assert drv.name == "nidaqmx"
    drv.open()
    cycles = _cycle(drv, 5)
    n = calls.names()
    # configure: AI channels with the recipe's ranges, AO safe before anything runs, watchdog to the safe voltage
    assert ("add_ai_voltage_chan", "pneumactl-ai", "Dev1/ai0", -10.0, 10.0) in calls
    assert sum(1 for c in calls if c[0] == "add_ai_voltage_chan") == len(rig.sensors)
    assert ("add_ao_voltage_chan", "pneumactl-ao", "Dev1/ao0", 0.0, 10.0) in calls
    assert calls[n.index("write")] == ("write", "pneumactl-ao", [5.0])
    assert ("WatchdogTask", "Dev1", 0.05) in calls
    assert ("cfg_watchdog_ao_expir_states", [("Dev1/ao0", 5.0, "VOLTAGE")]) in calls
    assert n.index("write") < n.index("WatchdogTask") < n.index("cfg_samp_clk_timing")
    # activate: hardware-timed single point at the control rate, then the watchdog
    assert ("cfg_samp_clk_timing", "pneumactl-ai", 1000.0, sys.modules["nidaqmx.constants"].AcquisitionType.HW_TIMED_SINGLE_POINT) in calls
    assert n.index("cfg_samp_clk_timing") < n.index("start") < n.index("watchdog.start")
    # each cycle: wait for the sample clock, read, write, feed the watchdog
    loop = n[n.index("watchdog.start") + 1:]
    assert loop[:4] == ["wait_for_next_sample_clock", "read", "write", "watchdog.reset_timer"]
    assert [c.late for c, _ in cycles] == [False, False, True, True, False]  # DAQmx's missed clock; a skipped count
    assert [c.missed for c, _ in cycles] == [0, 0, 0, 1, 0]
    assert [round(c.t_s, 6) for c, _ in cycles] == [0.0, 0.001, 0.002, 0.004, 0.005]
    assert np.allclose(cycles[0][1], [5.0, 2.0, 2.0, 5.0][:len(rig.sensors)][:3])
    # close: safe voltage written, then every task closed
    tail = calls[-4:]
    assert tail[0] == ("write", "pneumactl-ao", [5.0])
    assert [c[0] for c in tail[1:]] == ["watchdog.close", "close", "close"]


def test_nidaqmx_missing_package_is_hardware_unavailable(monkeypatch):
    monkeypatch.setitem(sys.modules, "nidaqmx", None)
    drv = make_driver("nidaqmx", load_rig("festo-slt20"))
    with pytest.raises(HardwareUnavailable, match=r"pip install 'pneumactl\[ni\]'") as info:
        drv.open()
    assert info.value.exit_code == 69


# --- uldaq ----------------------------------------------------------------------


def fake_uldaq(calls: Calls, n_devices=1):
    mod = types.ModuleType("uldaq")

    class E(enum.Enum):
        ANY = 1
        SINGLE_ENDED = 2
        BIP10VOLTS = 3
        UNI10VOLTS = 4
        DEFAULT = 5

    mod.InterfaceType = mod.AiInputMode = mod.Range = mod.AOutFlag = mod.AInFlag = E

    class AO:
        def a_out(self, channel, rng, flag, value):
            calls.append(("a_out", channel, rng.name, value))

    class AI:
        def a_in(self, channel, mode, rng, flag):
            calls.append(("a_in", channel))
            return 5.0

    class DaqDevice:
        def __init__(self, descriptor):
            calls.append(("DaqDevice", descriptor))

        def connect(self):
            calls.append(("connect",))

        def get_ao_device(self):
            return AO()

        def get_ai_device(self):
            return AI()

        def disconnect(self):
            calls.append(("disconnect",))

        def release(self):
            calls.append(("release",))

    mod.DaqDevice = DaqDevice
    mod.get_daq_device_inventory = lambda interface: [f"device{i}" for i in range(n_devices)]
    return mod


def test_composite_ni_inputs_and_mcc_outputs_as_on_the_chapter_2_rig(monkeypatch):
    calls = Calls()
    for name, m in fake_nidaqmx(calls).items():
        monkeypatch.setitem(sys.modules, name, m)
    monkeypatch.setitem(sys.modules, "uldaq", fake_uldaq(calls))
    rig = load_rig("festo-slt16")  # PCI-6031E in, PCIM-DDA06/16 out (ch. II §5)
    drv = make_driver("recipe", rig)
    assert drv.name == "nidaqmx+uldaq"
    drv.open()
    n = calls.names()
    assert n.index("connect") < n.index("Task")  # outputs opened (and made safe) before the inputs
    assert calls[n.index("a_out")] == ("a_out", 0, "UNI10VOLTS", 5.0)
    _cycle(drv, 3, command=7.5)
    assert ("a_out", 0, "UNI10VOLTS", 7.5) in calls
    assert "WatchdogTask" not in n  # no NI analog outputs, so no NI watchdog
    tail = calls.names()[-6:]
    assert calls[calls.names().index("disconnect") - 1] == ("a_out", 0, "UNI10VOLTS", 5.0)
    assert "release" in tail and "close" in tail


def test_uldaq_board_not_found(monkeypatch):
    monkeypatch.setitem(sys.modules, "uldaq", fake_uldaq(Calls(), n_devices=0))
    from pneumactl.hw.uldaq_driver import UldaqDriver

    rig = load_rig("festo-slt16")
    with pytest.raises(HardwareUnavailable, match="board 0 not found"):
        UldaqDriver(rig, (), ("main",), paced=False).open()


# --- labjack --------------------------------------------------------------------


def fake_labjack(calls: Calls, skipped_at: set[int] = frozenset()):
    pkg = types.ModuleType("labjack")
    ljm = types.ModuleType("labjack.ljm")
    state = {"i": 0}

    def openS(t, c, i):
        calls.append(("openS", t, c, i))
        return 7

    def startInterval(handle, us):
        calls.append(("startInterval", handle, us))

    def waitForNextInterval(handle):
        state["i"] += 1
        calls.append(("waitForNextInterval", handle))
        return 2 if state["i"] in skipped_at else 0

    def eReadNames(h, n, names):
        calls.append(("eReadNames", h, n, list(names)))
        return [5.0] * n

    def eWriteNames(h, n, names, values):
        calls.append(("eWriteNames", h, n, list(names), list(values)))

    ljm.openS, ljm.startInterval, ljm.waitForNextInterval = openS, startInterval, waitForNextInterval
    ljm.eReadNames, ljm.eWriteNames = eReadNames, eWriteNames
    ljm.cleanInterval = lambda handle: calls.append(("cleanInterval", handle))
    ljm.close = lambda h: calls.append(("close", h))
    pkg.ljm = ljm
    return pkg


def test_labjack_call_sequence_and_interval_pacing(monkeypatch, tmp_path):
    calls = Calls()
    monkeypatch.setitem(sys.modules, "labjack", fake_labjack(calls, skipped_at={2}))
    from pneumactl.rig.recipe import recipes_dir

    text = (recipes_dir() / "rigs" / "festo-slt16.toml").read_text()
    for old, new in (('"Dev1/ai0"', '"AIN0"'), ('"Dev1/ai1"', '"AIN1"'), ('"Dev1/ai2"', '"AIN2"'),
                     ('channel = "board0/ao0"', 'channel = "DAC0"')):
        text = text.replace(old, new)
    p = tmp_path / "lj.toml"
    p.write_text(text)
    rig = load_rig(p)
    drv = make_driver("labjack", rig)
    drv.open()
    cycles = _cycle(drv, 3, command=6.5)
    n = calls.names()
    assert calls[0] == ("openS", "ANY", "ANY", "ANY")
    assert calls[1] == ("eWriteNames", 7, 1, ["DAC0"], [5.0])  # safe at open
    assert ("startInterval", 1, 1000) in calls
    assert ("eReadNames", 7, 3, ["AIN0", "AIN1", "AIN2"]) in calls
    assert ("eWriteNames", 7, 1, ["DAC0"], [6.5]) in calls
    assert [c.missed for c, _ in cycles] == [0, 2, 0] and cycles[1][0].late
    assert calls[-3:] == [("eWriteNames", 7, 1, ["DAC0"], [5.0]), ("cleanInterval", 1), ("close", 7)]


def test_labjack_drives_solenoid_lines(monkeypatch):
    calls = Calls()
    monkeypatch.setitem(sys.modules, "labjack", fake_labjack(calls))
    from pneumactl.physics.valves import SolenoidState

    rig = load_rig("bimba-hopper")
    drv = make_driver("labjack", rig)
    drv.open()
    assert calls[1] == ("eWriteNames", 7, 4, ["Dev1/port0/line0", "Dev1/port0/line1", "Dev1/port0/line2",
                                               "Dev1/port0/line3"], [0.0, 1.0, 0.0, 1.0])  # both exhaust: safe
    drv.write([int(SolenoidState.CHARGE), int(SolenoidState.SEAL)])
    assert calls[-1][4] == [1.0, 0.0, 0.0, 0.0]

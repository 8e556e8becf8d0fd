"""The vendor adapters against the vendors' own packages (nidaqmx, labjack-ljm, uldaq),
with only the native layer underneath replaced (tests/vendor_devices.py).  Each test
says what the real device would do and checks the adapter's answer."""

import sys

import numpy as np
import pytest
from vendor_devices import LjmLibrary, NiBoard, UlLibrary, import_uldaq_with, restore_uldaq, uldaq_modules

from pneumactl.errors import UsageError
from pneumactl.hw.base import HardwareUnavailable
from pneumactl.hw.factory import make_driver
from pneumactl.physics.valves import SolenoidState
from pneumactl.rig.recipe import load_rig, recipes_dir

pytestmark = pytest.mark.realtime  # live runs on the wall clock: alone under xdist (conftest.py)


@pytest.fixture(autouse=True)
def _uldaq_imported_over_a_stand_in_is_forgotten():
    saved = uldaq_modules()
    yield
    restore_uldaq(saved)


def _cycles(drv, n, command):
    drv.start(1e-3)
    out = []
    for _ in range(n):
        c = drv.wait()
        out.append((c, drv.read()))
        drv.write(command)
    return out


def _rig_with(tmp_path, name, replacements):
    text = (recipes_dir() / "rigs" / f"{name}.toml").read_text()
    for old, new in replacements:
        assert old in text
        text = text.replace(old, new)
    p = tmp_path / f"{name}-rewired.toml"
    p.write_text(text)
    return load_rig(p)


# --- NI-DAQmx -------------------------------------------------------------------------


def test_nidaqmx_hwtsp_reads_pace_the_loop_and_the_watchdog_guards_the_valve(monkeypatch):
    """festo-slt20 (ch. III §4): one PCI-6031E for inputs and the valve's analog output."""
    board = NiBoard(volts=[5.0, 2.0, 3.0, 4.0])
    board.install(monkeypatch)
    rig = load_rig("festo-slt20")
    drv = make_driver("nidaqmx", rig)
    drv.open()
    i = board.interp
    ai_task = next(h for h, t in board.tasks.items() if t["name"] == "pneumactl-ai")
    assert board.tasks[ai_task]["ai"] == [rig.sensors[n].channel for n in drv.inputs]  # one task, every sensor
    assert board.writes("ao")[0] == (5.0,)  # safe before the watchdog or any clock starts
    assert ("watchdog", "Dev1", 0.05) in board.log
    assert ("watchdog_ao", "Dev1/ao0", (5.0,)) in board.log
    assert drv.watchdog.startswith("hardware watchdog on Dev1")
    cycles = _cycles(drv, 4, [7.5])
    from nidaqmx.constants import AcquisitionType

    assert board.tasks[ai_task]["mode"] == AcquisitionType.HW_TIMED_SINGLE_POINT.value
    assert board.tasks[ai_task]["rate"] == 1000.0
    assert i.read_analog_f64.call_count == 4  # one native read per cycle, and it is the wait
    assert [c.t_s for c, _ in cycles] == pytest.approx([0.0, 1e-3, 2e-3, 3e-3])
    assert not any(c.late for c, _ in cycles)
    np.testing.assert_array_equal(cycles[0][1], [5.0, 2.0, 3.0, 4.0])
    assert board.writes("ao")[-1] == (7.5,)
    i.get_read_attribute_uint64.assert_not_called()  # no per-cycle property queries on time
    from nidaqmx.constants import WDTTaskAction

    actions = [e[1] for e in board.log if e[0] == "watchdog_control"]
    # cleared of an earlier run's expiry once at open (it would lock the outputs), then reset once per cycle
    assert actions == [WDTTaskAction.CLEAR_EXPIRATION.value] + [WDTTaskAction.RESET_TIMER.value] * 4
    drv.close()
    assert board.writes("ao")[-1] == (5.0,)
    assert {e[1] for e in board.log if e[0] == "clear"} >= {"pneumactl-ai", "pneumactl-ao"}


@pytest.mark.parametrize("kind", ["error", "warning"])
def test_nidaqmx_late_read_is_a_late_cycle_with_the_missed_clocks_counted(monkeypatch, kind):
    """DAQmx reports a read that came after its sample clock, two clocks late: as error -209800
    (the adapter reads once more, which waits for the next clock: a third missed clock), or as
    warning 209800 where late errors are converted (the sample is good)."""
    board = NiBoard(late={2: (kind, 209800, 2)})
    board.install(monkeypatch)
    drv = make_driver("nidaqmx", load_rig("festo-slt20"))
    drv.open()
    cycles = _cycles(drv, 4, [6.0])
    late = [c for c, _ in cycles]
    missed = 3 if kind == "error" else 2
    assert [c.late for c in late] == [False, False, True, False]
    assert late[2].missed == missed and late[2].t_s == pytest.approx((2 + missed) * 1e-3)
    assert late[3].t_s == pytest.approx((3 + missed) * 1e-3)
    assert board.interp.read_analog_f64.call_count == (5 if kind == "error" else 4)
    assert board.interp.get_read_attribute_uint64.call_count == 1  # asked only for the late cycle
    assert np.isfinite(cycles[2][1]).all()  # a sample on the clock, either way
    drv.close()


def test_nidaqmx_late_twice_in_a_row_holds_the_last_sample_and_is_late(monkeypatch):
    """Two late reads in a row leave the cycle without a new sample: it is a late cycle (the
    late-streak interlock judges it), not a sensor dropout, so the last good sample is held."""
    board = NiBoard(late={1: ("error", 209800, 0), 2: ("error", 209800, 0)})
    board.install(monkeypatch)
    drv = make_driver("nidaqmx", load_rig("festo-slt20"))
    drv.open()
    cycles = _cycles(drv, 2, [6.0])
    assert cycles[1][0].late
    np.testing.assert_array_equal(cycles[1][1], cycles[0][1])
    drv.close()


def test_nidaqmx_only_the_late_warnings_daqmx_has_count_as_late(monkeypatch):
    """+209800 and +209802 are DAQmx's late warnings; 209803 exists only as an error (-209803),
    so a warning with that number is some other warning, passed on, not a late cycle."""
    board = NiBoard(late={1: ("warning", 209803, 0)})
    board.install(monkeypatch)
    drv = make_driver("nidaqmx", load_rig("festo-slt20"))
    drv.open()
    with pytest.warns(Warning):
        cycles = _cycles(drv, 3, [6.0])
    assert not any(c.late for c, _ in cycles)
    drv.close()


def test_nidaqmx_other_read_error_is_a_driver_fault(monkeypatch):
    from pneumactl.hw.base import DriverFault

    board = NiBoard(late={1: ("error", 200279, 0)})  # -200279: samples no longer available
    board.install(monkeypatch)
    drv = make_driver("nidaqmx", load_rig("festo-slt20"))
    drv.open()
    with pytest.raises(DriverFault, match="NI-DAQmx"):
        _cycles(drv, 3, [6.0])
    drv.close()
    assert board.writes("ao")[-1] == (5.0,)


def test_nidaqmx_solenoids_one_channel_per_line(monkeypatch, tmp_path):
    """The hopper of ch. IV §6: two 3-position solenoids, four DO lines on the PCI-6031E."""
    from nidaqmx.constants import LineGrouping

    board = NiBoard()
    board.install(monkeypatch)
    drv = make_driver("nidaqmx", load_rig("bimba-hopper"))
    drv.open()
    do_task = next(t for t in board.tasks.values() if t["name"] == "pneumactl-do")
    assert do_task["do"] == [(f"Dev1/port0/line{k}", LineGrouping.CHAN_PER_LINE.value) for k in range(4)]
    assert board.writes("do")[0] == (False, True, False, True)  # both valves exhaust: the recipe's safe state
    low, high = 10214, 10192  # nidaqmx.constants.Level
    assert ("watchdog_do", "Dev1/port0/line0:3",  # nidaqmx flattens the four lines
            (low, high, low, high)) in board.log
    _cycles(drv, 2, [int(SolenoidState.CHARGE), int(SolenoidState.SEAL)])
    assert board.writes("do")[-1] == (True, False, False, False)
    drv.close()
    assert board.writes("do")[-1] == (False, True, False, True)


def test_nidaqmx_device_without_watchdog_runs_and_says_so(monkeypatch):
    board = NiBoard(watchdog=False)
    board.install(monkeypatch)
    drv = make_driver("nidaqmx", load_rig("festo-slt20"))
    drv.open()
    assert drv.watchdog.startswith("none: Dev1 refused a watchdog")
    _cycles(drv, 2, [6.0])
    board.interp.control_watchdog_task.assert_not_called()
    drv.close()
    assert board.writes("ao")[-1] == (5.0,)


def test_nidaqmx_open_fails_half_way_and_the_real_error_is_reported(monkeypatch):
    """The AO task is made, then the AI channel is refused (wrong device): close() must not hide it."""
    from nidaqmx.errors import DaqError

    board = NiBoard()
    board.install(monkeypatch)
    board.interp.create_ai_voltage_chan.side_effect = DaqError("Device identifier is invalid.", -200220)
    drv = make_driver("nidaqmx", load_rig("festo-slt20"))
    with pytest.raises(HardwareUnavailable, match="Device identifier is invalid") as info:
        drv.open()
    assert info.value.exit_code == 69
    drv.close()  # idempotent after a failed open


def test_nidaqmx_runtime_absent_is_exit_69(monkeypatch):
    NiBoard(present=False).install(monkeypatch)
    with pytest.raises(HardwareUnavailable, match="Could not find an installation of NI-DAQmx") as info:
        make_driver("nidaqmx", load_rig("festo-slt20")).open()
    assert info.value.exit_code == 69


def test_nidaqmx_package_missing_is_exit_69(monkeypatch):
    monkeypatch.setitem(sys.modules, "nidaqmx", None)
    with pytest.raises(HardwareUnavailable, match=r"pip install 'pneumactl\[ni\]'") as info:
        make_driver("nidaqmx", load_rig("festo-slt20")).open()
    assert info.value.exit_code == 69


def test_nidaqmx_adapter_calling_a_method_the_package_lacks_fails(monkeypatch):
    """The old adapter's `Task.wait_for_next_sample_clock` does not exist in nidaqmx: with the
    real package under the test, such a call is an AttributeError, not a green test."""
    import nidaqmx

    board = NiBoard()
    board.install(monkeypatch)
    task = nidaqmx.Task("probe")
    assert not hasattr(task, "wait_for_next_sample_clock")
    with pytest.raises(AttributeError):
        board.interp.wait_for_next_sample_clock(task._handle, 1.0)  # nor does its interpreter


# --- the chapter II rig: NI inputs, Measurement Computing outputs ------------------------


def test_composite_ni_inputs_and_mcc_outputs_as_on_the_chapter_2_rig(monkeypatch):
    board, lib = NiBoard(volts=[5.0, 2.0, 3.0]), UlLibrary()
    board.install(monkeypatch)
    import_uldaq_with(lib, monkeypatch)
    drv = make_driver("recipe", load_rig("festo-slt16"))  # PCI-6031E in, PCIM-DDA06/16 out (ch. II §5)
    assert drv.name == "nidaqmx+uldaq"
    drv.open()
    assert lib.writes()[0] == (0, 1005, 5.0)  # valve closed on the 0-10 V range before any input opens
    assert drv.watchdog.startswith("none: uldaq")
    _cycles(drv, 3, [7.5])
    assert lib.writes()[-1] == (0, 1005, 7.5)
    board.interp.create_watchdog_timer_task_ex.assert_not_called()  # no NI outputs to guard
    drv.close()
    assert lib.writes()[-1] == (0, 1005, 5.0)
    assert [c[0] for c in lib.calls[-2:]] == ["DisconnectDaqDevice", "ReleaseDaqDevice"]


# --- uldaq ------------------------------------------------------------------------------


def test_uldaq_board_not_found(monkeypatch):
    import_uldaq_with(UlLibrary(devices=0), monkeypatch)
    from pneumactl.hw.uldaq_driver import UldaqDriver

    with pytest.raises(HardwareUnavailable, match="board 0 not found"):
        UldaqDriver(load_rig("festo-slt16"), (), ("main",), paced=False).open()


def test_uldaq_board_without_analog_outputs_is_exit_69(monkeypatch):
    """get_ao_device() returns None on a board without that subsystem."""
    lib = UlLibrary(has_ao=False)
    import_uldaq_with(lib, monkeypatch)
    from pneumactl.hw.uldaq_driver import UldaqDriver

    with pytest.raises(HardwareUnavailable, match="has no analog outputs") as info:
        UldaqDriver(load_rig("festo-slt16"), (), ("main",), paced=False).open()
    assert info.value.exit_code == 69
    assert lib.calls[-1] == ("ReleaseDaqDevice",)


def test_uldaq_picks_a_range_the_board_has(monkeypatch, tmp_path):
    """Inputs on the board's narrowest range covering the sensor (+-10 V here), outputs on 0-10 V;
    a board offering only +-5 V cannot serve a 0-10 V valve."""
    rig = _rig_with(tmp_path, "festo-slt16", [('"Dev1/ai0"', '"board0/ai0"'), ('"Dev1/ai1"', '"board0/ai1"'),
                                              ('"Dev1/ai2"', '"board0/ai2"')])
    lib = UlLibrary(volts=4.0)
    import_uldaq_with(lib, monkeypatch)
    drv = make_driver("uldaq", rig)
    drv.open()
    cycles = _cycles(drv, 2, [6.0])
    np.testing.assert_array_equal(cycles[0][1], [4.0, 4.0, 4.0])
    assert {c[2] for c in lib.calls if c[0] == "AIn"} == {5}  # BIP10VOLTS
    drv.close()
    import_uldaq_with(UlLibrary(ao_ranges=(6,)), monkeypatch)
    with pytest.raises(HardwareUnavailable, match="no output range"):
        make_driver("uldaq", rig).open()


def test_uldaq_drives_solenoid_coils_on_digital_lines(monkeypatch, tmp_path):
    """The hopper's two solenoids on a Measurement Computing board: each coil a bit, its port set
    to output (a bitwise port bit by bit), the safe state (both exhaust) on open and close."""
    wiring = [(f'"Dev1/port0/line{k}"', f'"board0/port{k // 2}/line{k % 2 + 4}"') for k in range(4)]
    rig = _rig_with(tmp_path, "bimba-hopper", wiring + [(f'"Dev1/ai{k}"', f'"board0/ai{k}"') for k in range(4)]
                    + [('"nidaqmx"', '"uldaq"')])
    lib = UlLibrary()
    import_uldaq_with(lib, monkeypatch)
    drv = make_driver("uldaq", rig)
    drv.open()
    from vendor_devices import FIRSTPORTA, FIRSTPORTB

    config = [c for c in lib.calls if c[0].startswith("DConfig")]
    assert config == [("DConfigPort", FIRSTPORTA, 2), ("DConfigBit", FIRSTPORTB, 4, 2), ("DConfigBit", FIRSTPORTB, 5, 2)]
    bits = lambda: {(c[1], c[2]): c[3] for c in lib.calls if c[0] == "DBitOut"}  # noqa: E731 (the last write)
    # valve a: charge A4, exhaust A5; valve b: charge B4, exhaust B5 -- both exhaust when safe
    assert bits() == {(FIRSTPORTA, 4): 0, (FIRSTPORTA, 5): 1, (FIRSTPORTB, 4): 0, (FIRSTPORTB, 5): 1}
    drv.write([SolenoidState.CHARGE, SolenoidState.SEAL])
    assert bits() == {(FIRSTPORTA, 4): 1, (FIRSTPORTA, 5): 0, (FIRSTPORTB, 4): 0, (FIRSTPORTB, 5): 0}
    drv.close()
    assert bits() == {(FIRSTPORTA, 4): 0, (FIRSTPORTA, 5): 1, (FIRSTPORTB, 4): 0, (FIRSTPORTB, 5): 1}


def test_uldaq_board_without_digital_io_or_with_too_few_bits_is_exit_69(monkeypatch, tmp_path):
    wiring = [(f'"Dev1/port0/line{k}"', f'"board0/port0/line{k}"') for k in range(4)]
    rig = _rig_with(tmp_path, "bimba-hopper", wiring + [(f'"Dev1/ai{k}"', f'"board0/ai{k}"') for k in range(4)]
                    + [('"nidaqmx"', '"uldaq"')])
    import_uldaq_with(UlLibrary(has_dio=False), monkeypatch)
    with pytest.raises(HardwareUnavailable, match="no digital I/O") as info:
        make_driver("uldaq", rig).open()
    assert info.value.exit_code == 69
    from vendor_devices import FIRSTPORTA, PORT_IO

    import_uldaq_with(UlLibrary(dio_ports=((FIRSTPORTA, PORT_IO, 2),)), monkeypatch)
    with pytest.raises(HardwareUnavailable, match="board0/port0/line2 does not exist"):
        make_driver("uldaq", rig).open()


# --- LabJack LJM ------------------------------------------------------------------------


def _labjack_slt16(tmp_path):
    return _rig_with(tmp_path, "festo-slt16", [('"Dev1/ai0"', '"AIN0"'), ('"Dev1/ai1"', '"AIN1"'),
                                               ('"Dev1/ai2"', '"AIN2"'), ('channel = "board0/ao0"', 'channel = "DAC0"'),
                                               ('driver = "uldaq"', 'driver = "labjack"'),
                                               ('driver = "nidaqmx"', 'driver = "labjack"')])


def test_labjack_interval_pacing_reads_and_writes_through_ljm(monkeypatch, tmp_path):
    lib = LjmLibrary(skip_at={1: 2})  # the second wait finds two intervals skipped
    lib.install(monkeypatch)
    drv = make_driver("labjack", _labjack_slt16(tmp_path))
    drv.open()
    assert lib.calls[0] == ("OpenS", b"ANY", b"ANY", b"ANY")
    assert lib.writes()[0] == (["DAC0"], [5.0])  # safe at open
    cycles = _cycles(drv, 4, [6.5])
    assert ("StartInterval", 1, 1000) in lib.calls
    assert ("eReadNames", ["AIN0", "AIN1", "AIN2"]) in lib.calls
    np.testing.assert_array_equal(cycles[0][1], [1.0, 2.0, 3.0])
    assert [c.missed for c, _ in cycles] == [0, 0, 2, 0] and cycles[2][0].late
    assert cycles[3][0].t_s == pytest.approx(5e-3)
    drv.close()
    assert lib.calls[-3:] == [("eWriteNames", ["DAC0"], [5.0]), ("CleanInterval", 1), ("Close", 7)]


def test_labjack_drives_solenoid_lines(monkeypatch, tmp_path):
    rig = _rig_with(tmp_path, "bimba-hopper", [(f'"Dev1/port0/line{k}"', f'"FIO{k}"') for k in range(4)]
                    + [(f'"Dev1/ai{k}"', f'"AIN{k}"') for k in range(4)] + [('"nidaqmx"', '"labjack"')])
    lib = LjmLibrary()
    lib.install(monkeypatch)
    drv = make_driver("labjack", rig)
    drv.open()
    assert lib.writes()[0] == (["FIO0", "FIO1", "FIO2", "FIO3"], [0.0, 1.0, 0.0, 1.0])  # both exhaust: safe
    drv.write([int(SolenoidState.CHARGE), int(SolenoidState.SEAL)])
    assert lib.writes()[-1] == (["FIO0", "FIO1", "FIO2", "FIO3"], [1.0, 0.0, 0.0, 0.0])
    drv.close()


def test_labjack_refuses_ni_channel_names(monkeypatch):
    """--driver labjack on a rig wired for NI: the recipe key is named, nothing reaches LJM."""
    lib = LjmLibrary()
    lib.install(monkeypatch)
    with pytest.raises(UsageError, match=r"sensors\.\w+\.channel: 'Dev1/ai\d' is not an analog input") as info:
        make_driver("labjack", load_rig("bimba-hopper")).open()
    assert info.value.exit_code == 2
    assert lib.calls == []


def test_labjack_library_absent_is_exit_69(monkeypatch, tmp_path):
    import labjack.ljm.ljm as ljm_mod

    monkeypatch.setattr(ljm_mod, "_staticLib", None)  # what ljm leaves when libLabJackM.so will not load
    with pytest.raises(HardwareUnavailable, match="LabJack LJM") as info:
        make_driver("labjack", _labjack_slt16(tmp_path)).open()  # a rig wired for it: the library is looked for
    assert info.value.exit_code == 69


def test_labjack_no_device_is_exit_69(monkeypatch, tmp_path):
    LjmLibrary(devices=0).install(monkeypatch)
    with pytest.raises(HardwareUnavailable, match="cannot open a device"):
        make_driver("labjack", _labjack_slt16(tmp_path)).open()


# --- channel names at recipe load ---------------------------------------------------------


@pytest.mark.parametrize("old,new,key", [
    ('channel = "Dev1/ai0"', 'channel = "ai0"', "sensors.position.channel"),
    ('channel = "board0/ao0"', 'channel = "Dev1/ao0"', "valve[0].channel"),
])
def test_a_channel_not_named_as_its_driver_names_it_is_exit_65(tmp_path, old, new, key):
    from pneumactl.errors import RecipeError

    with pytest.raises(RecipeError) as info:
        _rig_with(tmp_path, "festo-slt16", [(old, new)])
    assert info.value.key == key and info.value.exit_code == 65


def test_nidaqmx_watchdog_states_refused_for_a_port_are_reported_not_fatal(monkeypatch):
    """bimba-hopper's LOW/HIGH/LOW/HIGH safe lines share one port, which some devices refuse as
    watchdog expiration states (-200665): the run opens, and says the lines are unguarded."""
    board = NiBoard(do_states_refused=True)
    board.install(monkeypatch)
    drv = make_driver("nidaqmx", load_rig("bimba-hopper"))
    drv.open()
    assert drv.watchdog.startswith("none: Dev1 refused the expiration states of its digital lines (-200665")
    assert board.writes("do")[0] == (False, True, False, True)  # safe all the same
    drv.close()


def test_rigs_check_on_a_device_that_refuses_the_sample_clock_is_one_line_exit_69(monkeypatch, runner, app):
    board = NiBoard(clock_refused=True)
    board.install(monkeypatch)
    result = runner.invoke(app, ["rigs", "check", "festo-slt20", "--driver", "nidaqmx"])
    assert result.exit_code == 69, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "refuses hardware-timed single-point sampling at 1000 Hz" in lines[0]
    assert board.outputs["Dev1/ao0"] == 5.0  # closed cleanly, valve safe


def test_uldaq_errors_reach_the_adapter_as_ulexception(monkeypatch):
    """The stand-in's error messages take uldaq's c_uint code (ul_exception.py), so a refused call
    is the package's own ULException, which the adapter turns into a one-line fault."""
    from pneumactl.hw.base import DeviceLost

    lib = UlLibrary(unplug_at=2)
    import_uldaq_with(lib, monkeypatch)
    drv = make_driver("recipe", load_rig("festo-slt16")).o  # the PCIM-DDA06/16 alone
    drv.open()
    drv.start(1e-3)
    drv.write([6.0])
    with pytest.raises(DeviceLost, match="Device not connected or connection lost") as info:
        drv.write([6.0])
    assert info.value.exit_code == 69
    outcome = drv.safe()
    assert not outcome.ok and "write refused by board0" in outcome.refused[0] and outcome.device_lost
    assert any(c == ("refused_unplugged", "ulAOut") for c in lib.calls)  # the fault came from the library
    drv.close()

"""`pneumactl rigs check`: the preflight on the sim driver for every shipped rig, on the
NI adapter over a stand-in board, and on a machine without the vendors' runtimes."""

import json

import pytest
from vendor_devices import NiBoard

from pneumactl.rig.recipe import list_names, load_rig

pytestmark = pytest.mark.realtime  # live runs on the wall clock: alone under xdist (conftest.py)


@pytest.mark.parametrize("rig", list_names("rigs"))
def test_rigs_check_on_the_sim_driver_for_every_shipped_rig(runner, app, rig):
    table = runner.invoke(app, ["rigs", "check", rig])
    assert table.exit_code == 0, table.output
    assert "safe state written" in table.stdout and "output watchdog" in table.stdout
    out = runner.invoke(app, ["rigs", "check", rig, "--json"])
    assert out.exit_code == 0
    data = json.loads(out.stdout)
    assert data["ok"] and data["driver"] == "sim"
    assert {s["name"] for s in data["sensors"]} == set(load_rig(rig).sensors)
    assert all(s["in_range"] for s in data["sensors"])
    assert data["timed_cycles"] == 200 and data["achievable_rate_hz"] > 0
    assert data["watchdog_present"] is False


def test_rigs_check_through_the_ni_adapter(runner, app, monkeypatch):
    """festo-slt20 on its PCI-6031E: sensors read at mid-scale, the valve written its 5 V, the watchdog found."""
    board = NiBoard(volts=[5.0, 2.0, 3.0, 4.0])
    board.install(monkeypatch)
    out = runner.invoke(app, ["rigs", "check", "festo-slt20", "--driver", "nidaqmx", "--json"])
    assert out.exit_code == 0, out.output
    data = json.loads(out.stdout)
    assert data["watchdog_present"] and data["valves_safe"] == [{"name": "main", "channel": "Dev1/ao0", "safe": "5 V"}]
    assert set(board.writes("ao")) == {(5.0,)}  # only ever the safe value
    assert {e[1] for e in board.log if e[0] == "clear"} >= {"pneumactl-ai", "pneumactl-ao"}  # closed cleanly


def test_rigs_check_sensor_outside_its_range_is_exit_1(runner, app, monkeypatch):
    board = NiBoard(volts=[5.0, 2.0, 3.0, 11.5])  # one transducer beyond its 0-10 V output: a broken wire
    board.install(monkeypatch)
    out = runner.invoke(app, ["rigs", "check", "festo-slt20", "--driver", "nidaqmx"])
    assert out.exit_code == 1 and "outside their output range" in out.stderr


@pytest.mark.parametrize("driver, text", [("nidaqmx", "NI-DAQmx"), ("labjack", "LabJack LJM"),
                                          ("uldaq", "uldaq"), ("recipe", "uldaq")])
def test_rigs_check_and_run_without_the_vendor_runtime_are_exit_69(runner, app, tmp_path, driver, text):
    """This machine has the vendors' Python packages (the test extra) but none of their native runtimes.
    The rig is festo-slt16 wired for that vendor alone (as shipped it is NI in, Measurement Computing
    out, which a single vendor's driver refuses first: exit 2)."""
    from test_faults import RIGS, _rewired

    rig = "festo-slt16" if driver == "recipe" else str(_rewired(tmp_path, driver, RIGS[driver]))
    for args in (["rigs", "check", rig, "--driver", driver],
                 ["run", "mrac", "--rig", rig, "--driver", driver, "-o", str(tmp_path / f"{driver}.mcap")]):
        out = runner.invoke(app, args)
        assert out.exit_code == 69, out.output
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and text in lines[0] and "internal error" not in lines[0]
    assert not (tmp_path / f"{driver}.mcap").exists()

"""Issue 22's `valve` (null offset) and `sensor` (offsets) groups: what the simulated rig does
with a valve whose spool is not centred at its null voltage and with sensors whose calibration
is off, and that `identify` recovers both from logs. The truth is set by the test."""

import numpy as np
import pytest

from pneumactl.rig.recipe import load_rig
from pneumactl.sim.run import run_simulation
from pneumactl.sim.scenario import load_scenario

OFFSETS = ["simulated_plant.valve_null_offset_mv=30", "simulated_plant.sensor_offset_p_a_kpa=2.5",
           "simulated_plant.sensor_offset_p_b_kpa=-1.5"]


@pytest.mark.parametrize("table", ["catalogue", None])
def test_a_null_offset_moves_the_zero_of_the_plants_area(table):
    """The plant's spool passes no flow at null + offset (the catalogue valve and festo-slt16's
    measured Table 2-2 flow alike), and its area map is the recipe's moved by the offset."""
    from pneumactl.plant.valve_set import plant_area_table

    extra = [f'simulated_plant.valve_characteristic="{table}"'] if table else []
    plain, shifted = load_rig("festo-slt16", extra), load_rig("festo-slt16", [*extra, OFFSETS[0]])
    vb = plain.valves[0]
    u, a0 = plant_area_table(plain, vb)
    _, a1 = plant_area_table(shifted, vb)
    null = vb.valve.null_voltage_v
    assert abs(np.interp(null + 0.030, u, a1)) < 1e-3 * np.max(np.abs(a1))
    assert abs(np.interp(null, u, a0)) < 1e-3 * np.max(np.abs(a0))
    inside = (u > vb.valve.min_voltage_v + 0.1) & (u < vb.valve.max_voltage_v - 0.1)
    assert np.allclose(a1[inside], np.interp(u[inside] - 0.030, u, a0), atol=1e-3 * np.max(np.abs(a0)))


def test_an_offset_sensor_reads_the_truth_plus_its_offset(tmp_path):
    """The simulated transducer reads truth + offset (the driver's calibration does not know it):
    /rig/state less /sim/truth is the offset, to the sensor's noise, on P_a and P_b."""
    from pneumactl.log.reader import read_log

    rig = load_rig("festo-slt16", OFFSETS[1:])
    path = tmp_path / "offset.mcap"
    assert run_simulation(load_scenario("step-60mm", ["scenario.duration_s=0.5"]), rig, path, keep=False).exit_status == "success"
    log = read_log(path)
    state, truth = log.channels["/rig/state"], log.channels["/sim/truth"]
    n = min(len(state.rows), len(truth.rows))
    for field, offset in (("p_a_pa", 2500.0), ("p_b_pa", -1500.0)):
        diff = state.rows[:n, state.fields.index(field)] - truth.rows[:n, truth.fields.index(field)]
        assert np.median(diff) == pytest.approx(offset, abs=100.0), field  # (noise ~ 0.1 kPa rms per sample)
    x = state.rows[:n, state.fields.index("x_m")] - truth.rows[:n, truth.fields.index("x_m")]
    assert abs(np.median(x)) < 1e-4


def test_identify_recovers_a_null_offset_and_pressure_sensor_offsets(tmp_path):
    """--fit valve,sensor from two closed-loop festo-slt16 logs, from the recipe (no offsets):
    the null within 10 % and each pressure offset within 0.25 kPa (assumed bands: the issue
    names the groups, not their bands); the position's offset, not moved, stays near zero."""
    from pneumactl.identify.fit import identify
    from pneumactl.identify.replay import load_recording

    true_rig, rig = load_rig("festo-slt16", OFFSETS), load_rig("festo-slt16")
    recs = []
    for name in ("step-60mm", "sine-1hz"):
        path = tmp_path / f"{name}.mcap"
        assert run_simulation(load_scenario(name, ["scenario.duration_s=3"]), true_rig, path, keep=False).exit_status == "success"
        recs.append(load_recording(path, rig))
    result = identify("festo-slt16", recs, ["valve", "sensor"])
    got = dict(zip(result.names, result.value))
    assert set(got) == {"valve_flow_scale", "valve_null_offset_mv", "sensor_offset_x_mm", "sensor_offset_p_a_kpa",
                        "sensor_offset_p_b_kpa"}
    assert got["valve_null_offset_mv"] == pytest.approx(30.0, rel=0.10)
    assert got["sensor_offset_p_a_kpa"] == pytest.approx(2.5, abs=0.25)
    assert got["sensor_offset_p_b_kpa"] == pytest.approx(-1.5, abs=0.25)
    assert abs(got["sensor_offset_x_mm"]) < 0.05
    assert got["valve_flow_scale"] == pytest.approx(1.0, rel=0.05)


def test_which_offsets_a_rig_and_its_logs_can_have():
    """A rig of solenoids has no null to fit; a sensor offset only for a channel the logs measure."""
    from types import SimpleNamespace

    from pneumactl.identify.fit import parameter_spec

    moving = {"x_m": np.array([0.0, 1e-3]), "p_a_pa": np.array([1e5, 2e5]), "p_b_pa": np.array([1e5, 1e5])}
    recs = [SimpleNamespace(measured=moving)]
    names = [e[0] for e in parameter_spec(load_rig("festo-slt16"), ["valve", "sensor"], recs)]
    assert names == ["valve_flow_scale", "valve_null_offset_mv", "sensor_offset_x_mm", "sensor_offset_p_a_kpa"]
    hopper = [e[0] for e in parameter_spec(load_rig("bimba-hopper"), ["valve"], recs)]
    assert hopper == ["valve_flow_scale"]


def test_plant_differences_name_the_offsets_and_undo_them():
    from pneumactl.rig.differences import law_model_overrides, plant_differences

    rig = load_rig("festo-slt16", OFFSETS)
    what = {d["what"]: d for d in plant_differences(rig)}
    assert "+30 mV" in what["valve null"]["plant"]
    assert "p_a reads +2.5 kPa" in what["sensor offsets"]["plant"]
    undone = load_rig("festo-slt16", [*OFFSETS, *law_model_overrides(rig)])
    assert undone.simulated_plant.valve_null_offset_v == 0.0
    assert all(v == 0.0 for _, v in undone.simulated_plant.sensor_offsets)

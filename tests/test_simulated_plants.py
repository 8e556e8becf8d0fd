"""Issue 21: no rig's simulated plant is its controller's model, and what the plant has beyond
the model obeys physics (the leaks conserve air across the piston, a chamber leaks down at the
ISO 6358 rate, the laws read only what they were told)."""

import json
import math

import numpy as np
import pytest
from test_plants import _integrate, _sealed  # (tests/ is on the path: its conftest.py)

from pneumactl.plant.base import build_plant
from pneumactl.rig.recipe import list_names, load_rig

RIGS = list_names("rigs")
CH_IV = [r for r in RIGS if load_rig(r).air.polytropic_index > 1.0]


def _differences(runner, app, rig):
    result = runner.invoke(app, ["rigs", "show", rig, "--json"])
    assert result.exit_code == 0, result.output
    return {d["what"]: d for d in json.loads(result.output)["simulated_plant_differences"]}


@pytest.mark.parametrize("rig", RIGS)
def test_no_rig_plant_is_its_controllers_model(runner, app, rig):
    """Read from `rigs show --json`: every rig's plant differs on friction, air and valve, and
    each ch. IV rig leaks (the paper's rig does: ch. IV §6)."""
    found = _differences(runner, app, rig)
    needed = {"friction", "air"} | ({"leakage"} if rig in CH_IV else set())
    assert needed <= set(found), f"{rig}: the plant is the law's model in {sorted(needed - set(found))}"
    assert {"valve", "spool"} & set(found), f"{rig}: the plant's valve is the law's (no measured flow, no lag)"
    for d in found.values():
        assert d["plant"] != d["law"]


def test_ch_iv_rigs_are_the_ones_with_adiabatic_laws():
    assert set(CH_IV) == {"bimba-hopper", "bimba-hopper-proportional", "bimba-oscillator"}


def _plant(rig, options):
    return _sealed(rig, 10, options)  # every valve closed: only the leaks flow


def _run(plant, seconds):
    return _integrate(plant, seconds)


def test_a_leak_across_the_piston_only_moves_air_from_a_to_b():
    """Rod fixed, isothermal, only the piston-seal leak: m_a + m_b = (P_a V_a + P_b V_b) / (R T)
    stays constant while the pressures meet (ideal gas, no other path)."""
    rig = load_rig("festo-slt20", ["simulated_plant.polytropic_index=1.0",
                                   "simulated_plant.leak_across_piston_l_s_bar=0.01"])
    plant = _plant(rig, {"fixed_rod": True, "p_a0_pa": 6e5, "p_b0_pa": 2e5})
    rows = _run(plant, 3.0)
    f = plant.truth_fields
    pa, pb = rows[:, f.index("p_a_pa")], rows[:, f.index("p_b_pa")]
    c = rig.cylinder
    stored = pa * c.v_mid_a_m3 + pb * c.v_mid_b_m3  # x = 0: the mid-stroke volumes
    assert np.max(np.abs(stored / stored[0] - 1.0)) < 1e-9
    assert pa[0] - pb[0] == pytest.approx(4e5) and 0.0 < pa[-1] - pb[-1] < 0.5e5  # it really flowed
    assert np.all(np.diff(pa) <= 0.0) and np.all(np.diff(pb) >= 0.0)


def test_a_chamber_leaks_to_atmosphere_at_the_iso_6358_choked_rate():
    """Choked (P_atm / P_a < b = 0.5): m' = -C P_a rho0 sqrt(T0 / T) (ISO 6358-1, rho0 = 1.185
    kg/m^3 at T0 = 293.15 K), so dP_a/dt = n R T m' / V_a on a fixed rod (Eq. 5, ch. II)."""
    c_leak = 0.002e-8  # 0.002 l/(s bar) in m^3/(s Pa)
    rig = load_rig("festo-slt20", ["simulated_plant.polytropic_index=1.0", "simulated_plant.leak_a_l_s_bar=0.002"])
    plant = _plant(rig, {"fixed_rod": True, "p_a0_pa": 6e5, "p_b0_pa": 3e5})
    rows = _run(plant, 0.2)
    f = plant.truth_fields
    pa, t = rows[:, f.index("p_a_pa")], rows[:, 0]
    air = rig.air
    rate = -air.gas_constant_j_kg_k * air.temperature_k / rig.cylinder.v_mid_a_m3 * c_leak * 1.185 * math.sqrt(
        293.15 / air.temperature_k)  # dP/dt = rate * P while choked: an exponential decay
    assert pa[-1] / pa[0] == pytest.approx(math.exp(rate * t[-1]), rel=2e-3)
    assert rows[-1, f.index("p_b_pa")] == pytest.approx(3e5)  # b has no leak of its own here


def test_the_leak_flow_is_continuous_through_the_critical_ratio():
    """No jump where the leak turns from choked to subsonic (the flow law's continuity)."""
    from pneumactl.plant.base import _orifice_between

    c, temp, p_atm = 1e-10, 293.0, 101325.0
    p_up = p_atm / np.linspace(0.45, 0.55, 2001)
    q = np.array([_orifice_between(p, p_atm, c, temp) for p in p_up])
    assert np.max(np.abs(np.diff(q))) < 1e-3 * np.max(q)
    assert _orifice_between(p_atm, 2e5, c, temp) == pytest.approx(-_orifice_between(2e5, p_atm, c, temp))


def test_the_laws_read_the_recipe_friction_not_the_plants():
    """A change to the plant's friction changes the plant, never what passive-force compensates
    or impedance assumes ([friction] is what the laws were told)."""
    base = load_rig("festo-slt20")
    moved = load_rig("festo-slt20", ["simulated_plant.coulomb_pos_n=9"])
    assert moved.friction == base.friction
    assert moved.plant_friction.coulomb_pos_n == 9.0 and base.plant_friction.coulomb_pos_n != 9.0
    from pneumactl.plant.cylinder import F_CPOS

    assert build_plant(moved, 5, {}).p[F_CPOS] == 9.0


def test_a_plant_friction_value_without_its_model_is_refused():
    from pneumactl.errors import RecipeError, UsageError

    with pytest.raises((RecipeError, UsageError)):
        load_rig("bimba-oscillator", ["simulated_plant.friction_model=\"law\"", "simulated_plant.bogus_n=1"])

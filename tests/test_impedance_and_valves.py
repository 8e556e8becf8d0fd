"""Ch. III Eq. (52)-(57) and the valve models (ch. II A1, ch. III Eq. 15-18, ch. IV Eq. 71)."""

import math

import numpy as np
import pytest

from pneumactl.design.impedance import chamber_setpoints, impedance_target
from pneumactl.physics.valves import SolenoidState, linearised_valve_flows
from pneumactl.rig.recipe import load_rig, load_valve


@pytest.mark.parametrize("m, b, k", [(0.5, 200, 800), (1.0, 400, 1600), (2.0, 800, 3200)])
def test_the_papers_three_impedance_sets(m, b, k):
    # ch. III A3: zeta = 5, w_n = 40 rad/s
    t = impedance_target(m, 40.0, 5.0)
    assert t.b_n_s_m == pytest.approx(b) and t.k_n_m == pytest.approx(k)


@pytest.mark.parametrize("fd", [-30.0, 0.0, 40.0])
def test_setpoints_satisfy_eq55_and_eq56(fd):
    r = load_rig("festo-slt20")
    c = r.cylinder
    s = chamber_setpoints(fd, 400e3, c.a_a_m2, c.a_b_m2, r.air.p_atm_pa)
    assert s.p_ad_pa + s.p_bd_pa == pytest.approx(400e3)  # Eq. (55)
    assert s.p_ad_pa * c.a_a_m2 - s.p_bd_pa * c.a_b_m2 - r.air.p_atm_pa * c.a_r_m2 == pytest.approx(fd)  # Eq. (56)


def test_mpye_voltage_to_area():
    v = load_valve("mpye-5-m5-010-b").valve
    assert v.area(5.0) == 0.0
    assert v.area(10.0) == pytest.approx(2 * math.pi * 1e-6)  # fully open: both 2 mm holes
    assert v.area(0.0) == pytest.approx(-2 * math.pi * 1e-6)
    assert v.area(12.0) == v.area(10.0)  # saturation
    u = np.linspace(0.0, 10.0, 101)
    a = v.area(u)
    assert np.all(np.diff(a) >= 0)
    assert np.allclose(a, -v.area(10.0 - u))  # symmetric about the null
    inner = u[(u > 0.05) & (u < 9.95)]
    assert np.allclose(v.voltage_for_area(v.area(inner)), inner, atol=1e-3)


def test_four_way_fills_one_side_and_empties_the_other():
    v = load_valve("mpye-5-m5-010-b").valve
    a = v.area(7.0)
    mdot_a, mdot_b = v.four_way_mass_flows(a, 3e5, 3e5, 7e5, 1.01325e5, 293.0)
    assert mdot_a > 0 > mdot_b
    mdot_a, mdot_b = v.four_way_mass_flows(-a, 3e5, 3e5, 7e5, 1.01325e5, 293.0)
    assert mdot_a < 0 < mdot_b


def test_solenoid_states():
    r = load_rig("bimba-hopper")
    v = r.valves[0].valve
    args = (7.01325e5, 1.01325e5, 293.0)
    assert v.mass_flow(SolenoidState.CHARGE, 3e5, *args) > 0
    assert v.mass_flow(SolenoidState.SEAL, 3e5, *args) == 0.0
    assert v.mass_flow(SolenoidState.EXHAUST, 3e5, *args) < 0
    assert r.valves[0].safe_state is SolenoidState.EXHAUST


def test_linearised_valve_eq15_to_18():
    ma, mb = linearised_valve_flows(1e-4, 3e5, 2e5, c1_kg_s_m=10.0)  # choked: Eq. (17)-(18)
    assert ma == pytest.approx(1e-3) and mb == pytest.approx(-1e-3)
    ma, mb = linearised_valve_flows(0.0, 3e5, 2e5, 10.0, 1e-9)  # Eq. (15)-(16)
    assert ma == pytest.approx(-3e-4) and mb == pytest.approx(-2e-4)

"""Eq. (5), ch. II / Eq. (41), ch. IV: a sealed chamber follows P V^r = const; Eq. (3) force."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pneumactl.physics.chamber import pressure_rate
from pneumactl.physics.cylinder import CylinderGeometry, actuator_force, end_stop_force


@pytest.mark.parametrize("r", [1.0, 1.2, 1.4])
def test_sealed_chamber_compressed_by_piston_follows_polytrope(r):
    area, v0, p0, speed = 2e-4, 1.2e-5, 2e5, 0.05  # the piston halves the volume in 0.6 s

    def volume(t):
        return v0 - area * speed * t

    def rhs(t, y):
        return [pressure_rate(y[0], volume(t), -area * speed, 0.0, r)]

    sol = solve_ivp(rhs, (0.0, 0.6), [p0], rtol=1e-11, atol=1e-6, dense_output=True)
    t = np.linspace(0.0, 0.6, 50)
    pv = sol.sol(t)[0] * volume(t) ** r
    assert np.max(np.abs(pv / pv[0] - 1.0)) < 1e-8


def test_mass_inflow_into_a_rigid_chamber_is_ideal_gas():
    # isothermal: dP/dt = R T mdot / V, i.e. P V = m R T
    dp = pressure_rate(3e5, 1e-5, 0.0, 1e-4, 1.0, temperature_k=293.0, R=287.0)
    assert dp == pytest.approx(287.0 * 293.0 * 1e-4 / 1e-5)


def test_geometry_of_the_slt16():
    c = CylinderGeometry(0.016, 0.006, 0.1, 2e-6, 2e-6)
    assert c.a_a_m2 == pytest.approx(math.pi * 0.008**2)
    assert c.a_a_m2 - c.a_b_m2 == pytest.approx(math.pi * 0.003**2)
    va, vb = c.volumes(np.array([-0.05, 0.0, 0.05]))
    assert va[0] == pytest.approx(2e-6) and vb[2] == pytest.approx(2e-6)
    assert va[1] == pytest.approx(c.v_mid_a_m3) and vb[1] == pytest.approx(c.v_mid_b_m3)
    dva, dvb = c.volume_rates(0.1)
    assert dva == pytest.approx(c.a_a_m2 * 0.1) and dvb == pytest.approx(-c.a_b_m2 * 0.1)


def test_actuator_force_eq3():
    aa, ab, patm = 2e-4, 1.7e-4, 1e5
    assert actuator_force(patm, patm, aa, ab, patm) == pytest.approx(0.0)
    assert actuator_force(3e5, 2e5, aa, ab, patm) == pytest.approx(3e5 * aa - 2e5 * ab - patm * (aa - ab))


def test_end_stops_push_back_and_never_pull():
    assert end_stop_force(0.0, 1.0, -0.05, 0.05, 1e6, 500) == 0.0
    assert end_stop_force(0.051, 0.0, -0.05, 0.05, 1e6, 500) == pytest.approx(-1000.0)
    assert end_stop_force(-0.051, 0.0, -0.05, 0.05, 1e6, 500) == pytest.approx(1000.0)
    # leaving the stop fast: the damper may not pull the piston back in
    assert end_stop_force(0.0501, -10.0, -0.05, 0.05, 1e6, 500) == 0.0

"""Ch. IV Eq. (3)-(18) and (73)-(77): conservative energy, return force and stiffness."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pneumactl.design.oscillator import OscillatorInputs, design_oscillator
from pneumactl.physics.chamber import pressure_rate
from pneumactl.physics.cylinder import actuator_force
from pneumactl.physics.energy import (
    Oscillator,
    adiabatic_pressures,
    equilibrium_pb0,
    oscillator_energy,
    pa0_for_stiffness,
    return_force,
    stiffness,
)
from pneumactl.rig.recipe import load_rig


def _hopper_oscillator(g=9.81):
    r = load_rig("bimba-hopper")
    c = r.cylinder
    return Oscillator(r.load.total_mass_kg, c.a_a_m2, c.a_b_m2, c.v_mid_a_m3, c.v_mid_b_m3, 1.4,
                      r.air.p_atm_pa, g)


def test_k_stiff_eq13_is_the_derivative_of_f_r_eq12():
    osc = _hopper_oscillator()
    for pa0 in (1.6e5, 2.5e5, 4.5e5):
        h = 1e-7
        numeric = (return_force(h, pa0, osc) - return_force(-h, pa0, osc)) / (2 * h)
        assert stiffness(pa0, osc) == pytest.approx(numeric, rel=1e-6)


def test_f_r_is_minus_the_net_force_of_sealed_chambers():
    osc = _hopper_oscillator()
    pa0 = 2.2e5
    pb0 = equilibrium_pb0(pa0, osc)
    x = np.linspace(-0.08, 0.08, 33)
    pa, pb = adiabatic_pressures(x, pa0, pb0, osc)
    net = actuator_force(pa, pb, osc.a_a_m2, osc.a_b_m2, osc.p_atm_pa) - osc.mass_kg * osc.g_m_s2  # Eq. (5)
    assert np.allclose(return_force(x, pa0, osc), -net, rtol=1e-10, atol=1e-9)
    assert return_force(0.0, pa0, osc) == pytest.approx(0.0, abs=1e-9)  # Eq. (8) equilibrium


def test_eq15_inverts_eq13():
    osc = _hopper_oscillator()
    for k in (50.0, 204.4, 1000.0):
        assert stiffness(pa0_for_stiffness(k, osc), osc) == pytest.approx(k, rel=1e-12)


@pytest.mark.parametrize("g", [9.81, 0.0], ids=["vertical-eq3", "horizontal-eq73"])
def test_energy_of_a_lossless_run_is_constant(g):
    """Integrate the sealed, adiabatic, frictionless cylinder with the pressure ODE of Eq. (41)
    and the motion of Eq. (5); the energy of Eq. (3)/(73) must not drift."""
    osc = _hopper_oscillator(g)
    pa0 = 2.5e5
    pb0 = equilibrium_pb0(pa0, osc)
    aa, ab = osc.a_a_m2, osc.a_b_m2

    def rhs(t, s):
        x, v, pa, pb = s
        va, vb = osc.v_mid_a_m3 + aa * x, osc.v_mid_b_m3 - ab * x
        acc = (actuator_force(pa, pb, aa, ab, osc.p_atm_pa) - osc.mass_kg * g) / osc.mass_kg  # Eq. (5)
        return [v, acc, pressure_rate(pa, va, aa * v, 0.0, 1.4), pressure_rate(pb, vb, -ab * v, 0.0, 1.4)]

    sol = solve_ivp(rhs, (0.0, 1.0), [0.0, 0.8, pa0, pb0], rtol=1e-11, atol=[1e-12, 1e-12, 1e-4, 1e-4],
                    dense_output=True, method="DOP853")
    t = np.linspace(0.0, 1.0, 200)
    x, v, pa, pb = sol.sol(t)
    assert np.ptp(x) > 0.05  # it really oscillates
    e = oscillator_energy(x, v, pa0, osc)
    kinetic0 = 0.5 * osc.mass_kg * 0.8**2
    assert np.max(np.abs(e - e[0])) < 1e-6 * kinetic0


def test_eq77_design_energy_of_the_horizontal_oscillator():
    """E_d of `design oscillator` against Eq. (77), ch. IV written out here."""
    r = load_rig("bimba-oscillator")
    c = r.cylinder
    pa0, xm, g, patm = 450e3, 0.040, 1.4, r.air.p_atm_pa  # ch. IV A1: P_a0 = 450 kPa, x_max = 40 mm
    aa, ab, ar, vma, vmb = c.a_a_m2, c.a_b_m2, c.a_r_m2, c.v_mid_a_m3, c.v_mid_b_m3
    ra = (vma / (vma + aa * xm)) ** g
    rb = (vmb / (vmb - ab * xm)) ** g
    eq77 = (pa0 * (vma + aa * xm) / (1 - g) * ra * ((pa0 / patm * ra) ** ((1 - g) / g) - 1)
            + (pa0 * aa - patm * ar) * (vmb - ab * xm) / (ab * (1 - g)) * rb
            * (((pa0 * aa - patm * ar) / (ab * patm) * rb) ** ((1 - g) / g) - 1)
            + patm * ar * xm)
    d = design_oscillator(OscillatorInputs(r.load.total_mass_kg, aa, ab, vma, vmb, g, patm, r.air.p_supply_pa,
                                           pa0, xm, c.stroke_m / 2))
    assert d.e_d_j == pytest.approx(eq77, rel=1e-12)
    assert d.pb0_pa == pytest.approx((pa0 * aa - patm * ar) / ab)
    assert d.warnings == []

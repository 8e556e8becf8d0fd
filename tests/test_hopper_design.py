"""Ch. IV §3: `design hop` solves Eq. (34) and follows Eq. (8), (15), (26)-(35)."""

import math
from dataclasses import replace

import pytest

from pneumactl.design.hopper import HopperInputs, design_hopper
from pneumactl.errors import UsageError
from pneumactl.rig.recipe import load_rig


def _inputs(t_hop, t_air, dead=None):
    r = load_rig("bimba-hopper")
    c = r.cylinder
    va, vb = c.v_mid_a_m3, c.v_mid_b_m3
    if dead is not None:
        va = c.a_a_m2 * c.stroke_m / 2 + dead
        vb = c.a_b_m2 * c.stroke_m / 2 + dead
    return HopperInputs(0.54, 0.05, c.a_a_m2, c.a_b_m2, va, vb, 1.4, r.air.p_atm_pa, r.air.p_supply_pa, 9.81,
                        t_hop, t_air, c.stroke_m / 2)


def eq34_rhs(t2, M, m, g, t_air):
    """Right-hand side of Eq. (34), ch. IV, written out independently of the library."""
    w = math.pi / t2
    return 2 * t2 / math.pi * math.asin(8 * (M + m) * g / (8 * (M + m) * g + M * w**2 * g * t_air**2)) + t_air + t2


@pytest.mark.parametrize("t_hop", [0.3, 0.35, 0.4, 0.45, 0.5, 0.8])
@pytest.mark.parametrize("t_air", [0.05, 0.1, 0.15, 0.2, 0.25])
def test_t2_satisfies_eq34_over_a_grid(t_hop, t_air):
    if t_air >= t_hop:
        pytest.skip("infeasible by construction")
    d = design_hopper(_inputs(t_hop, t_air))
    assert eq34_rhs(d.t2_s, 0.54, 0.05, 9.81, t_air) == pytest.approx(t_hop, abs=1e-12)
    assert 0 < d.t2_s < t_hop - t_air
    # the closed forms that follow from T2
    assert d.k_stiff_n_m == pytest.approx((math.pi / d.t2_s) ** 2 * 0.54)  # Eq. (26)
    assert d.x_t1_m == pytest.approx(0.59 * 9.81 / (0.54 * (math.pi / d.t2_s) ** 2))  # Eq. (27)
    assert d.h_m == pytest.approx(9.81 * t_air**2 / 8)  # Eq. (30)
    assert 2 * d.t1_s + t_air + d.t2_s == pytest.approx(t_hop, abs=1e-12)  # Eq. (19) with T3 = T1


def test_case_ii_design_and_its_pressures_balance():
    d = design_hopper(_inputs(0.4, 0.2))
    i = d.inputs
    assert d.xdot_t1_m_s == pytest.approx(0.2 * 9.81 / 2)  # Eq. (29)
    # Eq. (8): static balance of the housing at x = 0
    assert d.pa0_pa * i.a_a_m2 - d.pb0_pa * i.a_b_m2 - i.p_atm_pa * (i.a_a_m2 - i.a_b_m2) - 0.54 * 9.81 \
        == pytest.approx(0.0, abs=1e-9)
    assert i.p_atm_pa < d.pb0_pa < d.pa0_pa < i.p_supply_pa
    assert d.warnings == []


def test_infeasible_inputs_are_errors():
    with pytest.raises(UsageError, match="shorter than T_hop"):
        design_hopper(_inputs(0.2, 0.2))
    with pytest.raises(UsageError, match="positive"):
        design_hopper(_inputs(0.4, -0.1))


def test_no_dead_volume_needs_pb0_below_atmosphere():
    # PAPER-INDEX note: with no dead volume the 0.4 s / 0.2 s design asks for P_b0 < P_atm
    d = design_hopper(_inputs(0.4, 0.2, dead=0.0))
    assert d.pb0_pa < d.inputs.p_atm_pa
    assert any("below atmosphere" in w for w in d.warnings)


def test_motion_outside_the_stroke_warns():
    inp = replace(_inputs(0.8, 0.25), half_stroke_m=0.02)
    d = design_hopper(inp)
    assert any("x(t1)" in w for w in d.warnings)
    assert any("compresses the piston" in w for w in d.warnings)  # the stance, Eq. (14) from x(t1), x'(t1)


def test_supply_too_low_warns():
    inp = replace(_inputs(0.3, 0.1), p_supply_pa=1.5e5)
    d = design_hopper(inp)
    assert any("above the supply" in w for w in d.warnings)

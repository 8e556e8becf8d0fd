"""Table 2-1 and Eq. (35)-(36), ch. II: the flow constants and the nominal Cf."""

import math

from pneumactl.design.valve_fit import FlowConditions, NominalPoint, nominal_discharge_coefficient
from pneumactl.physics.orifice import flow_constants, unchoked_flow_factor
from pneumactl.rig.recipe import load_valve


def test_c1_c2_cr_reproduce_table_2_1():
    c1, c2, cr = flow_constants(k=1.4, R=287.0)
    assert round(c1, 6) == 0.040418
    assert round(c2, 6) == 0.156174
    assert round(cr, 3) == 0.528


def test_cm_at_the_catalogue_point_is_0_0309():
    # ch. II A1: "C_m can be calculated using the expression for unchoked flow ... C_m = 0.0309"
    assert round(float(unchoked_flow_factor(500000 / 600000)), 4) == 0.0309


def test_cf_from_catalogue_figures():
    recipe = load_valve("mpye-5-m5-010-b")
    cond = FlowConditions(recipe.nominal_p_up_pa, recipe.nominal_p_down_pa, recipe.nominal_temperature_k,
                          recipe.reference_density_kg_m3)
    nom = nominal_discharge_coefficient(recipe.valve, NominalPoint(recipe.nominal_flow_m3_s, cond))
    # ch. II A1: A_v,max = 6.28 mm^2, mdot = 0.002 kg/s, Cf = 0.2939 (with the paper's rounding)
    assert math.isclose(nom["area_max_m2"], 6.28e-6, rel_tol=1e-3)
    assert round(nom["mass_flow_kg_s"], 3) == 0.002
    assert round(nom["cf_paper_rounding"], 4) == 0.2939
    # without rounding the same figures give 0.2950: the paper's value is 0.35 % low
    assert abs(nom["cf"] - 0.2939) / 0.2939 < 0.005

"""Table 2-2, ch. II: columns 3-5 reproduced from the port geometry and Cf = 0.2939."""

import pandas as pd
import pytest
from conftest import agrees_to_sig_figs

from pneumactl.physics.orifice import psi
from pneumactl.rig.recipe import load_valve, recipes_dir

TABLE = recipes_dir() / "valves" / "mpye-5-m5-010-b_table-2-2.csv"
CF_PAPER = 0.2939  # Table 2-1
P_UP, P_DOWN, T, RHO = 600000.0, 500000.0, 293.0, 1.204  # Table 2-1, ch. II A1


def _rows():
    frame = pd.read_csv(TABLE, comment="#")
    return [tuple(r) for r in frame.itertuples(index=False)]


@pytest.mark.parametrize("row", _rows(), ids=lambda r: f"{r[0]}V")
def test_columns_3_to_5(row):
    voltage, spool_mm, area_mm2, mdot_g_s, calc_l_min, _ = row
    valve = load_valve("mpye-5-m5-010-b").valve
    # column 2 from column 1: 5 V closed ... 10 V = 2 mm
    assert agrees_to_sig_figs(float(valve.spool_position(voltage)) * 1e3, spool_mm, 3)
    area = float(valve.area_at_spool(spool_mm * 1e-3))  # column 3
    # column 4 by the package's own flow law, Eq. (35) through psi (Eq. 9), at the paper's C_f
    mdot = area * float(psi(P_UP, P_DOWN, CF_PAPER, T))
    q_l_min = mdot / RHO * 60_000.0  # column 5
    assert agrees_to_sig_figs(area * 1e6, area_mm2, 3)
    # the paper computed with C_m rounded to 0.0309 and printed three figures: 0.3 % covers both
    assert mdot * 1e3 == pytest.approx(mdot_g_s, rel=3e-3, abs=5e-5)
    assert q_l_min == pytest.approx(calc_l_min, rel=3e-3, abs=5e-3)


def test_package_flow_law_is_no_further_from_the_measurement_than_the_papers_column():
    """Eq. (35) as the package computes it (nominal C_f from the catalogue point) against Table
    2-2's measured column: the paper prints no RMS, so the bar is its own calculated column."""
    from pneumactl.design.valve_fit import FlowConditions, NominalPoint, fit_valve
    from pneumactl.rig.flow_table import load_flow_table

    recipe = load_valve("mpye-5-m5-010-b")
    cond = FlowConditions(P_UP, P_DOWN, T, RHO)
    fit = fit_valve(load_flow_table(TABLE, RHO), recipe.valve, NominalPoint(recipe.nominal_flow_m3_s, cond), cond)
    assert fit.nominal_rms_m3_s <= fit.paper_rms_m3_s

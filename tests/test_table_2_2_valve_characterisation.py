"""Table 2-2, ch. II: columns 3-5 reproduced from the port geometry and Cf = 0.2939."""

import numpy as np
import pandas as pd
import pytest

from pneumactl.physics.orifice import unchoked_flow_factor
from pneumactl.rig.recipe import load_valve, recipes_dir

from conftest import agrees_to_sig_figs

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
    # column 4 by Eq. (35) with C_m as the paper prints it (0.0309, computed here and rounded)
    c_m = round(float(unchoked_flow_factor(P_DOWN / P_UP)), 4)
    mdot = CF_PAPER * area * P_UP / np.sqrt(T) * c_m
    q_l_min = mdot / RHO * 60_000.0  # column 5
    assert agrees_to_sig_figs(area * 1e6, area_mm2, 3)
    assert agrees_to_sig_figs(mdot * 1e3, mdot_g_s, 3)
    assert agrees_to_sig_figs(q_l_min, calc_l_min, 3)


def test_paper_calculated_column_rms_against_experiment_is_2_93():
    frame = pd.read_csv(TABLE, comment="#")
    res = frame["paper_calc_flow_l_min"] - frame["measured_flow_l_min"]
    assert round(float(np.sqrt(np.mean(res**2))), 2) == 2.93

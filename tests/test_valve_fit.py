"""`pneumactl valve fit` on the shipped Table 2-2 (ch. II A1): fit target, intervals, export."""

import json

import numpy as np
import pytest

from pneumactl.rig.recipe import load_lookup, load_rig, recipes_dir

TABLE = recipes_dir() / "valves" / "mpye-5-m5-010-b_table-2-2.csv"


@pytest.fixture(scope="module")
def fit_json():
    from typer.testing import CliRunner

    from pneumactl.cli.main import app

    result = CliRunner().invoke(app, ["valve", "fit", str(TABLE), "--json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_fit_meets_the_rms_target_and_beats_the_papers_column(fit_json):
    assert fit_json["rms_residual_l_min"] <= 2.3
    assert fit_json["rms_residual_l_min"] < fit_json["nominal"]["rms_residual_l_min"]
    assert fit_json["max_residual_l_min"] < fit_json["paper_calc_max_residual_l_min"]


def test_fitted_parameters_are_physical_with_intervals(fit_json):
    cf = fit_json["fit"]["discharge_coefficient"]
    lo, hi = cf["ci95"]
    assert lo < cf["value"] < hi and 0.2 < cf["value"] < 0.4
    gain = fit_json["fit"]["spool_gain_m_v"]
    assert gain["ci95"][0] < gain["value"] < gain["ci95"][1]
    assert 0.3e-3 < gain["value"] < 0.5e-3  # near the nominal 2 mm / 5 V
    off = fit_json["fit"]["spool_offset_m"]
    assert abs(off["value"]) < 0.1e-3


def test_nominal_cf_and_iso_equivalent(fit_json):
    assert round(fit_json["nominal"]["cf_paper_rounding"], 4) == 0.2939
    iso = fit_json["iso6358"]
    assert 0.45 < iso["critical_ratio"] < 0.6  # an ideal nozzle's curve sits near b = Cr = 0.528
    assert iso["sonic_conductance_l_s_bar"] == pytest.approx(iso["sonic_conductance_m3_s_pa"] * 1e8)


def test_export_lookup_and_use_it_from_a_rig_recipe(tmp_path, runner, app):
    lookup = tmp_path / "mpye-lookup.csv"
    plot = tmp_path / "fit.png"
    result = runner.invoke(app, ["valve", "fit", str(TABLE), "--export", str(lookup), "--plot", str(plot)])
    assert result.exit_code == 0, result.output
    assert plot.stat().st_size > 10_000 and plot.read_bytes()[:4] == b"\x89PNG"
    rig_text = (recipes_dir() / "rigs" / "festo-slt16.toml").read_text()
    rig_text = rig_text.replace('safe_voltage_v = 5.0  # ch. II A1: "5 volts (fully closed)"',
                                'safe_voltage_v = 5.0  # closed\nlookup = "mpye-lookup.csv"  # measured')
    rig_path = tmp_path / "rig.toml"
    rig_path.write_text(rig_text)
    valve = load_rig(rig_path).valves[0].valve
    data = np.loadtxt(lookup, delimiter=",", skiprows=2)
    assert valve.area(7.5) == pytest.approx(np.interp(7.5, data[:, 0], data[:, 2]))
    assert valve.voltage_for_area(valve.area(8.0)) == pytest.approx(8.0, abs=1e-6)
    assert "wrote lookup" in result.stdout


def test_lookup_must_be_a_pneumactl_table(tmp_path):
    bad = tmp_path / "x.csv"
    bad.write_text("a,b\n1,2\n")
    from pneumactl.errors import RecipeError

    with pytest.raises(RecipeError, match="not a pneumactl valve lookup"):
        load_lookup(bad, tmp_path / "rig.toml", "valve[0].lookup", "m")


@pytest.mark.parametrize("content, expected", [
    ("voltage_v,flow_l_min\n5,0\n", "unknown column"),
    ("voltage_v,measured_flow_kg\n5,0\n", "not a volume_flow or mass_flow unit"),
    ("voltage_v\n5\n6\n7\n8\n", "missing column measured_flow"),
    ("voltage_v,measured_flow_l_min\n5,0\n6,x\n7,1\n8,2\n", "line 3: not a finite number"),
    ("", "not a readable CSV"),
])
def test_bad_tables_exit_65_one_line(tmp_path, runner, app, content, expected):
    path = tmp_path / "t.csv"
    path.write_text(content)
    result = runner.invoke(app, ["valve", "fit", str(path)])
    assert result.exit_code == 65, result.output
    lines = [l for l in result.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and expected in lines[0] and "Traceback" not in result.output


def test_missing_table(runner, app, tmp_path):
    result = runner.invoke(app, ["valve", "fit", str(tmp_path / "nope.csv")])
    assert result.exit_code == 65 and "no such file" in result.stderr

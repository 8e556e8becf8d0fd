"""Each command's table, JSON and error paths through typer's test runner."""

import json
import subprocess
import sys

import pytest

HOP_KEYS = {"t2_s", "t1_s", "k_stiff_n_m", "x_t1_m", "xdot_t1_m_s", "h_m", "pa0_pa", "pb0_pa", "e_d_j", "warnings"}
HOP_INPUTS = {"m_housing_kg", "m_piston_kg", "a_a_m2", "a_b_m2", "v_mid_a_m3", "v_mid_b_m3", "gamma", "p_atm_pa",
              "p_supply_pa", "g_m_s2", "t_hop_s", "t_air_s"}


def test_help_lists_every_subcommand(runner, app):
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0
    for name in ("rigs", "valve", "design"):
        assert name in result.stdout


def test_help_does_not_import_numpy():
    code = "import sys; from pneumactl.cli.main import app; print('numpy' in sys.modules, 'pandas' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]


def test_rigs_list(runner, app):
    result = runner.invoke(app, ["rigs", "list"])
    assert result.exit_code == 0 and "festo-slt16" in result.stdout
    data = json.loads(runner.invoke(app, ["rigs", "list", "--json"]).stdout)
    assert {r["name"] for r in data["rigs"]} >= {"festo-slt16", "festo-slt20", "bimba-hopper", "bimba-oscillator"}


def test_rigs_show(runner, app):
    result = runner.invoke(app, ["rigs", "show", "festo-slt16"], env={"COLUMNS": "200"})
    assert result.exit_code == 0
    assert "cylinder.bore" in result.stdout and "inner diameter of 16mm" in result.stdout
    data = json.loads(runner.invoke(app, ["rigs", "show", "festo-slt16", "--json"]).stdout)
    bore = next(v for v in data["values"] if v["key"] == "cylinder.bore")
    assert bore["value"] == pytest.approx(0.016) and bore["unit"] == "m" and bore["written_as"] == "bore_mm"
    assert any(v["key"].startswith("valve.main.port_diameter") for v in data["valves"])


def test_design_hop_defaults_to_the_papers_case_ii(runner, app):
    data = json.loads(runner.invoke(app, ["design", "hop", "--json"]).stdout)
    assert data["inputs"]["t_hop_s"] == 0.4 and data["inputs"]["t_air_s"] == 0.2  # ch. IV §5-6, Case II


def test_design_hop_table_and_json(runner, app):
    result = runner.invoke(app, ["design", "hop", "--thop", "0.4", "--tair", "0.2"])
    assert result.exit_code == 0
    assert "Eq. (34)" in result.stdout and "feasible" in result.stdout
    data = json.loads(runner.invoke(app, ["design", "hop", "--thop", "0.4", "--tair", "0.2", "--json"]).stdout)
    assert HOP_KEYS <= set(data) and set(data["inputs"]) == HOP_INPUTS
    assert data["inputs"]["t_hop_s"] == 0.4 and data["inputs"]["m_housing_kg"] == pytest.approx(0.54)


@pytest.mark.parametrize("args, code, text", [
    (["--thop", "0.2", "--tair", "0.3"], 2, "shorter than T_hop"),
    (["--thop", "0.4", "--tair", "0"], 2, "positive"),
    (["--thop", "0.4", "--tair", "0.2", "--rig", "festo-slt16"], 2, "not a hopper"),
    (["--thop", "abc", "--tair", "0.2"], 2, "Invalid value"),
])
def test_design_hop_errors(runner, app, args, code, text):
    result = runner.invoke(app, ["design", "hop", *args])
    assert result.exit_code == code
    assert text in result.output and "Traceback" not in result.output


def test_design_hop_warnings_go_to_stderr(runner, app, tmp_path):
    from pneumactl.rig.recipe import recipes_dir

    text = (recipes_dir() / "rigs" / "bimba-hopper.toml").read_text()
    text = text.replace("dead_volume_a_cm3 = 8.0", "dead_volume_a_cm3 = 0").replace("dead_volume_b_cm3 = 8.0",
                                                                                     "dead_volume_b_cm3 = 0")
    path = tmp_path / "hopper.toml"
    path.write_text(text)
    result = runner.invoke(app, ["design", "hop", "--thop", "0.4", "--tair", "0.2", "--rig", str(path)])
    assert result.exit_code == 2  # infeasible: the numbers are printed, the limit named, exit 2
    assert "T2, compression period" in result.stdout
    assert "cannot be built" in result.stderr and "below atmosphere" in result.stderr
    as_json = runner.invoke(app, ["design", "hop", "--thop", "0.4", "--tair", "0.2", "--rig", str(path), "--json"])
    assert as_json.exit_code == 2
    data = json.loads(as_json.stdout)
    assert data["feasible"] is False and any("below atmosphere" in w for w in data["warnings"])


def test_design_oscillator(runner, app):
    result = runner.invoke(app, ["design", "oscillator", "--pa0", "450000", "--xmax", "0.04"])
    assert result.exit_code == 0 and "Eq. (77)" in result.stdout
    data = json.loads(runner.invoke(app, ["design", "oscillator", "--pa0", "450000", "--xmax", "0.04",
                                          "--json"]).stdout)
    assert data["e_d_j"] > 0 and data["natural_frequency_hz"] > 0
    bad = runner.invoke(app, ["design", "oscillator", "--pa0", "450000", "--xmax", "0.5"])
    assert bad.exit_code == 2 and "half stroke" in bad.stderr


def test_design_impedance(runner, app):
    data = json.loads(runner.invoke(app, ["design", "impedance", "--json"]).stdout)
    assert [(t["b_n_s_m"], t["k_n_m"]) for t in data["targets"]] == [(200.0, 800.0), (400.0, 1600.0), (800.0, 3200.0)]
    result = runner.invoke(app, ["design", "impedance"])
    assert result.exit_code == 0 and "P_ad" in result.stdout
    bad = runner.invoke(app, ["design", "impedance", "--zeta", "-1"])
    assert bad.exit_code == 2


def test_valve_fit_table(runner, app):
    result = runner.invoke(app, ["valve", "fit"])
    assert result.exit_code == 0
    assert "0.2939" in result.stdout and "fitted model" in result.stdout and "ISO 6358" in result.stdout


def test_unknown_command_is_usage_error(runner, app):
    result = runner.invoke(app, ["frobnicate"])
    assert result.exit_code == 2

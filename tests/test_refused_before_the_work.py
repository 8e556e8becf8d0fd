"""Options a study cannot use are refused before any simulation runs, in one line with exit 2
(issue 25); the command list shows each command's whole one-line help."""

import pytest

SWEEP = ["sweep", "mrac", "--vary", "controller.kp=uniform:300:600", "--samples", "2"]
TUNE = ["tune", "mrac", "--param", "controller.kp=300:600", "--objective", "mean_rise_time_s"]


@pytest.mark.parametrize("command", [SWEEP, TUNE], ids=["sweep", "tune"])
@pytest.mark.parametrize("option,says", [(["--batch", "-1"], "--batch must be at least 1"),
                                         (["--batch", "0"], "--batch must be at least 1"),
                                         (["--seed", "-1"], "--seed must be a non-negative integer"),
                                         (["--workers", "0"], "--workers must be at least 1"),
                                         (["--export", "out.txt"], "give a .csv or .parquet file name")])
def test_a_bad_study_option_is_one_line_exit_2_before_any_simulation(runner, app, tmp_path, command, option, says):
    if option[0] == "--export":
        option = ["--export", str(tmp_path / option[1])]
    result = runner.invoke(app, [*command, *option])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and says in lines[0] and "internal error" not in lines[0]
    assert "after" not in result.stderr  # no progress line: nothing was simulated


@pytest.mark.parametrize("args,says", [
    (["sweep", "mrac", "--vary", "controller.bogus=uniform:1:2", "--samples", "2"], "--vary controller.bogus=1"),
    (["sweep", "mrac", "--vary", "rig.supply_pressure_barg=uniform:5:6", "--samples", "2"], "--vary rig.supply_pressure_barg"),
    (["sweep", "mrac", "--vary", "friction.bogus_n=uniform:1:2", "--samples", "2"], "--vary friction.bogus_n"),
    (["sweep", "mrac", "--vary", "controller.kp=uniform:-600:-300", "--samples", "2"], "--vary controller.kp=-600"),
    (["sweep", "mrac", "--vary", "controller.kp=uniform:300:600", "--require", "bogus_metric<=1", "--samples", "2"],
     "--require: no metric 'bogus_metric'"),
    (["tune", "mrac", "--param", "controller.kp_mm=100:500", "--objective", "mean_rise_time_s"], "--param controller.kp_mm"),
    (["tune", "mrac", "--param", "cylinder.bore_kg=0.01:0.02", "--objective", "mean_rise_time_s"], "--param cylinder.bore_kg"),
    (["tune", "mrac", "--param", "controller.kp=100:500", "--objective", "bogus_metric"], "--objective: no metric 'bogus_metric'"),
])
def test_a_study_of_a_key_or_metric_that_does_not_exist_is_refused_before_the_study(runner, app, args, says):
    """Issue 25: a typo in a key, its unit or a metric is one line, exit 2, before the samples run
    (it once ran every sample and reported a 100 % failure rate, or exit 1 after the search)."""
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    lines = [line for line in result.stderr.strip().splitlines()
             if "compiling the simulation kernels" not in line]  # (the first run after an install says so once)
    assert len(lines) == 1 and says in lines[0], lines
    assert "after" not in result.stderr and "Traceback" not in result.output


@pytest.mark.parametrize("command", [SWEEP, TUNE], ids=["sweep", "tune"])
def test_study_outputs_are_never_overwritten_without_force_nor_named_twice(runner, app, tmp_path, command):
    existing = tmp_path / "old.csv"
    existing.write_text("kept\n")
    result = runner.invoke(app, [*command, "--export", str(existing)])
    assert result.exit_code == 2 and "pass --force" in result.stderr and existing.read_text() == "kept\n"
    twice = tmp_path / "same.csv"
    result = runner.invoke(app, [*command, "--export", str(twice), "--plot", str(twice)])
    assert result.exit_code == 2 and "names the same file" in result.stderr and not twice.exists()


def test_an_overlay_on_the_analytic_hop_design_is_refused(runner, app, tmp_path):
    overlay = tmp_path / "o.toml"
    overlay.write_text("[simulated_plant]\nleak_a_l_s_bar = 0.003\n")
    result = runner.invoke(app, ["design", "hop", "--overlay", str(overlay)])
    assert result.exit_code == 2 and "it needs --refine" in result.stderr


def test_the_command_list_shows_whole_help_lines(runner, app):
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0
    text = " ".join(result.stdout.split())
    assert "Valve characterisation (ch. II Addendum A1)." in text
    assert "Design calculators: hopper (ch. IV §3), oscillator (ch. IV A1), impedance (ch. III A2)." in text
    assert "(ch." + " " not in text.replace("(ch. II", "").replace("(ch. IV", "").replace("(ch. III", "")


def test_every_controller_has_a_default_scenario_for_itself():
    from pneumactl.control.registry import CONTROLLERS
    from pneumactl.sim.scenario import load_scenario

    assert len(CONTROLLERS) == 13
    for controller, spec in CONTROLLERS.items():
        assert spec.default_scenario and load_scenario(spec.default_scenario).controller == controller


def test_a_controller_without_a_named_scenario_simulates_its_default(runner, app, tmp_path):
    result = runner.invoke(app, ["sim", "hop-energetic", "--set", "scenario.duration_s=0.5", "-o",
                                 str(tmp_path / "h.mcap"), "--json"])
    assert result.exit_code == 0, result.output
    import json

    assert json.loads(result.stdout)["scenario"] == "hop-case-2"


@pytest.mark.parametrize("args,says", [
    (["--refine", "--rig", "festo-slt16"], "rig festo-slt16 has no load.foot_mass: it is not a hopper"),
    (["--refine", "--rig", "bimba-oscillator"], "rig bimba-oscillator has no load.foot_mass: it is not a hopper"),
    (["--controller", "hop-solenoid"], "it needs --refine"),
    (["--refine", "--tair", "0.0001"], "the design cannot be flown"),
    (["--set", "controller.chamber_a=stance-pump"], "it needs --refine"),
    (["--refine", "--controller", "hop-solenoid", "--set", "controller.t_air_ms=300"], "refine sets controller.t_air_ms"),
    (["--refine", "--controller", "hop-solenoid", "--set", "simulated_plant.leak_a_l_s_bar=0"], "the simulated plant's come from --overlay"),
    (["--refine", "--controller", "hop-solenoid", "--set", "controller.chamber_a=nonsense"], "expected one of"),
    (["--refine", "--set", "controller.no_such_gain=1"], "unknown key"),
])
def test_a_hop_design_that_cannot_be_refined_is_refused_before_any_simulation(runner, app, args, says):
    result = runner.invoke(app, ["design", "hop", *args])
    assert result.exit_code == 2, result.output
    lines = [ln for ln in result.stderr.strip().splitlines() if not ln.startswith("pneumactl: compiling")]
    assert len(lines) == 1 and says in lines[0]
    assert "iteration" not in result.output  # nothing was simulated


def test_a_sweep_of_a_hopper_reads_its_valves_by_role_not_by_name(runner, app):
    """hop-energetic commands two valves (u_a_v, u_b_v): the study's saturation metric reads every
    valve's volts, where it read mrac's single u_v and failed (tuple.index)."""
    import json

    result = runner.invoke(app, ["sweep", "hop-energetic", "--scenario", "hop-case-2", "--vary",
                                 "controller.k2=uniform:5:10", "--samples", "2", "--workers", "1", "--set",
                                 "scenario.duration_s=1.5", "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)["summary"]
    assert summary["samples"] == 2 and "valve_saturated_fraction" in summary["metrics"]
    assert 0.0 <= summary["metrics"]["valve_saturated_fraction"]["p50"] <= 1.0


@pytest.mark.parametrize("figure,scenario", [("fig4-21", "oscillator-450kpa"), ("fig4-14", "hop-solenoid-case-2")])
def test_paper_check_plots_the_claims_of_every_chapter(runner, app, tmp_path, figure, scenario):
    """ch. III/IV scenarios have neither the MRAC's estimates nor a force reference: their claims are
    drawn from the rig's measured channels (it was an internal tuple.index error)."""
    result = runner.invoke(app, ["paper", "check", figure, "--plot", str(tmp_path)])
    assert result.exit_code in (0, 1), result.output  # 1: a claim missed, which the table says
    assert "internal error" not in result.stderr
    png = tmp_path / f"{scenario}.png"
    assert png.exists() and png.stat().st_size > 20_000


@pytest.mark.parametrize("driver", ["labjack", "uldaq"])
def test_a_driver_the_rig_is_not_wired_for_is_a_usage_error_before_its_library_is_looked_for(runner, app, driver):
    result = runner.invoke(app, ["rigs", "check", "festo-slt20", "--driver", driver])
    assert result.exit_code == 2, result.output
    assert f"--driver {driver} cannot serve rig festo-slt20" in result.stderr


def test_an_impedance_beyond_floating_point_is_a_usage_error(runner, app):
    for wn in ("1.34e154", "1.4e154"):  # k = m w_n^2 is inf, or raises OverflowError
        result = runner.invoke(app, ["design", "impedance", "--wn", wn])
        assert result.exit_code == 2 and "beyond floating point" in result.stderr, result.output

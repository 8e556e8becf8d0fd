"""`pneumactl sim` and `pneumactl scenarios` through typer's test runner."""

import json

import pytest


def test_sim_mrac_writes_a_log_and_prints_the_summary(runner, app, tmp_path):
    out = tmp_path / "run.mcap"
    result = runner.invoke(app, ["sim", "mrac", "--rig", "festo-slt16", "--scenario", "step-60mm", "-o", str(out),
                                 "--set", "scenario.duration_s=4"], env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    assert out.stat().st_size > 10_000
    assert str(out) in result.stdout and "Steps" in result.stdout and "f_cpos_hat_n" in result.stdout


def test_sim_json_summary(runner, app, tmp_path):
    out = tmp_path / "f.mcap"
    result = runner.invoke(app, ["sim", "force-smc", "--scenario", "force-20hz", "-o", str(out), "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["log"] == str(out) and data["samples"] == 1000 and data["exit_status"] == "success"
    assert data["report"]["force_tracking"]["amplitude_error_pct"] < 10


def test_default_log_path_is_under_runs(runner, app, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["sim", "force-smc", "--set", "scenario.duration_s=0.2", "--json"])
    assert result.exit_code == 0, result.output
    log = json.loads(result.stdout)["log"]
    assert log.startswith("runs/") and log.endswith("-force-smc-force-20hz.mcap")
    assert (tmp_path / log).is_file()


@pytest.mark.parametrize("args, code, text", [
    (["sim", "mrac", "--scenario", "force-20hz"], 2, "is for controller force-smc"),
    (["sim", "pid"], 2, "unknown controller"),
    (["sim", "mrac", "--set", "nonsense"], 2, "expected section.key=value"),
    # a bad --set value is the command line's fault (2); the same value in a file is the file's (65, below)
    (["sim", "mrac", "--set", "controller.kq=1"], 2, "--set 'controller.kq=1': unknown key"),
    (["sim", "mrac", "--set", "controller.kp=-1"], 2, "--set 'controller.kp=-1': expected a positive number"),
    (["sim", "mrac", "--scenario", "nope"], 65, "no such scenario recipe"),
    (["sim", "mrac", "--rig", "bimba-hopper"], 2, "controller mrac cannot drive rig bimba-hopper"),
])
def test_sim_errors_are_one_line(runner, app, tmp_path, args, code, text):
    result = runner.invoke(app, [*args, "-o", str(tmp_path / "x.mcap")])
    assert result.exit_code == code, result.output
    assert text in result.stderr and "Traceback" not in result.output
    assert len([l for l in result.stderr.splitlines() if l.strip()]) == 1


def test_scenarios_list(runner, app):
    data = json.loads(runner.invoke(app, ["scenarios", "list", "--json"]).stdout)
    names = {s["name"] for s in data["scenarios"]}
    assert {"step-60mm", "step-20mm", "sine-0.5hz", "sine-1hz", "force-1hz", "force-20hz", "payload-step-60mm",
            "payload-sine-0.5hz"} <= names
    assert runner.invoke(app, ["scenarios", "list"]).exit_code == 0


def test_a_bad_value_in_a_scenario_file_names_the_file(runner, app, tmp_path):
    from pneumactl.rig.recipe import recipes_dir

    text = (recipes_dir() / "scenarios" / "step-60mm.toml").read_text().replace("kp = 400", "kp = -400")
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    result = runner.invoke(app, ["sim", "mrac", "--scenario", str(bad), "-o", str(tmp_path / "x.mcap")])
    assert result.exit_code == 65 and f"{bad}: controller.kp: expected a positive number" in result.stderr


def test_sim_streams_and_reports_from_its_log(runner, app, tmp_path):
    """`pneumactl sim` keeps no samples in memory (they go to the log block by block) and reads
    its report back from the log: the same report as a run that kept every sample."""
    from pneumactl.analyze.report import from_result
    from pneumactl.sim.engine import build, simulate
    from pneumactl.sim.scenario import load_scenario

    sc = load_scenario("payload-step-60mm", ["scenario.duration_s=12"])
    streamed = simulate(build(sc), keep=False)
    assert streamed.samples == 12000 and all(len(rows) == 0 for rows in streamed.data.values())
    kept = from_result(simulate(build(sc)))
    out = tmp_path / "s.mcap"
    result = runner.invoke(app, ["sim", "mrac", "--scenario", "payload-step-60mm", "--set", "scenario.duration_s=12",
                                 "-o", str(out), "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["samples"] == 12000
    assert data["report"]["steps"] == json.loads(json.dumps(kept["steps"]))
    for name, shift in kept["payload_changes"][0]["estimates"].items():
        assert data["report"]["payload_changes"][0]["estimates"][name] == pytest.approx(shift)

"""`pneumactl tune` and `sweep` (issue 14): the specs, reproducible samples, the same results on
one process, a local pool and a real Dask cluster (also when a worker is killed), and a tuning
run that finds gains meeting the chapter II step specification."""

import json
import os
import signal

import numpy as np
import pytest

from pneumactl.errors import UsageError
from pneumactl.study.evaluate import Job, evaluate
from pneumactl.study.execute import LocalExecutor
from pneumactl.study.spec import Objective, Param, Requirement, Vary
from pneumactl.study.sweep import run_sweep, sample_points

STEP = ("scenario.duration_s=3.5",)  # one complete step (at 1.667 s) and its plateau


@pytest.mark.parametrize("option, text, words", [
    ("--param", "controller.kp=10", "LO:HI"),
    ("--param", "controller.kp=5:1", "LO < HI"),
    ("--param", "controller.kp=0:10:log", "LO > 0"),
    ("--param", "kp=1:2", "recipe key"),
    ("--vary", "friction.coulomb_pos_n=uniform:8:2", "LO < HI"),
    ("--vary", "friction.coulomb_pos_n=normal:1:0", "SIGMA"),
    ("--vary", "friction.coulomb_pos_n=beta:1:2", "uniform"),
    ("--vary", "friction.coulomb_pos_n=uniform:nan:2", "finite"),
    ("--require", "mean_rise_time_s=0.2", "METRIC<=VALUE"),
])
def test_bad_specs_are_usage_errors(runner, app, option, text, words):
    cmd = ["sweep", "mrac", "--vary", "friction.coulomb_pos_n=uniform:2:8"] if option != "--vary" else ["sweep", "mrac"]
    if option == "--param":
        cmd = ["tune", "mrac", "--objective", "max_steady_state_error_m"]
    result = runner.invoke(app, [*cmd, option, text])
    assert result.exit_code == 2, result.output
    assert words in result.stderr and "internal error" not in result.output


def test_spec_values():
    p = Param.parse("controller.kp=10:1000:log")
    assert p.bounds == (1.0, 3.0) and p.from_search(2.0) == pytest.approx(100.0)
    r = Requirement.parse("mean_rise_time_s<=0.25")
    assert r.violation({"mean_rise_time_s": 0.2}) == 0.0 and r.violation({"mean_rise_time_s": 0.3}) == pytest.approx(0.2)
    assert r.violation({}) == 1.0  # a metric the run does not have cannot meet a requirement
    o = Objective.parse("rms_tracking_error_m+0.5*max_steady_state_error_m")
    assert o.value({"rms_tracking_error_m": 1.0, "max_steady_state_error_m": 4.0}) == 3.0
    assert [v.key for v in [Vary.parse("load.payload_mass_kg=grid:0:1:3")]] == ["load.payload_mass_kg"]


@pytest.mark.parametrize("text, terms", [
    ("-mean_rise_time_s", ((-1.0, "mean_rise_time_s"),)),  # maximise
    ("1e-3*peak_force_n", ((1e-3, "peak_force_n"),)),  # a weight in scientific notation
    ("a - 2*b + .5*c", ((1.0, "a"), (-2.0, "b"), (0.5, "c"))),
])
def test_objective_signs_and_weights(text, terms):
    assert Objective.parse(text).terms == terms


@pytest.mark.parametrize("text, bound", [("mean_rise_time_s<=300ms", 0.3), ("max_steady_state_error_m<=0.1mm", 1e-4),
                                         ("mean_rise_time_s<=0.3", 0.3)])
def test_a_requirement_takes_the_units_set_does(text, bound):
    assert Requirement.parse(text).value == pytest.approx(bound)


@pytest.mark.parametrize("text, words", [("a b", "expected METRIC or a sum"), ("a+", "expected METRIC"),
                                         ("2*", "expected METRIC")])
def test_a_malformed_objective_is_refused(text, words):
    with pytest.raises(UsageError, match=words):
        Objective.parse(text)


def test_a_requirement_in_the_wrong_unit_is_refused():
    with pytest.raises(UsageError, match="mean_rise_time_s is not a length"):
        Requirement.parse("mean_rise_time_s<=3mm")


def test_samples_are_drawn_per_index():
    varies = [Vary.parse("friction.coulomb_pos_n=uniform:2:8"), Vary.parse("load.payload_mass_kg=normal:0.4:0.05"),
              Vary.parse("friction.viscous_n_s_m=choice:5,10,20")]
    few, many = sample_points(varies, 5, seed=3), sample_points(varies, 50, seed=3)
    assert few == many[:5]  # sample i does not depend on how many were asked
    assert sample_points(varies, 5, seed=4) != few
    assert {v["friction.viscous_n_s_m"] for _, v in many} <= {5.0, 10.0, 20.0}
    grid = sample_points([Vary.parse("load.payload_mass_kg=grid:0:1:3"), varies[0]], 2, seed=1)
    assert len(grid) == 6 and sorted({v["load.payload_mass_kg"] for _, v in grid}) == [0.0, 0.5, 1.0]


def test_an_evaluation_is_the_simulation_itself():
    """The metrics of an evaluation are those `sim` reports for the same values."""
    from pneumactl.analyze.report import from_result
    from pneumactl.rig.recipe import load_rig
    from pneumactl.sim.engine import build, simulate
    from pneumactl.sim.scenario import load_scenario

    job = Job("mrac", "step-60mm", None, STEP)
    m = evaluate(job, {"controller.kp": 300.0, "friction.coulomb_pos_n": 6.0})
    res = simulate(build(load_scenario("step-60mm", [*STEP, "controller.kp=300.0"]),
                         load_rig("festo-slt16", ["friction.coulomb_pos_n=6.0"])))
    (step,) = from_result(res)["steps"]
    assert m["ok"] and m["mean_rise_time_s"] == step["rise_time_s"]
    assert m["max_steady_state_error_m"] == abs(step["steady_state_error_m"])
    refused = evaluate(job, {"friction.coulomb_pos_n": -1.0})
    assert not refused["ok"] and "coulomb_pos" in refused["failure"]


SWEEP = [Vary.parse("friction.coulomb_pos_n=uniform:2:8"), Vary.parse("load.payload_mass_kg=uniform:0:1")]
REQ = [Requirement.parse("max_steady_state_error_m<=0.0001")]


def _per_sample(result):
    cols = [c for c in result.table.columns if c != "failure"]
    return result.table[cols].to_dict("records")


def test_pool_and_one_process_give_the_same_samples():
    job = Job("mrac", "step-60mm", None, STEP)
    serial = run_sweep(job, SWEEP, 6, 2, REQ, LocalExecutor(workers=1))
    pool = LocalExecutor(workers=2, batch=1)
    try:
        parallel = run_sweep(job, SWEEP, 6, 2, REQ, pool)
    finally:
        pool.close()
    assert _per_sample(serial) == _per_sample(parallel)
    assert serial.summary["samples"] == 6 and "max_steady_state_error_m" in serial.summary["metrics"]


@pytest.fixture(scope="module")
def dask_cluster():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                       dashboard_address=None, silence_logs=50)
    client = distributed.Client(cluster)
    yield cluster, client
    client.close()
    cluster.close()


def test_a_dask_cluster_gives_the_same_samples_even_when_a_worker_is_killed(dask_cluster):
    from pneumactl.study.execute import DaskExecutor

    cluster, client = dask_cluster
    job = Job("mrac", "step-60mm", None, STEP)
    local = run_sweep(job, SWEEP, 8, 5, REQ, LocalExecutor(workers=1))
    dask = DaskExecutor(cluster.scheduler_address, batch=1)
    killed = []

    def kill_one(done, total, batch):
        if not killed and done >= 2:
            pids = client.run(os.getpid)
            victim = sorted(pids.values())[0]
            os.kill(victim, signal.SIGKILL)  # the nanny restarts it; its tasks are retried
            killed.append(victim)

    try:
        remote = run_sweep(job, SWEEP, 8, 5, REQ, dask, progress=kill_one)
    finally:
        dask.close()
    assert killed
    assert _per_sample(remote) == _per_sample(local)  # every sample, the same values and metrics


def test_tune_finds_gains_meeting_the_step_specification(runner, app, tmp_path):
    """From poor gains (kp = 50, kv = 5) to a 10-90 % rise within 200 ms +-25 % and a steady-state
    error within 0.1 mm (ch. II §5), with a short search; the written scenario reproduces it."""
    tuned = tmp_path / "tuned.toml"
    args = ["tune", "mrac", "--rig", "festo-slt16", "--scenario", "step-60mm", "--set", "controller.kp=50",
            "--set", "controller.kv=5", "--set", STEP[0],
            "--param", "controller.kp=50:2000:log", "--param", "controller.kv=5:200:log",
            "--param", "controller.eta=1:50:log", "--param", "controller.gamma_coulomb_pos=50:2000:log",
            "--objective", "max_steady_state_error_m",
            "--require", "min_rise_time_s>=0.15", "--require", "max_rise_time_s<=0.25",
            "--require", "max_overshoot_pct<=5", "--generations", "6", "--population", "4",
            "--write", str(tuned), "--export", str(tmp_path / "all.csv"), "--json"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    best = out["best"]["metrics"]
    assert 0.15 <= best["min_rise_time_s"] and best["max_rise_time_s"] <= 0.25
    assert best["max_steady_state_error_m"] <= 0.1e-3 and best["max_overshoot_pct"] <= 5
    assert out["best"]["values"]["controller.kp"] != 50.0
    import re

    counts = [(int(a), int(b)) for a, b in re.findall(r"tune mrac: (\d+)/(\d+)", result.stderr)]
    assert counts[0][0] == 0 and all(done <= total == 7 * 16 for done, total in counts)  # from the start, never over
    again = runner.invoke(app, ["sim", "mrac", "--scenario", str(tuned), "-o", str(tmp_path / "t.mcap"), "--json"])
    assert again.exit_code == 0, again.output
    (step,) = json.loads(again.stdout)["report"]["steps"]
    assert step["rise_time_s"] == best["mean_rise_time_s"]  # the file reproduces the tuned run exactly
    assert "tuned: pneumactl tune, differential evolution" in tuned.read_text()
    import pandas as pd

    table = pd.read_csv(tmp_path / "all.csv")  # a plain table, as pandas reads it
    assert json.loads((tmp_path / "all.csv.spec.json").read_text())["command"] == "tune"
    assert len(table) == out["evaluations"] and {"controller.kp", "score", "feasible"} <= set(table.columns)


def test_sweep_command_reports_spread_failures_and_sensitivity(runner, app, tmp_path):
    csv = tmp_path / "sweep.csv"
    result = runner.invoke(app, ["sweep", "mrac", "--set", STEP[0], "--vary", "load.payload_mass_kg=uniform:0:1",
                                 "--vary", "friction.coulomb_pos_n=choice:2,8", "--samples", "6", "--workers", "1",
                                 "--require", "max_steady_state_error_m<=0.0001", "--require", "mean_rise_time_s<=0.1",
                                 "--export", str(csv), "--plot", str(tmp_path / "s.png"), "--json"])
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    s = out["summary"]
    assert s["samples"] == 6 and s["failure_rate"] == 1.0  # no 60 mm step rises in 100 ms
    m = s["metrics"]["mean_rise_time_s"]
    assert m["p5"] <= m["p50"] <= m["p95"] <= m["worst"]  # the slowest rise is the worst
    assert set(s["sensitivity"]["peak_force_n"]) == {"load.payload_mass_kg", "friction.coulomb_pos_n"}
    spec = json.loads((tmp_path / "sweep.csv.spec.json").read_text())
    import pandas as pd

    assert len(pd.read_csv(csv)) == 6 and pd.read_csv(csv)["sample"].dtype.kind == "i"
    assert pd.read_csv(csv)["samples"].dtype.kind == "i"  # a count, not a float
    assert spec["command"] == "sweep" and spec["seed"] == 1 and "pneumactl_version" in spec
    assert (tmp_path / "s.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("population,n_params", [(2, 1), (4, 4), (6, 3), (3, 7)])
def test_tune_progress_total_is_scipys_evaluation_count(population, n_params):
    """tune's progress total is the count differential evolution really evaluates when it runs
    every generation (tol=0), for populations scipy rounds up (to 5, to a power of two) or not."""
    from scipy.optimize import differential_evolution

    from pneumactl.study.tune import max_evaluations

    calls = []

    def each(fn, xs):
        xs = list(xs)
        calls.append(len(xs))
        return [float(np.sum(np.square(x))) for x in xs]

    differential_evolution(lambda x: 0.0, [(0.0, 1.0)] * n_params, workers=each, updating="deferred", maxiter=3,
                           popsize=population, seed=1, polish=False, tol=0.0, atol=0.0, init="sobol")
    assert sum(calls) == max_evaluations(n_params, population, 3)

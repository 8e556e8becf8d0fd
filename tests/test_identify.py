"""Issue 22 (first part): `identify` recovers a known plant from its logs, `replay` shows the
model against a run, and bad input gets one line. The truth is set by the test (a rig whose
[simulated_plant] differs from the recipe by known amounts); the fit starts from the recipe."""

import json

import numpy as np
import pytest

from pneumactl.rig.recipe import load_rig, recipes_dir
from pneumactl.sim.run import run_simulation
from pneumactl.sim.scenario import load_scenario

# festo-slt16's plant changed by known amounts: friction +42 % / +41 % / -30 %, dead volumes x1.8 / x0.6,
# the valve's flow -15 %
# the valve's flow -15 % and its spool centred 30 mV off the null
TRUTH = {"viscous_n_s_m": 17.0, "coulomb_pos_n": 4.8, "coulomb_neg_n": 2.1, "valve_flow_scale": 0.85,
         "valve_null_offset_mv": 30.0, "dead_volume_a_cm3": 3.6, "dead_volume_b_cm3": 1.2}
# the issue's recovery bands (a null offset has none there: 10 %, 3 mV of a 30 mV error, assumed)
BANDS = {"viscous_n_s_m": 0.10, "coulomb_pos_n": 0.10, "coulomb_neg_n": 0.10, "valve_flow_scale": 0.05,
         "valve_null_offset_mv": 0.10, "dead_volume_a_cm3": 0.15, "dead_volume_b_cm3": 0.15}


@pytest.fixture(scope="module")
def truth_logs(tmp_path_factory):
    rig = load_rig("festo-slt16", ['simulated_plant.friction_model="stribeck-asymmetric"',
                                   "simulated_plant.stribeck_n=1.0", "simulated_plant.stribeck_velocity_mm_s=5",
                                   *(f"simulated_plant.{k}={v}" for k, v in TRUTH.items())])
    folder = tmp_path_factory.mktemp("identify")
    logs = []
    for name in ("step-60mm", "sine-1hz"):  # closed-loop MRAC runs: steps and a sine (the slide cannot be left open)
        path = folder / f"{name}.mcap"
        assert run_simulation(load_scenario(name, ["scenario.duration_s=5"]), rig, path, keep=False).exit_status == "success"
        logs.append(path)
    return logs


@pytest.fixture(scope="module")
def identified(truth_logs, tmp_path_factory):
    from typer.testing import CliRunner

    from pneumactl.cli.main import app

    overlay = tmp_path_factory.mktemp("overlay") / "ov.toml"
    result = CliRunner().invoke(app, ["identify", *map(str, truth_logs), "--write", str(overlay), "--json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout), overlay


def test_identify_recovers_the_plant_within_the_issues_bands(identified):
    """festo-slt16 from two 5 s MRAC logs, through the CLI. (How often the true value falls inside
    the reported 95 % interval is measured, not asserted: docs/identify.md.)"""
    out, _ = identified
    values = {p["key"].split(".", 1)[1]: p for p in out["parameters"]}
    assert set(values) == set(TRUTH)
    for key, true in TRUTH.items():
        p = values[key]
        assert p["value"] == pytest.approx(true, rel=BANDS[key]), key
        assert p["start"] != pytest.approx(true, rel=BANDS[key]), key  # it really moved from the recipe
        assert p["determined"], key
    assert out["warnings"] == []


# the issue's recovery bands by group
BAND = {"viscous_n_s_m": 0.10, "coulomb_pos_n": 0.10, "coulomb_neg_n": 0.10, "valve_flow_scale": 0.05,
        "valve_null_offset_mv": 0.10,
        "dead_volume_a_cm3": 0.15, "dead_volume_b_cm3": 0.15, "spool_time_constant_ms": 0.25,
        "leak_a_l_s_bar": 0.25, "leak_b_l_s_bar": 0.25, "leak_across_piston_l_s_bar": 0.25}
CASES = {  # rig: (its logs, the groups fitted, the plant's truth set by the test)
    "festo-slt20-3way": (("impedance-sine-1.5hz", "pressure-10hz"), ("friction", "valve", "volume", "spool"),
                         {"viscous_n_s_m": 26.0, "coulomb_pos_n": 3.5, "coulomb_neg_n": 6.5, "valve_flow_scale": 1.15,
                          "valve_null_offset_mv": -25.0, "dead_volume_a_cm3": 5.0, "dead_volume_b_cm3": 1.5,
                          "spool_time_constant_ms": 4.5}),
    "bimba-hopper-proportional": (("hop-case-2",), ("friction", "volume", "leak", "valve"),
                                  {"viscous_n_s_m": 3.6, "coulomb_pos_n": 0.9, "dead_volume_a_cm3": 11.0,
                                   "dead_volume_b_cm3": 5.0, "leak_a_l_s_bar": 0.003, "leak_b_l_s_bar": 0.0015,
                                   "leak_across_piston_l_s_bar": 0.0008, "valve_flow_scale": 0.9,
                                   "valve_null_offset_mv": 20.0}),
}


@pytest.mark.parametrize("rig_name", list(CASES))
def test_identify_recovers_other_rigs_within_the_issues_bands(rig_name, tmp_path):
    """A three-way-valve slide (spool lag too) and the proportional hopper (leaks, its one seal
    Coulomb level): every value within its band of the truth, from the recipe's start."""
    from pneumactl.identify.fit import identify
    from pneumactl.identify.replay import load_recording

    scenarios, groups, truth = CASES[rig_name]
    extra = ["simulated_plant.coulomb_neg_n=0.9"] if rig_name.startswith("bimba") else []
    true_rig = load_rig(rig_name, [*(f"simulated_plant.{k}={v}" for k, v in truth.items()), *extra])
    rig = load_rig(rig_name)
    recs = []
    for name in scenarios:
        path = tmp_path / f"{name}.mcap"
        assert run_simulation(load_scenario(name, ["scenario.duration_s=4"]), true_rig, path, keep=False).exit_status == "success"
        recs.append(load_recording(path, rig))
    result = identify(rig_name, recs, list(groups))
    got = dict(zip(result.names, result.value))
    assert set(got) == set(truth)
    for key, true in truth.items():
        assert got[key] == pytest.approx(true, rel=BAND[key]), key
    from pneumactl.identify.replay import compare, simulate

    for rec, fit in zip(recs, result.fit_after):  # as good as the true plant replays the run (or 95 %)
        own = compare(rec, simulate(rec, true_rig))
        for f, c in fit.items():
            if np.isfinite(own[f]["fit_percent"]) and own[f]["fit_percent"] >= 90.0:
                assert c["fit_percent"] >= min(95.0, own[f]["fit_percent"] - 2.0), (rec.path, f)
            elif np.isfinite(own[f]["fit_percent"]):
                # a channel the truth itself replays only loosely from the first sample (a closed
                # 3-way valve's null error integrating in a held chamber): its error, within 1.5 x
                assert c["rms"] <= 1.5 * own[f]["rms"], (rec.path, f)


def test_replay_on_the_overlay_fits_the_run_and_on_the_recipe_it_does_not(truth_logs, identified, runner, app):
    _, overlay = identified
    fits = {}
    for name, extra in (("recipe", []), ("overlay", ["--overlay", str(overlay)])):
        r = runner.invoke(app, ["replay", str(truth_logs[0]), *extra, "--json"])
        assert r.exit_code == 0, r.output
        fits[name] = {f: c["fit_percent"] for f, c in json.loads(r.stdout)["channels"].items()}
    assert fits["overlay"]["x_m"] >= 95.0 and fits["overlay"]["p_a_pa"] >= 90.0 and fits["overlay"]["p_b_pa"] >= 90.0
    assert fits["recipe"]["x_m"] < 90.0  # the un-identified recipe is visibly not the rig


def test_replay_closed_loop_reruns_the_logs_controller_on_the_model(truth_logs, identified, runner, app):
    """--mode closed: the log's MRAC, reference and seed on the identified model; its report beside
    the rig's: the final friction estimates of the two runs agree, as the plants do."""
    _, overlay = identified
    r = runner.invoke(app, ["replay", str(truth_logs[0]), "--mode", "closed", "--overlay", str(overlay), "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert set(out["channels"]) == {"x_m", "p_a_pa", "p_b_pa"} and out["channels"]["x_m"]["fit_percent"] >= 95.0
    rows = {row["metric"]: row for row in out["report"]}
    est = rows["chapter2.estimates.f_cpos_hat_n.final_value"]
    assert est["model"] == pytest.approx(est["rig"], rel=0.05)
    bad = runner.invoke(app, ["replay", str(truth_logs[0]), "--mode", "sideways"])
    assert bad.exit_code == 2 and "--mode" in bad.stderr


def test_replay_of_a_log_on_its_own_plant_reproduces_it(truth_logs):
    """The same plant, the recorded commands: the replay follows the plant's own truth of the run
    (its /sim/truth) far inside the run's motion."""
    from pneumactl.identify.replay import load_recording, simulate
    from pneumactl.log.reader import read_log

    rig = load_rig("festo-slt16", ['simulated_plant.friction_model="stribeck-asymmetric"',
                                   "simulated_plant.stribeck_n=1.0", "simulated_plant.stribeck_velocity_mm_s=5",
                                   *(f"simulated_plant.{k}={v}" for k, v in TRUTH.items())])
    rec = load_recording(truth_logs[1], rig)
    sim = simulate(rec, rig)
    truth = read_log(truth_logs[1]).channels["/sim/truth"]
    x = truth.rows[:, truth.fields.index("x_m")]
    assert np.sqrt(np.mean((sim["x_m"] - x) ** 2)) < 0.01 * np.ptp(x)


@pytest.mark.parametrize("rig_name, scenario", [("festo-slt16", "sine-1hz"), ("festo-slt20-3way", "impedance-sine-1.5hz"),
                                                 ("bimba-hopper-proportional", "hop-case-2")])
def test_replay_restarted_at_the_true_states_is_the_engine(rig_name, scenario, tmp_path):
    """A noise-free log (24-bit ADCs) replayed on 0.1 s segments, each restarted at the plant's
    true state (its /sim/truth, through the restart offsets): the replay reproduces the log to a
    hundredth of the sensors' noise. Whatever identify gets wrong is then the fit's, not the replay's."""
    from pneumactl.identify.replay import (
        MEASURES,
        _measured_state,
        load_recording,
        restart_fields,
        restart_samples,
        sensor_noise_si,
        simulate,
    )
    from pneumactl.log.reader import read_log

    rig = load_rig(rig_name, [f"sensors.{s}.adc_bits=24" for s in load_rig(rig_name).sensors])
    path = tmp_path / "clean.mcap"
    run_simulation(load_scenario(scenario, ["scenario.duration_s=2", "plant.sensor_noise=false"]), rig, path, keep=False)
    rec = load_recording(path, rig)
    truth = read_log(path).channels["/sim/truth"]
    column = {f: truth.rows[:, truth.fields.index(f)] for f in truth.fields}
    true_state = {"x_m": "x_m", "y_m": "y_m", "p_a_pa": "p_a_pa", "p_b_pa": "p_b_pa", "d/dt x_m": "xdot_m_s",
                  "d/dt y_m": "ydot_m_s"}
    fields, starts = restart_fields(rec, rig), restart_samples(rec, 0.1)
    offsets = np.array([[column[true_state[f]][k] - _measured_state(rec, f, k) for f in fields] for k in starts])
    replayed = simulate(rec, rig, 0.1, restart_offsets=offsets)
    for f, y in replayed.items():
        noise = sensor_noise_si(load_rig(rig_name), MEASURES[f])
        assert np.sqrt(np.mean((y - rec.measured[f]) ** 2)) < 0.01 * noise, f


def test_the_sandwich_covariance_of_a_mean_under_white_and_ar1_residuals():
    """Estimating a mean (J = a column of ones): the sandwich gives sigma^2 / N for white residuals
    and sigma^2 / N (1 + rho) / (1 - rho), the long-run variance, for an AR(1) sequence."""
    from pneumactl.identify.fit import sandwich_covariance

    rng = np.random.default_rng(5)
    n = 200_000
    jac = np.ones((n, 1))
    white = rng.normal(size=n)
    assert sandwich_covariance(jac, white, [n], 200)[0, 0] == pytest.approx(1.0 / n, rel=0.1)
    rho, e = 0.8, rng.normal(size=n)
    ar = np.empty_like(e)
    ar[0] = e[0]
    for k in range(1, n):
        ar[k] = rho * ar[k - 1] + e[k]
    long_run = np.var(ar) * (1 + rho) / (1 - rho)
    assert sandwich_covariance(jac, ar, [n], 200)[0, 0] == pytest.approx(long_run / n, rel=0.1)



def test_the_roughness_screen_leaves_out_a_segment_that_jumps_and_keeps_those_that_bend():
    """`_rough_segments` on residuals made by the test: three logs' segments, each a smooth
    function of the two values (a parabola in the cost), except one segment whose residuals jump
    by 5 noise units when value 0 crosses a point inside its interval (as a replay that decides
    a stick-slip or a landing does), and one whose residuals curve smoothly. Only the jumping
    segment is left out."""
    from pneumactl.identify.fit import _Layout, _rough_segments

    n, c = 30, 2  # samples and channels per log, three segments of 10 samples each
    layout = _Layout(rows=[(0, n, c), (n * c, n, c)], restarts=[np.array([0, 10, 20])] * 2, columns=[(0, 0)] * 2,
                     scales=[np.zeros(0)] * 2)
    rng = np.random.default_rng(3)
    noise = rng.normal(size=2 * n * c)
    jump_rows = layout.segment_rows(1, 1)
    bend_rows = layout.segment_rows(0, 2)

    def residuals(x):
        r = noise + 3.0 * x[0] - 2.0 * x[1]  # linear in the values: a parabola in the cost
        r[bend_rows] += 100.0 * x[0] ** 2  # curved, but smooth
        r[jump_rows] += 5.0 * (x[0] > 0.013)
        return r

    sigma = np.array([0.01, 0.02, np.inf])
    evaluated = []

    def evaluate(points):
        evaluated.extend(points)
        return [residuals(x) for x in points]

    kept = [np.ones(n), np.ones(n)]
    axes = [(i, np.eye(3)[i]) for i in range(2)]  # (each value alone: the test's residuals have no offsets)
    masks = _rough_segments(np.zeros(3), sigma, axes, layout, kept, evaluate)
    assert masks[1][10:20].tolist() == [0.0] * 10  # the segment that jumps
    assert masks[1][:10].all() and masks[1][20:].all() and masks[0].all()  # the curved one is kept
    assert len(evaluated) == 1 + 2 * 4  # the optimum, then each direction at 4 steps

def test_the_step_after_the_screen_is_gauss_newton_and_none_when_nothing_is_left():
    """`_gauss_newton_step` on a linear problem made by the test (r = J x - y): with every segment
    kept it lands on the least-squares solution in one step; with a segment left out, on the
    solution of the rows left; with every segment left out (a hopper log whose every segment the
    screen found rough) it takes no step and says so (None), where it once returned NaN values and
    the fit crashed on them."""
    from types import SimpleNamespace

    from pneumactl.identify.fit import _gauss_newton_step, _Layout

    rng = np.random.default_rng(5)
    n = 20  # one log, one channel, two segments of 10 samples
    layout = _Layout(rows=[(0, n, 1)], restarts=[np.array([0, 10])], columns=[(0, 0)], scales=[np.zeros(0)])
    jac, y = rng.normal(size=(n, 2)), rng.normal(size=n)

    def start():
        return SimpleNamespace(x=np.zeros(2), fun=-y, jac=jac)

    def solve(kept):
        evaluate = lambda points: [(jac @ x - y) * kept for x in points]  # noqa: E731
        return _gauss_newton_step(start(), [kept], layout, np.full(2, -np.inf), np.full(2, np.inf), evaluate)

    everything = solve(np.ones(n))
    assert everything.x == pytest.approx(np.linalg.lstsq(jac, y, rcond=None)[0], rel=1e-9)
    second = solve(np.r_[np.zeros(10), np.ones(10)])
    assert second.x == pytest.approx(np.linalg.lstsq(jac[10:], y[10:], rcond=None)[0], rel=1e-9)
    assert solve(np.zeros(n)) is None


def test_a_valley_direction_raises_the_cost_by_half_a_unit_per_sigma_squared():
    """`valley_directions` on a linear least-squares problem (J random, 3 values and 20 offsets):
    value i moves by one, everything else follows to its best, so the residuals' change J d is
    orthogonal to every other column, and moving by sigma_i (the marginal one, from (J^T J)^-1)
    raises the cost by exactly 1/2: the interval's own scale, which the roughness screen steps in."""
    from scipy.sparse import csr_matrix

    from pneumactl.identify.fit import valley_directions

    rng = np.random.default_rng(11)
    jac = rng.normal(size=(400, 23))
    jac[:, 1] += 0.95 * jac[:, 0]  # two values badly separated: their valley is long
    sigma = np.sqrt(np.diag(np.linalg.inv(jac.T @ jac)))
    for i, d in valley_directions(csr_matrix(jac), 3, sigma):
        assert d[i] == 1.0
        change = jac @ d
        others = np.delete(jac, i, axis=1)
        assert np.abs(others.T @ change).max() < 1e-6 * np.abs(jac).max() * np.linalg.norm(change)
        assert 0.5 * np.sum((sigma[i] * change) ** 2) == pytest.approx(0.5, rel=1e-6)


def test_bad_input_gets_one_line_and_writes_nothing(truth_logs, runner, app, tmp_path):
    out = tmp_path / "never.toml"

    def one_line(r, code, text):
        assert r.exit_code == code, r.output
        assert text in r.stderr and "Traceback" not in r.output
        assert len([line for line in r.stderr.splitlines() if line.strip()]) == 1
        assert not out.exists()

    log = str(truth_logs[0])
    one_line(runner.invoke(app, ["identify", log, "--rig", "festo-slt20", "--write", str(out)]), 2, "a log of rig")
    one_line(runner.invoke(app, ["identify", log, "--fit", "friction,bogus", "--write", str(out)]), 2, "no such group")
    one_line(runner.invoke(app, ["identify", log, "--bootstrap", "2", "--bootstrap-mode", "open", "--write", str(out)]),
             2, "one of replay, closed, both")
    r = runner.invoke(app, ["identify", log, "--bootstrap", "-1", "--write", str(out)])
    assert r.exit_code == 2 and "--bootstrap" in r.output and "Traceback" not in r.output and not out.exists()
    fixed = tmp_path / "fixed-rod.mcap"  # force-1hz: the rod is fixed at mid-stroke, no friction shows
    assert run_simulation(load_scenario("force-1hz", ["scenario.duration_s=0.5"]), None, fixed, keep=False).exit_status == "success"
    one_line(runner.invoke(app, ["identify", str(fixed), "--fit", "friction", "--write", str(out)]), 2, "no motion")
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 64)
    r = runner.invoke(app, ["identify", str(damaged), "--write", str(out)])
    assert r.exit_code == 65 and "Traceback" not in r.output and not out.exists()
    bad_key = tmp_path / "bad.toml"
    bad_key.write_text("[simulated_plant]\nbogus_n = 1\n")
    one_line(runner.invoke(app, ["replay", log, "--overlay", str(bad_key)]), 2, "bogus")
    laws = tmp_path / "laws.toml"
    laws.write_text("[friction]\nviscous_n_s_m = 1\n")
    one_line(runner.invoke(app, ["replay", log, "--overlay", str(laws)]), 2, "cannot be overlaid")
    one_line(runner.invoke(app, ["replay", log, "--overlay", str(tmp_path / "none.toml")]), 65, "no such file")
    teach = recipes_dir()  # (a folder is not a log)
    r = runner.invoke(app, ["replay", str(teach)])
    assert r.exit_code in (2, 65) and "Traceback" not in r.output


def test_rigs_show_resolves_an_overlay_and_sim_and_run_take_it(identified, runner, app, tmp_path):
    out, overlay = identified
    shown = runner.invoke(app, ["rigs", "show", "festo-slt16", "--overlay", str(overlay), "--json"])
    assert shown.exit_code == 0, shown.output
    values = {v["key"]: v["value"] for v in json.loads(shown.stdout)["values"]}
    fitted = {p["key"]: p["value"] for p in out["parameters"]}
    assert values["simulated_plant.viscous"] == pytest.approx(fitted["simulated_plant.viscous_n_s_m"], rel=1e-5)
    assert values["simulated_plant.dead_volume_a"] == pytest.approx(fitted["simulated_plant.dead_volume_a_cm3"] * 1e-6,
                                                                    rel=1e-5)
    for command in ("sim", "run"):
        r = runner.invoke(app, [command, "mrac", "--overlay", str(overlay), "--set", "scenario.duration_s=0.3",
                                "-o", str(tmp_path / f"{command}.mcap"), "--json"])
        assert r.exit_code == 0, r.output


def test_identify_from_a_live_run_on_the_sim_driver(runner, app, tmp_path):
    """The live path: `pneumactl run` paced by the wall clock on the sim driver, whose plant is the
    recipe with an overlay of known values (the truth); identify from the recipe recovers them."""
    truth = tmp_path / "truth.toml"
    truth.write_text('[simulated_plant]\nfriction_model = "stribeck-asymmetric"\nstribeck_n = 1.0\n'
                     'stribeck_velocity_mm_s = 5\nviscous_n_s_m = 16.0\ncoulomb_pos_n = 2.2\ncoulomb_neg_n = 4.4\n'
                     "valve_flow_scale = 1.12\n")
    log = tmp_path / "live.mcap"
    r = runner.invoke(app, ["run", "mrac", "--scenario", "sine-1hz", "--duration", "5", "--overlay", str(truth),
                            "-o", str(log), "--json"])
    assert r.exit_code == 0, r.output
    out = runner.invoke(app, ["identify", str(log), "--fit", "friction,valve", "--json"])
    assert out.exit_code == 0, out.output
    got = {p["key"].split(".", 1)[1]: p["value"] for p in json.loads(out.stdout)["parameters"]}
    for key, true in (("viscous_n_s_m", 16.0), ("coulomb_pos_n", 2.2), ("coulomb_neg_n", 4.4), ("valve_flow_scale", 1.12)):
        assert got[key] == pytest.approx(true, rel=BAND[key]), key


def test_paper_check_runs_a_rigs_claims_on_its_overlay(identified, runner, app):
    """--rig R --overlay OV: only R's claims, each run on R's plant with the overlay over it (our
    law and the paper's); the identified plant (more friction, a slower valve) changes the numbers."""
    _, overlay = identified
    base = ["paper", "check", "fig2-6", "table2-2", "fig3-8.approach", "--duration", "7", "--json"]
    plain = runner.invoke(app, [*base, "--rig", "festo-slt16"])
    over = runner.invoke(app, [*base, "--rig", "festo-slt16", "--overlay", str(overlay)])
    assert plain.exit_code == 0 and over.exit_code == 0, plain.output + over.output
    rows = {name: {r["id"]: r for r in json.loads(r.stdout)["rows"]} for name, r in (("plain", plain), ("overlay", over))}
    assert set(rows["plain"]) == set(rows["overlay"]) == {"fig2-6.error", "fig2-6.rise"}  # not table2-2 or ch. III
    assert json.loads(over.stdout)["overlay"] == str(overlay)
    for law in ("pneumactl", "paper"):
        a = rows["plain"]["fig2-6.rise"]["laws"][law]["value"]
        b = rows["overlay"]["fig2-6.rise"]["laws"][law]["value"]
        assert np.isfinite(a) and np.isfinite(b) and a != pytest.approx(b, rel=1e-3), law
    alone = runner.invoke(app, ["paper", "check", "fig2-6", "--overlay", str(overlay)])
    assert alone.exit_code == 2 and "--overlay needs --rig" in alone.stderr
    other = runner.invoke(app, ["paper", "check", "fig3-8", "--rig", "festo-slt16"])
    assert other.exit_code == 2 and "none of the chosen claims" in other.stderr


def test_a_group_the_rig_cannot_have_is_refused():
    """The hopper's seals have no Stribeck term, a solenoid no spool: one line each, before any fit."""
    from pneumactl.errors import UsageError
    from pneumactl.identify.fit import check_groups

    with pytest.raises(UsageError, match="no Stribeck term"):
        check_groups(load_rig("bimba-hopper-proportional"), ["friction", "stribeck"])
    with pytest.raises(UsageError, match="no proportional valve"):
        check_groups(load_rig("bimba-hopper"), ["spool"])
    assert check_groups(load_rig("festo-slt16"), ["friction", "stribeck", "friction"]) == ["friction", "stribeck"]


def test_a_bootstrap_reading_is_what_the_simulated_rig_reads():
    """The bootstrap's replicates read the model through the rig's sensors exactly as the sim
    driver does (rig.scaling.true_to_volts, then the driver's volts_to_si): the same noise draws
    give the same readings, on the ADC's steps, clipped at the transducer's span."""
    from pneumactl.identify.bootstrap import sensor_reading
    from pneumactl.rig.scaling import scaling_table, true_to_volts, volts_to_si

    rig = load_rig("festo-slt16")
    for field, measures in (("x_m", "x"), ("p_a_pa", "p_a")):
        name = next(n for n, s in rig.sensors.items() if s.measures == measures)
        s = rig.sensors[name]
        table = scaling_table(rig, [name])
        lo, hi = sorted((s.to_si(s.volts_low_v), s.to_si(s.volts_high_v)))
        values = np.linspace(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo), 2001)  # beyond both ends of the span
        got = sensor_reading(rig, field, values, np.random.default_rng(3))
        normals = np.random.default_rng(3).standard_normal(len(values))
        want = np.empty_like(values)
        volts, si = np.empty(1), np.empty(1)
        for k, v in enumerate(values):
            true_to_volts(np.array([v]), table, normals[k:k + 1], volts)
            volts_to_si(volts, table, si)
            want[k] = si[0]
        assert np.allclose(got, want, rtol=0, atol=1e-9 * (hi - lo))
        steps = (s.to_volts(got) - s.adc_low_v) / s.lsb_v
        assert np.allclose(steps, np.round(steps), atol=1e-6)
        assert got.min() >= lo - 5 * s.noise_rms_v * abs(s.si_per_volt) - s.lsb_v * abs(s.si_per_volt)


@pytest.mark.parametrize("mode", ["replay", "closed", "both"])
def test_identify_bootstrap_refits_spread_as_the_jacobian_says_where_the_model_is_smooth(tmp_path, mode):
    """The valve's flow and null offset (no friction in them: the model is smooth in both) from a
    short sine: four refits to the fitted model's replays (or to its closed-loop runs) spread within
    a factor 4 of the Jacobian's sigma (noise left out of the replicates would give about 0, a unit
    slip 1000), and each reported interval is 1.96 x the larger of the two."""
    from pneumactl.identify.fit import identify
    from pneumactl.identify.replay import load_recording

    truth = load_rig("festo-slt16", ["simulated_plant.valve_flow_scale=0.85", "simulated_plant.valve_null_offset_mv=30"])
    path = tmp_path / "sine.mcap"
    run_simulation(load_scenario("sine-1hz", ["scenario.duration_s=1.5"]), truth, path, keep=False)
    result = identify("festo-slt16", [load_recording(path, load_rig("festo-slt16"))], ["valve"], bootstrap=4,
                      bootstrap_mode=mode)
    ratio = result.sd_bootstrap / result.sd_jacobian
    assert np.all((ratio > 0.25) & (ratio < 4.0)), ratio
    assert np.allclose(result.half_width_95, 1.96 * np.fmax(result.sd_jacobian, result.sd_bootstrap))
    out = result.to_json()
    assert out["bootstrap_replicates"] == 4 and out["bootstrap_mode"] == mode
    assert all(p["sd_bootstrap"] > 0 and p["sd_jacobian"] > 0 for p in out["parameters"])


def test_a_closed_loop_bootstrap_replicate_is_the_run_made_again_through_fresh_noise(tmp_path):
    """`--bootstrap-mode closed`: the log's scenario re-run on the model with another noise seed. Its
    controller then answers that noise, so its commands differ from the log's while the run is the
    same length; a log without its scenario has none (the replay replicate is used instead)."""
    import dataclasses

    from pneumactl.identify.bootstrap import closed_loop_replicate
    from pneumactl.identify.replay import load_recording

    rig = load_rig("festo-slt16")
    path = tmp_path / "step.mcap"
    run_simulation(load_scenario("step-60mm", ["scenario.duration_s=0.5"]), rig, path, keep=False)
    rec = load_recording(path, rig)
    rng = np.random.default_rng(0)
    rep = closed_loop_replicate(rec, rig, tmp_path / "replicate.mcap", rng)
    assert rep is not None and len(rep.t_s) == len(rec.t_s) and np.array_equal(rep.t_s, rec.t_s)
    assert not np.array_equal(rep.commands, rec.commands)  # the loop closed through other noise
    assert np.abs(rep.measured["x_m"] - rec.measured["x_m"]).max() < 2e-3  # the same run otherwise
    assert closed_loop_replicate(dataclasses.replace(rec, scenario_text=None), rig, tmp_path / "none.mcap", rng) is None

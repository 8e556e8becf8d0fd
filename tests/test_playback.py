"""Teach and playback on the 2-DOF arm (ch. II A3, Fig. 2-16, issue 9): the recorded trajectory as
a reference, the replay of a teach-peg log against that log, the paper's literal Z law beside ours,
the playback report, and the CLI's --from."""

import json
import math

import numpy as np
import pytest

from pneumactl.control.references import evaluate, table_params
from pneumactl.log.reader import read_log
from pneumactl.sim.run import run_simulation
from pneumactl.sim.scenario import load_scenario

PAPER = "ch. II A3 (line 509): 'The recorded position trajectory along X direction and force profile along Z " \
        "direction are accurately repeated'"


def _columns(path):
    log = read_log(path)
    return {f"{t}:{f}": c.rows[:, i] for t, c in log.channels.items() for i, f in enumerate(c.fields)}


@pytest.fixture(scope="module")
def teach_log(tmp_path_factory):
    """A teach-peg run's log: the recording every replay below plays back."""
    path = tmp_path_factory.mktemp("teach") / "teach.mcap"
    outcome = run_simulation(load_scenario("teach-peg"), None, path, keep=False)
    assert outcome.exit_status == "success"
    return path


@pytest.fixture(scope="module")
def laws_model_arm():
    """festo-2dof-arm with every [simulated_plant] difference undone: the plant the laws assume."""
    from pneumactl.rig.differences import law_model_overrides
    from pneumactl.rig.recipe import load_rig

    return load_rig("festo-2dof-arm", law_model_overrides(load_rig("festo-2dof-arm")))


def _replay(teach_log, tmp_path, *overrides, rig=None):
    path = tmp_path / "play.mcap"
    sc = load_scenario("playback-peg", [f"controller.recording={json.dumps(str(teach_log))}", *overrides])
    outcome = run_simulation(sc, rig, path, keep=False)
    assert outcome.exit_status == "success"
    return path


def test_a_recorded_trajectory_is_a_reference_with_its_derivatives_and_no_lag():
    """A sine recorded at 1 kHz with sensor-sized noise: the table gives r, r', r'' of the true sine
    (zero-phase filter: no lag), and holds the last value at rest after the recording."""
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 4.0, 1e-3)
    w = 2 * math.pi * 0.5
    x = 0.03 * np.sin(w * t) + rng.normal(0.0, 2e-5, t.size)  # 30 mm, 0.02 mm rms noise
    p = table_params(t, x, 10.0)  # playback-peg's cutoff
    out = np.zeros(3)
    err = [[], [], []]
    for ti in np.arange(0.5, 3.5, 0.01):  # away from the ends, where the filter has no past or future
        evaluate(p, ti, out)
        err[0].append(out[0] - 0.03 * math.sin(w * ti))
        err[1].append(out[1] - 0.03 * w * math.cos(w * ti))
        err[2].append(out[2] + 0.03 * w * w * math.sin(w * ti))
    assert np.max(np.abs(err[0])) < 2e-5  # within the noise, no lag (a 2 ms lag alone would be 0.19 mm)
    assert np.max(np.abs(err[1])) < 0.03 * w * 0.02  # r' within 2 % of its amplitude
    assert np.max(np.abs(err[2])) < 0.03 * w * w * 0.10  # r'' within 10 %
    evaluate(p, 10.0, out)  # after the recording: its last point, at rest
    assert out[0] == pytest.approx(0.03 * math.sin(w * t[-1]), abs=1e-4) and out[1] == 0.0 and out[2] == 0.0


def test_playback_repeats_the_taught_x_position_and_z_force(teach_log, tmp_path):
    """Issue 9 from the paper's claim (ch. II A3): the replay's X position within 1 mm rms of the
    teach log's measured x, its Z force (from the Z pressures) within 10 % rms of the taught force
    beyond the slide's weight; and the peg goes into both holes again, pressing on their bottoms
    with the force it was taught (the plant's surface force, within 10 %)."""
    play = _replay(teach_log, tmp_path)
    T, P = _columns(teach_log), _columns(play)
    n = min(len(T["/rig/state:t_s"]), len(P["/rig/state:t_s"]))
    assert n == len(T["/rig/state:t_s"])  # --from's duration: the whole recording
    e_x = P["/rig/state:x_m"][:n] - T["/rig/state:x_m"][:n]  # against the raw recording, not the smoothed table
    assert math.sqrt(np.mean(e_x**2)) < 1e-3
    weight = 0.8 * 9.81  # festo-2dof-arm's Z slide
    taught = T["/controller/reference:f_dz_n"][:n] + T["/rig/state:f_z_n"][:n]  # the slide's push: Z's own + the hand's
    e_z = P["/controller/estimate:f_az_n"][:n] - taught
    assert math.sqrt(np.mean(e_z**2)) < 0.10 * math.sqrt(np.mean((taught - weight) ** 2))
    # the physical replay: the same surface force where it was taught (the plant's truth of both runs)
    s_t, s_p = T["/sim/truth:f_surface_z_n"][:n], P["/sim/truth:f_surface_z_n"][:n]
    pressed = s_t > 0.8 * s_t.max()
    assert pressed.sum() > 1500  # three presses of about 0.6 s
    assert np.median(s_p[pressed]) == pytest.approx(np.median(s_t[pressed]), rel=0.10)
    x_p, z_p = P["/sim/truth:x_m"], P["/sim/truth:z_m"]
    assert z_p[x_p < -20e-3].min() < -15e-3 and z_p[x_p > 20e-3].min() < -15e-3  # into each hole (surface -10 mm)
    # the report says what was measured here, against the set-points it logged
    from pneumactl.analyze.log_report import analyze

    rep = analyze(read_log(play))["playback"]
    assert rep["x_rms_error_m"] < 1e-3 and rep["z_force_rms_error_ratio"] < 0.10
    assert rep["law"] == "pneumactl" and rep["recording"] == str(teach_log) and rep["recording_complete"] is True
    assert "steps" not in analyze(read_log(play)).get("chapter2", {})  # a taught path is not a step response


def test_the_papers_literal_z_law_leaves_out_the_hands_push(laws_model_arm, tmp_path):
    """law = "paper", taught and replayed on the laws' model of the arm: Z replays the taught
    set-point alone (2 x the load cell + the weight), so the peg presses with its actuator's share
    only, about two thirds of the taught push, and cannot lift out of the first hole against the Z
    slide's friction: X, held by the hole's wall, falls behind. (On the shipped plant, whose Z
    friction is larger, paper check's fig2-16 rows measure both laws.)"""
    teach_log = tmp_path / "teach.mcap"
    assert run_simulation(load_scenario("teach-peg"), laws_model_arm, teach_log, keep=False).exit_status == "success"
    play = _replay(teach_log, tmp_path, "controller.law=paper", rig=laws_model_arm)
    T, P = _columns(teach_log), _columns(play)
    n = min(len(T["/rig/state:t_s"]), len(P["/rig/state:t_s"]))
    s_t, s_p = T["/sim/truth:f_surface_z_n"][:n], P["/sim/truth:f_surface_z_n"][:n]
    first = (T["/rig/state:t_s"][:n] > 2.0) & (T["/rig/state:t_s"][:n] < 2.4)  # pressing into the first hole
    assert np.median(s_p[first]) < 0.85 * np.median(s_t[first])
    replayed = P["/controller/reference:f_dz_n"][:n] - T["/controller/reference:f_dz_n"][:n]
    assert math.sqrt(np.mean(replayed**2)) < 0.5  # the taught set-point (smoothed), without the hand's push
    e_x = P["/rig/state:x_m"][:n] - T["/rig/state:x_m"][:n]
    assert math.sqrt(np.mean(e_x**2)) > 5e-3


def test_playback_from_the_cli_and_its_errors(runner, app, teach_log, tmp_path):
    out = tmp_path / "p.mcap"
    ok = runner.invoke(app, ["sim", "playback", "--from", str(teach_log), "-o", str(out), "--json"])
    assert ok.exit_code == 0, ok.output
    summary = json.loads(ok.stdout)
    assert summary["playback"]["x_rms_error_m"] < 1e-3 and summary["duration_s"] == pytest.approx(10.0)
    none = runner.invoke(app, ["sim", "playback", "-o", str(tmp_path / "a.mcap")])
    assert none.exit_code == 2 and "--from TEACH.mcap" in none.stderr and "Traceback" not in none.output
    other = runner.invoke(app, ["sim", "playback", "--from", str(out), "-o", str(tmp_path / "b.mcap")])
    assert other.exit_code == 65 and "a playback run's log, not a teach run's" in other.stderr
    assert len([line for line in other.stderr.splitlines() if line.strip()]) == 1
    cut = tmp_path / "cut.mcap"  # a teach log cut short (a crash, a full disk): replayed as far as it reads
    cut.write_bytes(teach_log.read_bytes()[:teach_log.stat().st_size // 2])
    part = runner.invoke(app, ["sim", "playback", "--from", str(cut), "-o", str(tmp_path / "f.mcap"), "--json"])
    assert part.exit_code == 3, part.output  # finished, on partial input: data loss
    summary = json.loads(part.stdout)
    assert summary["playback"]["recording_complete"] is False and 2.0 < summary["duration_s"] < 9.0
    assert "the teach log was damaged or unfinished" in part.stderr and (tmp_path / "f.mcap").stat().st_size > 0
    missing = runner.invoke(app, ["sim", "playback", "--from", str(tmp_path / "nope.mcap"), "-o", str(tmp_path / "c.mcap")])
    assert missing.exit_code == 65 and "no such file" in missing.stderr
    wrong = runner.invoke(app, ["sim", "mrac", "--from", str(teach_log), "-o", str(tmp_path / "d.mcap")])
    assert wrong.exit_code == 2 and "--from is playback's" in wrong.stderr
    from pneumactl.rig.recipe import recipes_dir

    other_arm = tmp_path / "my-arm.toml"  # the same arm under another name: taught there, not here
    other_arm.write_text((recipes_dir() / "rigs" / "festo-2dof-arm.toml").read_text()
                         .replace('name = "festo-2dof-arm"', 'name = "my-arm"'))
    taught = tmp_path / "elsewhere.mcap"
    assert runner.invoke(app, ["sim", "teach", "--rig", str(other_arm), "--set", "scenario.duration_s=0.3",
                               "-o", str(taught)]).exit_code == 0
    elsewhere = runner.invoke(app, ["sim", "playback", "--from", str(taught), "-o", str(tmp_path / "e.mcap")])
    assert elsewhere.exit_code == 2 and "was taught on rig my-arm, not festo-2dof-arm" in elsewhere.stderr


def test_live_playback_on_the_simulated_arm(runner, app, teach_log, tmp_path):
    """`pneumactl run playback --rig festo-2dof-arm --from TEACH.mcap`: the same law through the live
    loop and the sim driver (volts in, volts out), 2 s of the replay on the wall clock. Its accuracy
    is the virtual-clock test's below: under a full suite's load the wall clock's late cycles once
    doubled the X error (1.1 mm against 0.5-0.65 mm alone)."""
    out = tmp_path / "live.mcap"
    res = runner.invoke(app, ["run", "playback", "--rig", "festo-2dof-arm", "--from", str(teach_log), "--duration", "2",
                              "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    pb = summary["report"]["playback"]
    assert summary["exit_status"] == "success" and summary["driver"] == "sim"
    assert pb["duration_s"] == pytest.approx(2.0, abs=0.01) and pb["x_rms_error_m"] < 5e-3


def test_live_playback_on_the_virtual_clock_replays_the_teach_run(teach_log, tmp_path):
    """The live path of the playback law on the sim driver, paced by a virtual clock (no VM stall can
    enter): 2 s of the replay track the taught X path and the taught Z push."""
    from test_run_live import VirtualClock

    from pneumactl.analyze.log_report import analyze
    from pneumactl.control.registry import controller_spec
    from pneumactl.hw.pacing import SleepSpinPacer
    from pneumactl.hw.sim import SimDriver
    from pneumactl.rig.recipe import load_rig
    from pneumactl.run.loop import StopRequest, run_live
    from pneumactl.sim.engine import plant_options

    rig = load_rig("festo-2dof-arm")
    sc = load_scenario("playback-peg", [f"controller.recording={json.dumps(str(teach_log))}"])
    law = controller_spec(sc.controller).build(rig, sc.controller_settings, sc.reference, sc)
    x0 = sc.initial_position_m if sc.initial_position_m is not None else law.reference_at(0.0)
    clock = VirtualClock()
    driver = SimDriver(rig, x0_m=x0, seed=sc.seed, plant_options=plant_options(sc, x0), clock=clock,
                       pacer=SleepSpinPacer(clock=clock, sleep=clock.sleep))
    outcome = run_live(rig, sc, law, driver, tmp_path / "live.mcap", 2.0, StopRequest(), clock=clock)
    assert outcome.exit_status == "success", outcome.reason
    pb = analyze(read_log(tmp_path / "live.mcap"))["playback"]
    assert pb["duration_s"] == pytest.approx(2.0, abs=0.01) and pb["x_rms_error_m"] < 1e-3
    # the first 2 s hold the approach, where the plant's Z breakaway (not the laws' friction) shows most;
    # the whole replay's figure is paper check's fig2-16.z-force
    assert pb["z_force_rms_error_ratio"] < 0.15


def test_analyze_plots_a_teach_log_beside_its_playback(runner, app, teach_log, tmp_path):
    """Fig. 2-16 from the two logs: X position, Z force, Z position, each log overlaid."""
    import matplotlib.image

    from pneumactl.analyze.plot import _kind

    play = _replay(teach_log, tmp_path)
    assert _kind(read_log(teach_log)) == "arm" and _kind(read_log(play)) == "arm"
    out = tmp_path / "fig2-16.png"
    res = runner.invoke(app, ["analyze", str(teach_log), str(play), "--plot", str(out)])
    assert res.exit_code == 0, res.output
    height, width = matplotlib.image.imread(out).shape[:2]
    assert height > 0.8 * width  # three stacked panels


@pytest.mark.parametrize("damage", ["cut-50", "cut-99", "flipped"])  # (cut-50: inside its second chunk of three)
def test_playback_of_a_damaged_teach_log_finishes_with_exit_3(runner, app, teach_log, tmp_path, damage):
    data = bytearray(teach_log.read_bytes())
    if damage == "flipped":  # bytes flipped inside a chunk: its CRC fails, the reader resyncs past it
        mid = len(data) // 2
        data[mid:mid + 64] = bytes(b ^ 0xFF for b in data[mid:mid + 64])
    else:
        data = data[:len(data) * int(damage.split("-")[1]) // 100]
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    res = runner.invoke(app, ["sim", "playback", "--from", str(bad), "--set", "scenario.duration_s=0.5",
                              "-o", str(tmp_path / "p.mcap"), "--json"])
    assert res.exit_code == 3, res.output
    assert json.loads(res.stdout)["playback"]["recording_complete"] is False
    lines = [line for line in res.stderr.splitlines() if line.startswith("pneumactl: warning")]
    assert lines == ["pneumactl: warning: the teach log was damaged or unfinished; it was played back as far as "
                     "it reads (exit 3)"]

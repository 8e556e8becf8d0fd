"""Ch. III interaction control (issue 9, first part): the passive impact and force controller
of Eq. (39)/(42) against an unknown stiff wall, the contact and passivity reports, and the
open-loop valve of Lemma 2 for contrast."""

import numpy as np
import pytest

from pneumactl.analyze.contact import contact_report, passivity_report
from pneumactl.rig.differences import law_model_overrides
from pneumactl.rig.recipe import load_rig
from pneumactl.sim.engine import build, simulate
from pneumactl.sim.scenario import load_scenario


def _run(name, *overrides):
    res = simulate(build(load_scenario(name, list(overrides))))
    assert res.fault is None
    return res


def _on_the_laws_model(name, *overrides):
    """The scenario on its rig with every [simulated_plant] difference undone: the law against the
    plant it was designed for. (`paper check` measures the same claims on the shipped, non-model
    plant and says which difference explains a miss: docs/fidelity.md.)"""
    sc = load_scenario(name, list(overrides))
    res = simulate(build(sc, load_rig(sc.rig, law_model_overrides(load_rig(sc.rig)))))
    assert res.fault is None
    return res


def _contact(res):
    return contact_report(res.column("/rig/state", "t_s"), res.column("/rig/state", "f_ext_n"),
                          res.column("/rig/state", "x_m"), res.column("/controller/command", "t_s"),
                          res.column("/controller/command", "x_v_v"))


def test_the_spool_follows_eq42_on_the_pressure_force():
    """x_v(k+1) = x_v(k) + dt (-k0 (F_a - F_d - F_c) - k_d x_v(k)) sample by sample, inside the
    spool's ends, with F_a the pressures' force (Eq. 11): the law is the paper's Eq. (42)."""
    res = _run("impact-40n-damped", "scenario.duration_s=0.4")
    s = res.setup.controller.settings
    f_a = res.column("/rig/state", "f_a_n")
    x_v = res.column("/controller/command", "x_v_v")
    dt = 1e-3
    predicted = x_v[:-1] + dt * (-s["k0"] * (f_a[1:] - s["f_d_n"] - s["coulomb_compensation_n"]) - s["k_d"] * x_v[:-1])
    inside = np.abs(predicted) < 4.99
    assert inside.sum() > 300
    assert np.allclose(x_v[1:][inside], predicted[inside], atol=1e-9)
    u = res.column("/controller/command", "u_main_v")
    assert np.allclose(u, 5.0 + x_v)  # the command is the null plus the spool offset


def test_damped_impact_holds_40_n_and_its_command_settles_far_faster_than_without_kd():
    """ch. III §4 (Figs. 3-8, 3-9, lines 841-861), on the law's model: F_d = 40 N; approach about 0.15 m/s; with k_d the
    final contact force is 40 N within 10 % and the valve command's swing decays at least 3x
    faster than with Eq. (39) alone, whose command is still swinging after 1.5 s."""
    damped, plain = _contact(_on_the_laws_model("impact-40n-damped")), _contact(_on_the_laws_model("impact-40n"))
    c = damped["contacts"][0]
    assert c["final_force_n"] == pytest.approx(40.0, rel=0.10)
    assert c["approach_velocity_m_s"] == pytest.approx(0.15, rel=0.35)
    assert damped["command_decay_time_s"] is not None
    after_contact = 1.5 - plain["contacts"][0]["t_contact_s"]
    assert plain["command_decay_time_s"] is None or plain["command_decay_time_s"] >= 3 * damped["command_decay_time_s"]
    assert after_contact >= 3 * damped["command_decay_time_s"]
    assert damped["count"] == 1 and c["settling_time_s"] is not None


def test_the_two_port_supply_stays_above_its_bound_through_the_impact():
    """Eq. (41): with the weighted storage V = V1 + alpha V2 (alpha = 2 k1 / k0, delta = k1), the
    integral of the two-port supply never falls below -V(0) through approach, impact and hold."""
    res = _run("impact-40n-damped")
    s = res.setup.controller.settings
    rep = passivity_report(res.column("/rig/state", "t_s"), res.column("/controller/command", "x_v_v"),
                           res.column("/rig/state", "f_a_n"), k0=s["k0"], k1=s["k1_n_s_v"],
                           f_d=s["f_d_n"] + s["coulomb_compensation_n"])
    assert rep["two_port_above_bound"]
    assert rep["two_port_integral_min"] >= rep["two_port_bound"]
    assert rep["paper_delta"] < 0 < rep["delta"]  # k0 > k1 fails with x_v in volts; the weighting restores it


def test_an_open_loop_valve_is_not_passive_its_supply_integral_falls_without_bound():
    """Lemma 2 (line 691): a valve held open (x_v = const) into the wall keeps F_a up (rising to
    the stall force), so int -x_v F_a dt falls at least linearly, past any bound, for as long as
    it is held."""
    res = _run("wall-push", "command.1.opening=0.1")  # never back to the null
    t = res.column("/rig/state", "t_s")
    x_v = res.column("/controller/command", "u_main_v") - 5.0
    rep = passivity_report(t, x_v, res.column("/rig/state", "f_a_n"))
    s = np.interp([0.75, 1.0, 1.25, 1.5], rep["trace_t_s"], rep["trace_supply_integral"])
    assert np.all(np.diff(s) < 0)  # still falling at the end
    rates = np.diff(s) / 0.25
    assert np.all(rates[1:] <= 0.9 * rates[0])  # and not slowing down: at least linear in time, unbounded


def test_contact_report_counts_bounces_and_settles_on_a_known_force():
    """A synthetic contact: two 3 ms separations after first touch, then 40 N with a decaying ripple."""
    t = np.arange(0.0, 1.0, 1e-3)
    f = np.where(t >= 0.1, 40.0 + 20.0 * np.exp(-(t - 0.1) / 0.03) * np.cos(60 * (t - 0.1)), 0.0)
    f[(t >= 0.104) & (t < 0.107)] = 0.0
    f[(t >= 0.112) & (t < 0.115)] = 0.0
    x = np.where(t < 0.1, 0.15 * (t - 0.1), 0.0)
    rep = contact_report(t, f, x)
    c = rep["contacts"][0]
    assert rep["count"] == 1 and c["bounces"] == 2
    assert c["t_contact_s"] == pytest.approx(0.1, abs=1e-3)
    assert c["approach_velocity_m_s"] == pytest.approx(0.15, rel=0.01)
    assert c["final_force_n"] == pytest.approx(40.0, abs=0.01)
    # the ripple 20 exp(-t/0.03) is under 5 % of 40 N after 0.03 ln(10) = 69 ms
    assert c["settling_time_s"] == pytest.approx(0.069, abs=0.01)


def test_pressure_smc_tracks_a_10_hz_pressure():
    """ch. III A1/A3 (Fig. 3-13, line 970): chamber a through its 3-way valve follows a 10 Hz set-point
    within 10 % in amplitude and 30 deg in phase (the issue's bands); chamber b holds its set-point."""
    from pneumactl.analyze.contact import pressure_tracking_report

    res = _run("pressure-10hz")
    rep = pressure_tracking_report(res.column("/controller/reference", "t_s"),
                                   {"a": (res.column("/controller/reference", "p_ad_pa"), res.column("/rig/state", "p_a_pa")),
                                    "b": (res.column("/controller/reference", "p_bd_pa"), res.column("/rig/state", "p_b_pa"))})
    assert rep["a"]["amplitude_ratio"] == pytest.approx(1.0, abs=0.10)
    assert rep["a"]["phase_lag_deg"] < 30.0
    assert rep["b"]["rms_error_pa"] < 5e3


def test_impedance_set_points_keep_the_pressure_sum_and_make_f_d():
    """Eq. (55)-(57): P_ad + P_bd = P_sum and P_ad A_a - P_bd A_b - P_atm A_r = F_d, sample by sample."""
    res = _run("impedance-sine-1.5hz", "scenario.duration_s=0.5")
    c, atm = res.setup.rig.cylinder, res.setup.rig.air.p_atm_pa
    p_ad, p_bd = res.column("/controller/reference", "p_ad_pa"), res.column("/controller/reference", "p_bd_pa")
    f_d = res.column("/controller/reference", "f_d_n")
    assert np.allclose(p_ad + p_bd, 400e3)
    assert np.allclose(p_ad * c.a_a_m2 - p_bd * c.a_b_m2 - atm * c.a_r_m2, f_d, atol=1e-6)


def test_impedance_tracks_a_1_5_hz_sine_in_free_space():
    """ch. III A3 B (Fig. 3-14, line 981), on the law's model: +-50 mm at 1.5 Hz, the error after the
    first period under 5 mm (the issue's band)."""
    from pneumactl.analyze import metrics

    res = _on_the_laws_model("impedance-sine-1.5hz")
    m = metrics.tracking_error(res.column("/rig/state", "t_s"), res.column("/controller/reference", "x_d_m"),
                               res.column("/rig/state", "x_m"), after_s=1 / 1.5)
    assert m.max_error_m < 5e-3


def test_impedance_contact_force_rises_with_the_target_inertia():
    """ch. III A3 C (Figs. 3-15 ... 3-17, line 992), on the law's model: the peak contact force rises with m (paper
    17 / 23 / 44 N); with m = 2 kg it is within 35 % of 44 N and the final force within 20 % of
    k (60 - 55.6 mm), the paper's explanation of why it is not zero. (m = 0.5 and 1 kg miss those
    bands on this plant: see docs/fidelity.md, where paper check reports all three.)"""
    reps = {}
    for m in ("0.5", "1", "2"):
        res = _on_the_laws_model(f"impedance-contact-m{m}")
        reps[m] = contact_report(res.column("/rig/state", "t_s"), res.column("/rig/state", "f_ext_n"),
                                 res.column("/rig/state", "x_m"))["contacts"][0]
    peaks = [reps[m]["peak_force_n"] for m in ("0.5", "1", "2")]
    assert peaks[0] < peaks[1] < peaks[2]
    assert peaks[2] == pytest.approx(44.0, rel=0.35)
    assert reps["2"]["final_force_n"] == pytest.approx(3200 * 0.0044, rel=0.20)
    for m in reps.values():
        assert m["approach_velocity_m_s"] == pytest.approx(0.030, rel=0.40)  # the 30 mm/s ramp (m = 2 kg comes in at 40)


def test_live_impedance_contact_trips_nothing_and_a_contact_force_interlock_guards_it(tmp_path):
    """`pneumactl run impedance --rig festo-slt20-3way --scenario impedance-contact-m1`'s live path on
    the simulated rig (shortened past the contact) trips no interlock and reports the contact; the
    same run with the rig's contact-force limit set below the contact force is stopped by it. On the
    virtual clock: a VM stall of a few ms at the contact (measured once in a full suite: 4.3 ms, a
    130 N actuator-force spike) is the machine's, not the law's."""
    from pathlib import Path

    from test_run_live import VirtualClock

    from pneumactl.analyze.log_report import analyze
    from pneumactl.control.registry import controller_spec
    from pneumactl.hw.pacing import SleepSpinPacer
    from pneumactl.hw.sim import SimDriver
    from pneumactl.log.reader import read_log
    from pneumactl.rig.recipe import load_rig, recipes_dir
    from pneumactl.run.loop import StopRequest, run_live
    from pneumactl.sim.engine import plant_options
    from pneumactl.sim.scenario import load_scenario

    def live(rig_path, name):
        rig, sc = load_rig(rig_path), load_scenario("impedance-contact-m1")
        law = controller_spec(sc.controller).build(rig, sc.controller_settings, sc.reference, sc)
        x0 = sc.initial_position_m if sc.initial_position_m is not None else law.reference_at(0.0)
        clock = VirtualClock()
        driver = SimDriver(rig, x0_m=x0, seed=sc.seed, plant_options=plant_options(sc, x0), clock=clock,
                           pacer=SleepSpinPacer(clock=clock, sleep=clock.sleep))
        return run_live(rig, sc, law, driver, tmp_path / name, 2.3, StopRequest(), clock=clock)

    ok = live("festo-slt20-3way", "ok.mcap")
    assert ok.exit_status == "success", ok.reason
    assert analyze(read_log(tmp_path / "ok.mcap"))["contact"]["count"] >= 1
    text = Path(recipes_dir() / "rigs" / "festo-slt20-3way.toml").read_text()
    assert "f_max_n = 100" in text and "f_contact_max_n" not in text
    low = tmp_path / "low-limit.toml"  # the contact limit below the contact's 20 N, the actuator's left at 100 N
    low.write_text(text.replace("f_max_n = 100", "f_max_n = 100\nf_contact_max_n = 10"))
    tripped = live(low, "trip.mcap")
    assert tripped.exit_status == "fail" and tripped.reason.startswith("interlock: contact force")


@pytest.mark.parametrize("stiffness", [1e4, 1e5, 1e6])
@pytest.mark.parametrize("offset_mm", [-5.0, 0.0, 5.0])
def test_sigmoid_contact_presses_with_b_times_the_final_velocity(stiffness, offset_mm):
    """ch. II A2 (Eq. 37-38, Fig. 2-14, lines 472-489): at rest against the wall F_e = b x_d', so the
    contact force is b C4 = 90 N within 10 % for walls of 1e4 ... 1e6 N/m up to 5 mm from where the
    controller expects them -- except a soft wall beyond the estimate: at 1e4 N/m the slide sinks
    9 mm in, |x - x_c| reaches 14 mm and Eq. (37) has left its flat part (measured 104 N). In every
    case the force is b x_d'(x) at the slide's final position within 5 % (the paper's relation)."""
    import math

    res = _run("contact-sigmoid-90n", f"environment.wall_stiffness_n_m={stiffness}",
               f"environment.wall_position_mm={40 + offset_mm}")
    rep = contact_report(res.column("/rig/state", "t_s"), res.column("/rig/state", "f_ext_n"),
                         res.column("/rig/state", "x_m"))
    assert rep["count"] == 1
    final = rep["contacts"][0]["final_force_n"]
    x_end = float(np.median(res.column("/sim/truth", "x_m")[-100:]))
    s = res.setup.controller.settings
    xdot_d = s["c1_m_s"] / (1 + math.exp(-(abs(x_end - s["x_contact_m"]) - s["c2_m"]) / s["c3_m"])) + s["c4_m_s"]
    assert final == pytest.approx(s["b_n_s_m"] * xdot_d, rel=0.05)  # Eq. (37)-(38): F_e = b x_d'
    if not (stiffness == 1e4 and offset_mm > 0):
        assert final == pytest.approx(90.0, rel=0.10)


def test_analyze_plots_the_contact_panels(tmp_path):
    """`analyze --plot` on a contact run draws the paper's panels (force, position, velocity,
    pressures, valve command: Figs. 3-8, 3-9) and says where."""
    import matplotlib.image
    from conftest import REPO
    from typer.testing import CliRunner

    from pneumactl.cli.main import app

    log = REPO / "sample_logs" / "passive-force-impact-40n-damped.mcap"
    out = tmp_path / "impact.png"
    result = CliRunner().invoke(app, ["analyze", str(log), "--plot", str(out)])
    assert result.exit_code == 0, result.output
    assert "wrote plot:" in result.output and out.is_file()
    height, width = matplotlib.image.imread(out).shape[:2]
    assert height > 1.2 * width  # five stacked panels


def test_teach_mode_cancels_x_friction_and_doubles_the_load_cell_on_z():
    """ch. II A3 (line 506): in teach mode Z's force set-point is twice the load cell (plus the Z
    slide's weight) sample by sample; X follows the hand with its friction cancelled, so the hand
    pulls far less than it must on the same path with the valves closed (hand-guide's sealed X);
    and the peg goes down into both holes of the work surface."""
    res = _run("teach-peg")
    s = res.setup.controller.settings
    f_z = res.column("/rig/state", "f_z_n")
    f_dz = res.column("/controller/reference", "f_dz_n")
    assert np.allclose(f_dz, s["z_gain"] * f_z + s["z_weight_n"])
    plant, rows = res.setup.plant, res.data["/sim/truth"]
    x, z = rows[:, plant.truth_index("x_m")], rows[:, plant.truth_index("z_m")]
    assert z[x < -20e-3].min() < -15e-3 and z[x > 20e-3].min() < -15e-3  # into each hole (surface at -10 mm)
    # the load cell joins the handle to the slide: pressed on a hole's bottom, the peg pushes with the
    # hand's force and Z's twice that, 3 x the hand's less the Z slide's friction: the plant's, held
    # still between its sliding Coulomb level and its breakaway (Eq. 1, [simulated_plant] of festo-2dof-arm)
    s_z, h_z = rows[:, plant.truth_index("f_surface_z_n")], rows[:, plant.truth_index("f_z_n")]
    pressed = s_z > 0.8 * s_z.max()
    assert pressed.sum() > 1000
    sp = res.setup.rig.simulated_plant
    pushed = -3.0 * np.median(h_z[pressed])
    assert pushed - sp.axis_z_coulomb_n - sp.axis_z_stribeck_n - 0.5 <= np.median(s_z[pressed]) <= pushed - sp.axis_z_coulomb_n + 0.5
    free = (rows[:, 0] > 0.2) & (rows[:, 0] < 0.9)  # moving along X in free space
    hand_teach = np.abs(rows[free, plant.truth_index("f_hand_x_n")]).mean()
    import tempfile
    from pathlib import Path

    from conftest import REPO

    text = (REPO / "recipes" / "scenarios" / "teach-peg.toml").read_text()
    a, b = text.index("[controller]"), text.index("[plant]")
    text = (text[:a] + text[b:]).replace('controller = "teach"', 'controller = "open-loop"')
    text += '\n[[command]]\nvalve = "*"\nt_s = 0\nopening = 0\n'  # both valves held closed
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "closed.toml").write_text(text)
        closed = _run(str(Path(d) / "closed.toml"))
    rows_c = closed.data["/sim/truth"]
    hand_closed = np.abs(rows_c[free, closed.setup.plant.truth_index("f_hand_x_n")]).mean()
    assert hand_teach < 0.5 * hand_closed

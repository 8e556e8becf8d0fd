"""Chapter II's experimental results (§5, Figs. 2-3, 2-5 ... 2-10), asserted on simulated
runs of festo-slt16 through the metric functions `pneumactl analyze` builds on.

The adaptive estimates start from zero, so step figures are taken once each Coulomb
estimate has adapted on one step in its direction (the first up and the first down step),
and tracking figures after the first period, as the paper's estimates have converged by
then too (Figs. 2-5e-g, 2-6f-h).
"""

import math

import numpy as np
import pytest

from pneumactl.analyze.metrics import frequency_response, step_metrics, tracking_error, value_before_after
from pneumactl.rig.recipe import load_rig
from pneumactl.sim.engine import build, simulate
from pneumactl.sim.scenario import load_scenario

GRAVITY_ERROR_N = 0.73 * 9.81  # ch. II §5: a 0.73 kg part, "the gravity is 7.15 N"


def run(name, *overrides):
    return simulate(build(load_scenario(name, list(overrides))))


FIRST_UP_AND_DOWN_S = 1.5 / 0.3 - 1e-3  # the first two steps of a 0.3 Hz square wave starting low


def _steps(res, after_s):
    t = res.column("/rig/state", "t_s")
    return [m for m in step_metrics(t, res.column("/controller/reference", "x_d_m"), res.column("/rig/state", "x_m"))
            if m.t_step_s > after_s]


def test_each_paper_claim_is_met_or_its_miss_is_explained_by_the_plant():
    """On a plant that is not the controller's model (its own friction, the measured valve of
    Table 2-2, a spool lag, polytropic air: docs/fidelity.md), each chapter II claim is either
    met by our law, or missed and then met once a single difference of the plant from the model
    is undone: the miss is the plant's physics, not a broken law. A miss nothing explains fails."""
    from pneumactl.paper.check import check
    from pneumactl.paper.claims import CLAIMS

    rows = check([c for c in CLAIMS if c.scenario and c.comparison != "report" and c.id.startswith("fig2")])
    for r in rows:
        ours = r["laws"]["pneumactl"]
        if ours["verdict"] == "misses":
            assert "meets with" in ours["why"], (r["id"], ours)
            assert ours["value"] <= 1.25 * r["paper_value"], (r["id"], ours)  # a near miss, not a failure
        else:
            assert ours["verdict"] == "meets", (r["id"], ours)


def test_rise_time_of_the_60_mm_step_is_200_ms():
    # ch. II §5 (line 322): "The rise time (10% to 90%) is about 200 ms for step inputs from -30mm to 30 mm"
    for s in _steps(run("step-60mm"), after_s=FIRST_UP_AND_DOWN_S):
        assert 0.150 <= s.rise_time_s <= 0.250, s
        assert s.overshoot_pct < 1.0


@pytest.mark.parametrize("name", ["payload-step-60mm", "payload-sine-0.5hz"])
def test_payload_change_moves_the_coulomb_estimates_by_the_gravity_error(name):
    res = run(name)
    t = res.column("/controller/estimate", "t_s")
    pos_before, pos_after = value_before_after(t, res.column("/controller/estimate", "f_cpos_hat_n"), 10.0, 1.0)
    neg_before, neg_after = value_before_after(t, res.column("/controller/estimate", "f_cneg_hat_n"), 10.0, 1.0)
    # ch. II §5: the shift is "exactly the gravity compensation error", 0.73 kg x g = 7.15 N (the physics)
    assert pos_after - pos_before == pytest.approx(-GRAVITY_ERROR_N, rel=0.15)
    assert neg_after - neg_before == pytest.approx(GRAVITY_ERROR_N, rel=0.15)
    # before the change each Coulomb estimate lies between the plant's sliding Coulomb level and its
    # breakaway (Coulomb + Stribeck excess): what Eq. (2) can hold of the plant's Eq. (1)-type friction
    fr = load_rig("festo-slt16").friction
    assert fr.coulomb_pos_n - 0.2 <= pos_before <= fr.coulomb_pos_n + fr.stribeck_n + 0.3
    assert fr.coulomb_neg_n - 0.2 <= neg_before <= fr.coulomb_neg_n + fr.stribeck_n + 0.3


def test_the_plants_friction_is_not_the_papers_estimates():
    """The simulated rig's friction must not be the controller's initial or converged estimates:
    otherwise "the estimates converge to 4.2 / 4.1 N" is true by construction."""
    rig, sc = load_rig("festo-slt16"), load_scenario("step-60mm")
    fr, s = rig.friction, sc.controller_settings
    initial = {s["f_cpos_hat0"], s["f_cneg_hat0"]}
    converged = {4.2, 4.1}  # ch. II §5 (line 328), Fig. 2-6g/h
    assert not {fr.coulomb_pos_n, fr.coulomb_neg_n} & (initial | converged)
    assert rig.simulated_plant.valve_characteristic and rig.simulated_plant.spool_time_constant_s > 0
    assert rig.simulated_plant.polytropic_index != rig.air.polytropic_index


def test_a_step_too_small_for_kp_e_alone_settles_through_the_rest_band_rule():
    """A 6 mm step: k_p e M = 2.5 N cannot break the piston's Coulomb friction, and by Eq. (34)
    nothing adapts while it is stuck (sgn x' = 0).  With the scenario's 0.1 mm rest band the
    Coulomb estimate on the error's side grows until it breaks away, and every step after the
    first up and down is made; without the rule the piston stays put."""
    small = ["reference.amplitude_mm=3", "scenario.duration_s=11.66"]  # 7 whole plateaus
    steps = _steps(run("step-60mm", *small), after_s=FIRST_UP_AND_DOWN_S)
    assert len(steps) >= 3 and {s.plateau for s in steps} == {"upper", "lower"}
    for s in steps:  # every step made: within two rest bands (0.13 mm measured against a Stribeck breakaway)
        assert abs(s.steady_state_error_m) <= 0.2e-3, s
    stuck = _steps(run("step-60mm", *small, "controller.rest_band_mm=1000"), after_s=FIRST_UP_AND_DOWN_S)
    assert max(abs(s.steady_state_error_m) for s in stuck) > 5e-3  # a whole 6 mm step not made


@pytest.mark.parametrize("name, frequency_hz", [("force-1hz", 1.0), ("force-20hz", 20.0)])
def test_force_tracking_with_the_rod_fixed(name, frequency_hz):
    res = run(name)
    t = res.column("/rig/state", "t_s")
    fr = frequency_response(t, res.column("/controller/reference", "f_d_n"), res.column("/rig/state", "f_a_n"),
                            frequency_hz, after_s=min(1.0 / frequency_hz, 0.2))
    # the paper: "good force tracking" up to 30 Hz, no number (line 215); ours, amplitude and phase:
    assert abs(fr.amplitude_ratio - 1.0) <= 0.10  # within 10 % in amplitude (our reading of "good")
    assert abs(fr.phase_lag_deg) <= 5.0  # and within 5 degrees in phase (our reading), spool lag and all
    assert abs(res.column("/sim/truth", "x_m")).max() == 0.0  # the rod really is held


def test_position_error_follows_the_reference_model_without_friction_and_saturation():
    """With friction and valve saturation removed (and adaptation off, estimates = truth = 0),
    e'' + kv e' + kp e = 0 (Eq. 21, ch. II): compare with an independent linear simulation."""
    from scipy.signal import lsim

    res = run("step-60mm", "plant.friction=false", "plant.valve_saturation=false", "plant.sensor_noise=false",
              "controller.gamma_viscous=0", "controller.gamma_coulomb_pos=0", "controller.gamma_coulomb_neg=0",
              "controller.velocity_threshold_mm_s=0")
    kp, kv = 400.0, 48.0
    t = res.column("/sim/truth", "t_s")
    e = res.column("/controller/reference", "x_d_m") - res.column("/sim/truth", "x_m")
    i0 = int(np.argmax(np.abs(np.diff(res.column("/controller/reference", "x_d_m"))) > 1e-3)) + 1
    window = slice(i0, i0 + 1500)
    tt = t[window] - t[i0]
    # state space of e'' = -kv e' - kp e from e(0) = 60 mm, e'(0) = 0
    _, e_lin, _ = lsim((np.array([[0.0, 1.0], [-kp, -kv]]), np.zeros((2, 1)), np.array([[1.0, 0.0]]), np.zeros((1, 1))),
                       np.zeros_like(tt), tt, X0=[e[i0], 0.0])
    step = abs(e[i0])
    assert np.max(np.abs(e[window] - e_lin)) < 0.03 * step


def _lyapunov_run(gamma):
    """The MRAC law on an ideal-force plant (F_a = F_d exactly), Eq. (17): then the closed
    loop is exactly Eq. (21)-(23) and V of Eq. (28) must not increase."""
    from pneumactl.control.measurement import MEAS_FIELDS, X_M, XDOT
    from pneumactl.control.mrac import MRAC
    from pneumactl.rig.recipe import load_rig

    rig = load_rig("festo-slt16")
    M, kp, kv, eta = 1.05, 400.0, 48.0, 8.333
    true = np.array([10.0, 4.2, 4.1])  # F_v, F_cpos, F_cneg of the plant
    ctrl = MRAC(rig, kp=kp, kv=kv, eta=eta, gamma_viscous=gamma[0], gamma_coulomb_pos=gamma[1],
                gamma_coulomb_neg=gamma[2], model_mass_kg=M, gravity_comp_mass_kg=M, f_v_hat0_n_s_m=0.0,
                f_cpos_hat0_n=0.0, f_cneg_hat0_n=0.0, kappa_m2=1e-6, phi_n=2.0, fdot_filter_hz=30.0,
                velocity_threshold_m_s=0.0, reference_kind="sine", reference_offset_m=0.0,
                reference_amplitude_m=0.03, reference_frequency_hz=0.5)
    # P B = C^T with C = [eta 1] (Kalman-Yakubovich, ch. II §4); p11 = kp + eta kv makes
    # A^T P + P A = -diag(2 eta kp, 2 (kv - eta)) = -Q, negative definite for 0 < eta < kv
    P = np.array([[kp + eta * kv, eta], [eta, 1.0]])
    g_inv = np.diag(1.0 / np.asarray(gamma))
    dt, h = 1e-3, 1e-5
    x, v = 0.0, 0.0
    meas = np.zeros(len(MEAS_FIELDS))
    vs = []
    g = rig.gravity_along_x_m_s2
    for k in range(4000):
        meas[X_M], meas[XDOT] = x, v
        ctrl.step(meas, dt)
        terms = dict(zip(ctrl.term_names, ctrl.terms))
        a_tilde = true - np.array([ctrl.state[0], ctrl.state[1], ctrl.state[2]])
        X = np.array([terms["e_m"], terms["xdot_d_m_s"] - v])
        vs.append(X @ P @ X + a_tilde @ g_inv @ a_tilde)
        f_d = terms["f_d_n"]
        for _ in range(int(dt / h)):  # ideal actuator: F_a = F_d, Eq. (17) with gravity
            s = np.sign(v)
            friction = true[0] * v + true[1] * max(s, 0.0) + true[2] * min(s, 0.0)
            acc = (f_d - friction + M * g) / M
            x, v = x + h * v, v + h * acc
    return np.array(vs)


def test_lyapunov_function_of_eq28_decreases():
    vs = _lyapunov_run((2000.0, 400.0, 400.0))
    assert np.all(np.linalg.eigvalsh(np.array([[400.0 + 8.333 * 48.0, 8.333], [8.333, 1.0]])) > 0)
    assert vs[-1] < 0.25 * vs[0]
    # V' = -X^T Q X <= 0 (Eq. 31): V never rises over 0.1 s, and a single 1 ms update
    # (explicit Euler, a Coulomb switch inside it) raises it by at most 0.2 % of V(0)
    assert np.all(np.diff(vs[::100]) <= 1e-6 * vs[0])
    assert np.max(np.diff(vs)) < 2e-3 * vs[0]


def test_step_halving_changes_the_metrics_by_less_than_half_a_percent():
    """200 us RK4 sub-steps (5 kHz) against 100 us: rise times, tracking errors and the force
    response change by < 0.5 %.  Noise is off so the runs compare sample by sample.
    Steady-state errors are read through the 16-bit potentiometer channel, in steps of one
    ADC code (3.05 um of stroke), and where the piston sticks within a few codes depends on
    the whole trajectory, not on the step: at 5, 10, 20 and 40 kHz the plateaus differ by
    0-2 codes with no trend.  So they are held to 2 codes (6.1 um, 6 % of the paper's 0.1 mm)
    instead of a relative 0.5 %."""
    def metrics_at(rate_khz):
        common = [f"plant.substep_rate_khz={rate_khz}", "plant.sensor_noise=false"]
        steps = _steps(run("step-60mm", *common), after_s=0.0)
        sine = run("sine-1hz", *common)
        tr = tracking_error(sine.column("/rig/state", "t_s"), sine.column("/controller/reference", "x_d_m"),
                            sine.column("/rig/state", "x_m"), 1.0)
        force = run("force-20hz", *common)
        fr = frequency_response(force.column("/rig/state", "t_s"), force.column("/controller/reference", "f_d_n"),
                                force.column("/rig/state", "f_a_n"), 20.0, 0.2)
        return steps, tr, fr

    pot = load_rig("festo-slt16").sensors["position"]
    code_m = pot.lsb_v * abs(pot.si_per_volt)  # one ADC code of the position channel, in metres
    s5, tr5, fr5 = metrics_at(5)
    s10, tr10, fr10 = metrics_at(10)
    for a, b in zip(s5, s10):
        assert a.rise_time_s == pytest.approx(b.rise_time_s, rel=0.005)
        assert abs(a.steady_state_error_m - b.steady_state_error_m) <= 2 * code_m + 1e-9
    assert tr5.rms_error_m == pytest.approx(tr10.rms_error_m, rel=0.005)
    assert tr5.max_error_m == pytest.approx(tr10.max_error_m, rel=0.005)
    assert fr5.amplitude_ratio == pytest.approx(fr10.amplitude_ratio, rel=0.005)
    assert math.isclose(fr5.phase_lag_deg, fr10.phase_lag_deg, rel_tol=0.005, abs_tol=0.01)

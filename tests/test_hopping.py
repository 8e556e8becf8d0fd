"""Ch. IV hopping (issue 10): the hop and oscillation reports, the energetic laws' own
invariants -- chamber a held on Eq. (44)'s pressure in stance (Eq. 46), both valves sealed in
flight -- the Raibert baseline's sequence and height servo, and `design hop --refine`.
(The paper's periods themselves are checked through `paper check`: test_paper_check.)"""

import numpy as np
import pytest

from pneumactl.analyze.hopping import hopping_report
from pneumactl.sim.engine import build, simulate
from pneumactl.sim.scenario import load_scenario


def test_hop_detection_survives_touchdown_bounce_and_sensor_noise():
    """Ballistic flights of a known length every 0.4 s, each followed by a 3 ms, 0.3 mm bounce of
    the foot, under 0.01 mm of noise: the report finds exactly those hops."""
    dt, g, t_air, period = 1e-3, 9.81, 0.18, 0.4
    t = np.arange(0.0, 4.0, dt)
    y = np.zeros_like(t)
    lifts = np.arange(0.1, 3.7, period)
    for t0 in lifts:
        k = (t >= t0) & (t < t0 + t_air)
        tau = t[k] - t0
        y[k] = 0.5 * g * tau * (t_air - tau)  # up and down in t_air
        bounce = (t >= t0 + t_air + 0.001) & (t < t0 + t_air + 0.004)
        y[bounce] = 0.3e-3
    y += np.random.default_rng(1).normal(0.0, 1e-5, len(t))
    rep = hopping_report(t, np.zeros_like(t), y)
    assert rep["count"] == len(lifts)
    assert rep["steady_t_hop_s"] == pytest.approx(period, abs=dt)
    assert rep["steady_t_air_s"] == pytest.approx(t_air, abs=2 * dt)
    assert rep["steady_foot_clearance_m"] == pytest.approx(g * t_air**2 / 8, rel=0.02)  # the apex of the flight
    assert rep["steady_t_hop_spread"] < 0.02


def test_hop_energetic_holds_eq44_in_stance_seals_in_flight_and_hops():
    res = simulate(build(load_scenario("hop-case-2", ["scenario.duration_s=3"])))
    assert res.fault is None
    pa, contact = res.column("/rig/state", "p_a_pa"), res.column("/controller/estimate", "contact")
    p_ad = res.column("/controller/reference", "p_ad_pa")
    stance = contact > 0.5
    stance[:500] = False  # after the first hops build up
    assert stance.sum() > 500
    # Eq. (46): e' = -lambda1 e with lambda1 = 1000 /s keeps P_a within a fraction of a percent of P_ad(x)
    assert np.median(np.abs(pa - p_ad)[stance] / p_ad[stance]) < 0.005
    flight = contact < 0.5
    null = [vb.valve.null_voltage_v for vb in res.setup.rig.valves]
    for i, vb in enumerate(res.setup.rig.valves):
        u = res.column("/controller/command", f"u_{vb.name}_v")
        assert np.all(u[flight] == null[i])  # m_a' = m_b' = 0 in flight (ch. IV §4): both valves closed
    y = res.column("/sim/truth", "y_m")
    rep = hopping_report(res.column("/rig/state", "t_s"), res.column("/rig/state", "x_m"),
                         res.column("/rig/state", "y_m"))
    assert rep is not None and rep["count"] >= 5 and y.max() > 0.01  # it hops, more than a centimetre


def test_the_energetic_oscillator_reaches_its_40_mm_at_a_regular_period():
    """ch. IV A1 (Fig. 4-21): P_a0 = 450 kPa, x_max = 40 mm on the 5.7 kg cart: the amplitude is
    40 mm within 10 % and the period spreads under 2 % (the issue's targets), from the truth, on the
    law's model of the rig. (On the shipped, leaking plant the mean pressures drift and the period
    with them, 0.680 to 0.664 s over five cycles; paper check reports fig4-21 there.)"""
    from pneumactl.rig.differences import law_model_overrides
    from pneumactl.rig.recipe import load_rig

    sc = load_scenario("oscillator-450kpa")
    res = simulate(build(sc, load_rig(sc.rig, law_model_overrides(load_rig(sc.rig)))))
    assert res.fault is None
    t, x = res.column("/sim/truth", "t_s"), res.column("/sim/truth", "x_m")
    late = t > 2.0  # after the energy has been brought up
    assert x[late].max() == pytest.approx(0.040, rel=0.10)
    assert -x[late].min() == pytest.approx(0.040, rel=0.10)
    up = np.flatnonzero((np.sign(x[:-1]) < 0) & (np.sign(x[1:]) >= 0))
    up = up[t[up] > 2.0]
    periods = np.diff(t[up])
    assert len(periods) >= 4
    assert np.ptp(periods) / np.median(periods) < 0.02


def test_hop_solenoid_charges_a_only_when_under_pressure_seals_in_flight_and_hops():
    """ch. IV §6 on the solenoid hopper: Eq. (66) charges chamber a only below P_ad(x); in flight
    both valves are sealed; the hopper hops."""
    res = simulate(build(load_scenario("hop-solenoid-case-2", ["scenario.duration_s=3"])))
    assert res.fault is None
    rig = res.setup.rig
    contact = res.column("/controller/estimate", "contact") > 0.5
    pa, p_ad = res.column("/rig/state", "p_a_pa"), res.column("/controller/reference", "p_ad_pa")
    s_a = res.column("/controller/command", "s_a")
    s_b = res.column("/controller/command", "s_b")
    assert set(np.unique(s_a)) <= {0.0, 1.0} and set(np.unique(s_b)) <= {-1.0, 0.0, 1.0}
    assert np.all(pa[s_a == 1.0] < p_ad[s_a == 1.0])  # Eq. (66), ch. IV
    assert np.all(s_a[~contact] == 0.0) and np.all(s_b[~contact] == 0.0)  # sealed in flight
    assert (s_b == 1.0).any() and (s_b == -1.0).any() and (s_a == 1.0).any()  # every line is used
    y = res.column("/sim/truth", "y_m")
    rep = hopping_report(res.column("/rig/state", "t_s"), res.column("/rig/state", "x_m"),
                         res.column("/rig/state", "y_m"))
    assert rep is not None and rep["count"] >= 5 and y.max() > 0.01
    assert [vb.command_field for vb in rig.valves] == ["s_a", "s_b"]


def test_bounces_belong_to_their_landing_and_air_and_switchings_are_per_hop():
    """A 25 ms, 3 mm bounce right after each touchdown is counted as that hop's bounce, not a hop;
    the supply mass drawn and the solenoid switchings are summed from one lift-off to the next."""
    dt, g, t_air, period = 1e-3, 9.81, 0.15, 0.4
    t = np.arange(0.0, 3.0, dt)
    y = np.zeros_like(t)
    s_a = np.zeros_like(t)
    lifts = np.arange(0.1, 2.6, period)
    for t0 in lifts:
        k = (t >= t0) & (t < t0 + t_air)
        tau = t[k] - t0
        y[k] = 0.5 * g * tau * (t_air - tau)
        bounce = (t >= t0 + t_air + 0.004) & (t < t0 + t_air + 0.029)
        y[bounce] = 3e-3
        s_a[(t >= t0 + 0.25) & (t < t0 + 0.30)] = 1.0  # one charge pulse a hop: two switchings
    m_supply = 1e-5 * t  # 10 mg/s drawn steadily
    rep = hopping_report(t, np.zeros_like(t), y, t_truth=t, m_supply=m_supply, switch_signals={"s_a": s_a},
                         air={"gas_constant": 287.0, "temperature": 293.0, "supply_pressure": 701325.0,
                              "atmosphere": 101325.0})
    assert rep["count"] == len(lifts) and rep["bounces"] == len(lifts)
    assert rep["steady_t_hop_s"] == pytest.approx(period, abs=dt)
    assert rep["steady_t_air_s"] == pytest.approx(t_air, abs=2 * dt)  # to the first touchdown
    assert rep["air_per_hop_g"] == pytest.approx(1e-5 * period * 1e3, rel=0.01)
    assert rep["valve_switchings_per_hop"] == 2
    # the available energy of that air: m R T ln(P_s / P_atm)
    assert rep["air_energy_per_hop_j"] == pytest.approx(1e-5 * period * 287.0 * 293.0 * np.log(701325 / 101325),
                                                        rel=0.01)


def test_oscillation_report_reads_amplitude_and_period():
    from pneumactl.analyze.hopping import oscillation_report

    t = np.arange(0.0, 6.0, 1e-3)
    x = 0.04 * np.sin(2 * np.pi * t / 0.68) + np.random.default_rng(2).normal(0.0, 1e-5, len(t))
    rep = oscillation_report(t, x)
    assert rep["steady_amplitude_m"] == pytest.approx(0.04, rel=0.01)
    assert rep["steady_period_s"] == pytest.approx(0.68, abs=2e-3)
    assert rep["steady_period_spread"] < 0.01


def _hops_seen(ceiling_m: float, noise_m: float, lsb_m: float = 0.0):
    """Ten 0.20 s flights from x = 30 mm at 1.0 m/s (apex 81 mm) every 0.4 s, read through a sensor with
    this rms noise, ADC step and top end."""
    from pneumactl.analyze.hopping import hopping_report

    t = np.arange(0.0, 4.0, 1e-3)
    phase = np.mod(t, 0.4)
    flying = (phase >= 0.1) & (phase < 0.3)
    tf = phase - 0.1
    x = np.where(flying, 0.03 + 1.0 * tf - 0.5 * 9.81 * tf**2, 0.03 * np.cos(np.pi * (phase - 0.3) / 0.2))
    y = np.where(flying, 1.0 * tf - 0.5 * 9.81 * tf**2, 0.0)
    x = x + np.random.default_rng(3).normal(0.0, noise_m, len(t))
    if lsb_m:
        x = np.round(x / lsb_m) * lsb_m
    return hopping_report(t, np.minimum(x, ceiling_m), y)


def test_a_housing_past_its_sensors_end_has_no_apex_spread():
    """A reading clipped at the sensor's end is not a consistent hopping height (Fig. 4-14's claim): the
    hops past it are flagged, the apex is the sensor's end, and the steady spread is not measured. A
    noisy reading, or a noise-free one on a 16-bit ADC (its apex within one step for about 2 ms), is not."""
    apex = 0.03 + 1.0**2 / (2 * 9.81)
    clipped = _hops_seen(0.075, 1e-5)
    assert clipped["steady_hops"] >= 5 and all(h["apex_at_sensor_end"] for h in clipped["hops"])
    assert clipped["steady_apex_at_sensor_end"] == clipped["steady_hops"] and clipped["steady_apex_spread"] is None
    assert clipped["steady_apex_m"] == pytest.approx(0.075, abs=1e-9)
    for seen in (_hops_seen(1.0, 1e-5), _hops_seen(1.0, 0.0, lsb_m=0.25 / 2**16)):
        assert not any(h["apex_at_sensor_end"] for h in seen["hops"]) and seen["steady_apex_at_sensor_end"] == 0
        assert seen["steady_apex_m"] == pytest.approx(apex, abs=2e-4) and seen["steady_apex_spread"] < 0.01


def test_hop_raibert_thrusts_from_the_bottom_exhausts_in_flight_and_servos_the_height():
    """The baseline's sequence: chamber a charged only in stance after the bottom (x' >= 0), only
    exhausted in flight, b never moved; its height loop brings the housing apex to the asked 70 mm
    (within 10 %, the issue's band for comparing it at the energetic hopper's height). On the laws'
    model of the rig: the shipped plant's leaks vent chamber a below p_vent in flight by themselves."""
    from pneumactl.rig.differences import law_model_overrides
    from pneumactl.rig.recipe import load_rig

    sc = load_scenario("hop-raibert-case-2", ["scenario.duration_s=5"])
    res = simulate(build(sc, load_rig(sc.rig, law_model_overrides(load_rig(sc.rig)))))
    assert res.fault is None
    rig = res.setup.rig
    valve_a = next(vb for vb in rig.valves if vb.connection == "3-way-a")
    valve_b = next(vb for vb in rig.valves if vb.connection == "3-way-b")
    u_a = res.column("/controller/command", valve_a.command_field)
    u_b = res.column("/controller/command", valve_b.command_field)
    null = valve_a.valve.null_voltage_v
    y, xdot = res.column("/rig/state", "y_m"), res.column("/rig/state", "xdot_m_s")
    contact = y <= 0.5e-3
    charging, exhausting = u_a > null, u_a < null
    assert charging.any() and exhausting.any()
    assert np.all(contact[charging]) and np.all(~contact[exhausting])
    starts = np.flatnonzero(charging[1:] & ~charging[:-1]) + 1
    assert len(starts) >= 5 and np.all(xdot[starts] >= 0.0)  # each thrust begins at the bottom of a stance
    assert np.all(u_b == valve_b.valve.null_voltage_v)
    rep = hopping_report(res.column("/rig/state", "t_s"), res.column("/rig/state", "x_m"), y)
    assert rep["steady_apex_m"] == pytest.approx(0.070, rel=0.10)


def test_design_hop_refine_meets_the_asked_periods_and_flies(tmp_path):
    """`design hop --refine` on Case III (0.3 / 0.1 s): within 1 % in at most 8 simulations; the
    refined P_a0 and E_d, flown again through the scenario's own settings, give those periods."""
    import json

    from typer.testing import CliRunner

    from pneumactl.cli.main import app

    runner = CliRunner()
    result = runner.invoke(app, ["design", "hop", "--refine", "--thop", "0.3", "--tair", "0.1", "--json"])
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    assert out["converged"] and out["iterations"] <= 8
    analytic = json.loads(runner.invoke(app, ["design", "hop", "--thop", "0.3", "--tair", "0.1", "--rig",
                                              "bimba-hopper-proportional", "--json"]).stdout)
    assert out["analytic"]["p_a0_pa"] == pytest.approx(analytic["pa0_pa"])  # it starts from Eq. (13)-(35)
    ref = out["refined"]
    assert abs(ref["simulated_t_hop_s"] - 0.3) <= 0.003 and abs(ref["simulated_t_air_s"] - 0.1) <= 0.001
    again = simulate(build(load_scenario("hop-case-3", [f"controller.p_a0_pa={ref['p_a0_pa']!r}",
                                                        f"controller.e_d_j={ref['e_d_j']!r}",
                                                        "scenario.duration_s=3"])))
    rep = hopping_report(again.column("/rig/state", "t_s"), again.column("/rig/state", "x_m"),
                         again.column("/rig/state", "y_m"))
    assert rep["steady_t_hop_s"] == pytest.approx(0.3, rel=0.01)
    assert rep["steady_t_air_s"] == pytest.approx(0.1, rel=0.02)


def test_design_hop_refine_flies_the_controller_settings_it_is_given(runner, app):
    """`design hop --refine --set controller.KEY=VALUE`: every simulation of the refinement flies that setting.
    Its first iteration is the template scenario with the setting at the analytic request, simulated here the
    same way, and it differs from the refinement without it (the stance pump changes case II's hops)."""
    import json

    from pneumactl.rig.recipe import load_rig

    def first(*sets):
        result = runner.invoke(app, ["design", "hop", "--refine", "--controller", "hop-solenoid", "--max-iterations",
                                     "1", "--json", *sets])
        assert result.exit_code in (0, 1), result.output  # (1: not converged in one iteration)
        return json.loads(result.stdout)

    pumped, plain = first("--set", "controller.chamber_a=stance-pump"), first()
    assert pumped["settings"] == ["controller.chamber_a=stance-pump"] and plain["settings"] == []
    sc = load_scenario("hop-solenoid-case-2", ["controller.chamber_a=stance-pump", "controller.t_hop_s=0.4",
                                               "controller.t_air_s=0.2", "scenario.duration_s=3.6"])
    res = simulate(build(sc, load_rig("bimba-hopper")))
    rep = hopping_report(res.column("/rig/state", "t_s"), res.column("/rig/state", "x_m"), res.column("/rig/state", "y_m"))
    assert pumped["steps"][0]["t_hop_s"] == rep["steady_t_hop_s"] and pumped["steps"][0]["t_air_s"] == rep["steady_t_air_s"]
    assert (pumped["steps"][0]["t_hop_s"], pumped["steps"][0]["t_air_s"]) != (plain["steps"][0]["t_hop_s"],
                                                                            plain["steps"][0]["t_air_s"])


def test_design_hop_refine_refuses_what_cannot_be_built():
    from typer.testing import CliRunner

    from pneumactl.cli.main import app

    result = CliRunner().invoke(app, ["design", "hop", "--refine", "--thop", "0.7", "--tair", "0.5"])
    assert result.exit_code == 2 and "half stroke" in result.output and "Traceback" not in result.output


# a live run paced by the wall clock: a stall beside another test's load holds a valve open for it (CI once: a 194 ms
# cycle charged chamber a past the rig's 8 bar and the interlock, rightly, stopped the run), so it runs alone
@pytest.mark.realtime
def test_live_solenoid_hopper_hops_drives_its_lines_and_exhausts_on_stop(tmp_path):
    """`pneumactl run hop-solenoid --rig bimba-hopper --scenario hop-solenoid-case-2` on the
    simulated rig (shortened): it hops, every solenoid line is used (charge, seal, exhaust), no
    interlock trips, and the stop leaves both chambers exhausting (the rig's safe states)."""
    from typer.testing import CliRunner

    from pneumactl.analyze.log_report import NEEDED_COLUMNS, analyze
    from pneumactl.cli.main import app
    from pneumactl.log.reader import read_log

    out = tmp_path / "live.mcap"
    result = CliRunner().invoke(app, ["run", "hop-solenoid", "--rig", "bimba-hopper", "--scenario",
                                      "hop-solenoid-case-2", "--duration", "2.5", "-o", str(out)])
    assert result.exit_code == 0, result.output
    log = read_log(out)
    cmd = log.channels["/controller/command"]
    for line in ("s_a", "s_b"):
        states = set(np.unique(cmd.rows[:, cmd.fields.index(line)]))
        assert states <= {-1.0, 0.0, 1.0} and 1.0 in states
    assert -1.0 in set(np.unique(cmd.rows[:, cmd.fields.index("s_b")]))
    assert log.metadata["pneumactl.run_end"]["exit_status"] == "success"
    assert any(e["message"] == "outputs safe: a exhaust, b exhaust" for e in log.events)
    rep = analyze(read_log(out, columns=NEEDED_COLUMNS))
    assert rep["hopping"]["count"] >= 4


@pytest.mark.parametrize("case, designed_t_hop_s", [(1, 0.35), (2, 0.40), (3, 0.45)])
def test_solenoid_hopper_neither_decays_nor_grows_and_keeps_its_designed_period(case, designed_t_hop_s):
    """ch. IV §6 (Figs. 4-13 ... 4-15, lines 1522-1539): over 20 hops after the first three, the
    housing's apex in the second half is that of the first within 10 % (no decay, no growth),
    and the median hop period is within 15 % of the designed one (the issue's band; the paper's
    experiment: 0.36 / 0.46 / 0.44 s)."""
    res = simulate(build(load_scenario(f"hop-solenoid-case-{case}", ["scenario.duration_s=10"])))
    assert res.fault is None
    rep = hopping_report(res.column("/rig/state", "t_s"), res.column("/rig/state", "x_m"),
                         res.column("/rig/state", "y_m"))
    steady = rep["hops"][3:]
    assert len(steady) >= 20
    apex = np.array([h["apex_m"] for h in steady])
    half = len(apex) // 2
    assert np.median(apex[half:]) == pytest.approx(np.median(apex[:half]), rel=0.10)
    assert rep["steady_t_hop_s"] == pytest.approx(designed_t_hop_s, rel=0.15)


@pytest.mark.parametrize("case", [1, 3])
def test_the_stance_pump_sets_chamber_a_on_eq44_once_a_hop_and_the_hops_are_steady(case):
    """chamber_a = "stance-pump" (pneumactl's, docs/solenoid-hopper.md) on the leaking, non-model
    bimba-hopper: a is charged at most by one shot at the bottom of a stance and exhausted only in
    the upstroke's upper half, never in flight, and the exhaust ends one switching delay early so
    that the valve, still open for the delay, leaves P_a on Eq. (44)'s P_ad at every lift-off
    (within 10 kPa; Eq. 66 leaves it 2-91 kPa above, on a five-hop cycle). So each hop starts
    alike: after the fourth, the issue's targets hold, T_hop spread under 10 % and apex spread
    under 15 % (Eq. 66: 82 % and 139 % in case I)."""
    res = simulate(build(load_scenario(f"hop-solenoid-case-{case}",
                                       ["scenario.duration_s=10", "controller.chamber_a=stance-pump"])))
    assert res.fault is None and res.setup.controller.settings["chamber_a"] == "stance-pump"
    contact = res.column("/controller/estimate", "contact") > 0.5
    pa, p_ad = res.column("/rig/state", "p_a_pa"), res.column("/controller/reference", "p_ad_pa")
    x, s_a = res.column("/rig/state", "x_m"), res.column("/controller/command", "s_a")
    assert np.all(s_a[~contact] == 0.0) and np.all(x[s_a == -1.0] > 0.0)
    lift_offs = np.flatnonzero(contact[:-1] & ~contact[1:])[4:]
    assert len(lift_offs) >= 15
    assert np.abs(pa[lift_offs] - p_ad[lift_offs]).max() < 10e3
    rep = hopping_report(res.column("/rig/state", "t_s"), x, res.column("/rig/state", "y_m"))
    assert rep["steady_t_hop_spread"] < 0.10 and rep["steady_apex_spread"] < 0.15


def test_the_paper_law_keeps_eq66_on_chamber_a():
    """law = "paper" turns pneumactl's changes off, the stance pump among them."""
    res = simulate(build(load_scenario("hop-solenoid-case-1", ["scenario.duration_s=0.05", "controller.law=paper",
                                                               "controller.chamber_a=stance-pump"])))
    assert res.setup.controller.settings["chamber_a"] == "eq66"

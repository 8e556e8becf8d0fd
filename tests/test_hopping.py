"""Ch. IV hopping (issue 10, first part): the hop report's detection, and the energetic law's
own invariants -- chamber a held on Eq. (44)'s pressure in stance (Eq. 46), both valves sealed
in flight."""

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
    40 mm within 10 % and the period spreads under 2 % (the issue's targets), from the truth."""
    res = simulate(build(load_scenario("oscillator-450kpa")))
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
    both valves are sealed; the hopper hops (its steadiness is not yet the paper's: see issue 10)."""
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

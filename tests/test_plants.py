"""The plants of issue 8 checked against physics and the paper's relations, not against their
own numbers: energy of lossless runs (Eq. 3 and 73, ch. IV), the small-amplitude period of
Eq. (13), ch. IV, ballistic flight, a force held against a wall, a spool's time constant and a
solenoid's mass balance."""

import math

import numpy as np
import pytest

from pneumactl.physics.energy import Oscillator, chamber_potential_energy, stiffness
from pneumactl.plant.base import OPENING, POLY, build_plant
from pneumactl.plant.valve_set import V_POS, ValveSet
from pneumactl.rig.differences import law_model_overrides
from pneumactl.rig.recipe import load_rig
from pneumactl.sim.engine import build, simulate
from pneumactl.sim.scenario import load_scenario


def _sealed(rig, substeps, options):
    plant = build_plant(rig, substeps, options)
    ValveSet(rig, plant.chambers).prepare(plant.chamber_in)  # flow laws set, every opening 0
    return plant


def _integrate(plant, seconds, dt=1e-3):
    rows = []
    for k in range(int(round(seconds / dt)) + 1):
        rows.append(plant.truth(k * dt).copy())
        plant.advance(k * dt, dt)
    return np.array(rows)


def _columns(plant, rows, *names):
    return [rows[:, plant.truth_fields.index(n)] for n in names]


def hopper_energy(rig, plant, rows):
    """Eq. (3), ch. IV on the relative position r = x - y (the chambers follow the piston), plus
    what the foot adds: its kinetic energy, m g y and the ground spring of Eq. (62)."""
    c, g, gamma, p_atm = rig.cylinder, rig.gravity_m_s2, plant.p[POLY], rig.air.p_atm_pa
    big_m, m, k_g = rig.load.total_mass_kg, rig.load.foot_mass_kg, rig.ground.stiffness_n_m
    x, y, xd, yd, pa, pb = _columns(plant, rows, "x_m", "y_m", "xdot_m_s", "ydot_m_s", "p_a_pa", "p_b_pa")
    r = x - y
    eq3 = (0.5 * big_m * xd**2 + chamber_potential_energy(pa, c.v_mid_a_m3 + c.a_a_m2 * r, p_atm, gamma)
           + chamber_potential_energy(pb, c.v_mid_b_m3 - c.a_b_m2 * r, p_atm, gamma) + p_atm * c.a_r_m2 * r
           + big_m * g * x)  # Eq. (3), ch. IV
    return eq3 + 0.5 * m * yd**2 + m * g * y + np.where(y < 0.0, 0.5 * k_g * y**2, 0.0)


def test_sealed_frictionless_hopper_on_its_foot_conserves_eq3_energy_and_oscillates_at_eq13():
    # the law's model (tight, its ground), lossless: no ground damping ...
    rig = load_rig("bimba-hopper", [*law_model_overrides(load_rig("bimba-hopper")), "ground.damping_n_s_m=0",
                                    "simulated_plant.ground_damping_n_s_m=0"])
    plant = _sealed(rig, 20, {"friction": False, "x0_m": 1e-3})  # ... no seal friction (b = 0), 1 mm off
    rows = _integrate(plant, 10.0)
    e = hopper_energy(rig, plant, rows)
    assert np.max(np.abs(e - e[0])) <= 1e-6 * abs(e[0])
    (x,) = _columns(plant, rows, "x_m")
    assert np.ptp(x) == pytest.approx(2e-3, rel=0.05)  # it really oscillates about its equilibrium
    centre = 0.5 * (x.max() + x.min())
    s = np.sign(x - centre)
    i = np.flatnonzero(np.diff(s) != 0)
    crossings = rows[i, 0] - (x[i] - centre) / (x[i + 1] - x[i]) * 1e-3
    period = 2.0 * np.median(np.diff(crossings))
    c = rig.cylinder
    osc = Oscillator(rig.load.total_mass_kg, c.a_a_m2, c.a_b_m2, c.v_mid_a_m3, c.v_mid_b_m3, plant.p[POLY],
                     rig.air.p_atm_pa, rig.gravity_m_s2)
    k_stiff = stiffness(plant.params["p_a0_pa"], osc)  # Eq. (13), ch. IV
    assert period == pytest.approx(2 * math.pi * math.sqrt(rig.load.total_mass_kg / k_stiff), rel=0.02)


def _drop(overrides=(), rig_overrides=()):
    """The drop on the law's model of the hopper (tight chambers, Eq. 62's ground), whose energy is Eq. 3's."""
    sc = load_scenario("hopper-drop", list(overrides))
    law_model = law_model_overrides(load_rig("bimba-hopper"))
    setup = build(sc, load_rig("bimba-hopper", [*law_model, *rig_overrides]))
    res = simulate(setup)
    assert res.fault is None
    rows = res.data["/sim/truth"]
    return setup, rows, hopper_energy(setup.rig, setup.plant, rows)


def test_dropped_hopper_flies_ballistically_then_loses_energy_only_in_contact():
    g = 9.81
    setup, rows, e = _drop(["plant.friction=false"])
    rig, plant = setup.rig, setup.plant
    t, x, y = rows[:, 0], *_columns(plant, rows, "x_m", "y_m")
    airborne = y > 0.0
    touchdown = int(np.argmin(airborne))
    assert t[touchdown] == pytest.approx(math.sqrt(2 * 0.030 / g), abs=1.5e-3)  # from 30 mm: t = sqrt(2 h / g)
    flight = slice(0, touchdown)
    assert np.ptp(e[flight]) <= 1e-9 * abs(e[0])  # nothing is lost in the air
    assert np.all(np.diff(e) <= 1e-9 * abs(e[0]))  # and never gained
    impact = (rig.load.total_mass_kg + rig.load.foot_mass_kg) * g * 0.030  # the fall's energy at touchdown
    assert e[-1] < e[0] - 0.1 * impact  # the ground contact took a good part of it (Eq. 62's damper)
    # it bounces: in the next flight the centre of mass rises v0^2 / (2 g) above where it left the ground
    m_big, m = rig.load.total_mass_kg, rig.load.foot_mass_kg
    xd, yd = _columns(plant, rows, "xdot_m_s", "ydot_m_s")
    z, v = (m_big * x + m * y) / (m_big + m), (m_big * xd + m * yd) / (m_big + m)
    edges = np.flatnonzero(np.diff(airborne.astype(int)))
    flights = [(a + 1, b) for a, b in zip(edges[1::2], edges[2::2])]  # (the foot also chatters on the ground)
    lift, land = max(flights, key=lambda f: f[1] - f[0])
    assert land - lift > 50  # a real flight, tens of ms
    assert np.max(z[lift:land + 1]) - z[lift] == pytest.approx(v[lift] ** 2 / (2 * g), rel=0.01)
    assert np.ptp(e[lift:land + 1]) <= 1e-9 * abs(e[0])
    # with seal friction the housing's rebound on its air spring loses energy too
    _, rows_b, e_b = _drop()
    assert e_b[-1] < e[-1] and np.all(np.diff(e_b) <= 1e-9 * abs(e_b[0]))


def test_launched_hopper_reaches_the_apex_and_lands_when_gravity_says():
    g, v0, h0 = 9.81, 0.5, 0.030
    setup, rows, e = _drop(["plant.friction=false", f"initial.xdot_m_s={v0}", f"initial.ydot_m_s={v0}"])
    plant = setup.plant
    t = rows[:, 0]
    x, y = _columns(plant, rows, "x_m", "y_m")
    m_big, m = setup.rig.load.total_mass_kg, setup.rig.load.foot_mass_kg
    z = (m_big * x + m * y) / (m_big + m)  # the centre of mass
    apex = int(np.argmax(z))
    assert t[apex] == pytest.approx(v0 / g, abs=1.5e-3)
    assert z[apex] - z[0] == pytest.approx(v0**2 / (2 * g), rel=0.01)
    touchdown = int(np.argmin(y > 0.0))
    assert t[touchdown] == pytest.approx((v0 + math.sqrt(v0**2 + 2 * g * h0)) / g, abs=1.5e-3)


def test_sealed_lossless_oscillator_keeps_eq73_energy_and_eq13_period():
    rig = load_rig("bimba-oscillator", [*law_model_overrides(load_rig("bimba-oscillator")),
                                        "friction.coulomb_pos_n=0", "friction.coulomb_neg_n=0"])
    plant = _sealed(rig, 5, {"friction": False, "x0_m": 2e-3, "p_a0_pa": 3e5, "polytropic_index": 1.4})
    rows = _integrate(plant, 10.0)
    c, gamma, p_atm = rig.cylinder, 1.4, rig.air.p_atm_pa
    big_m = rig.load.total_mass_kg
    x, xd, pa, pb = _columns(plant, rows, "x_m", "xdot_m_s", "p_a_pa", "p_b_pa")
    e = (0.5 * big_m * xd**2 + chamber_potential_energy(pa, c.v_mid_a_m3 + c.a_a_m2 * x, p_atm, gamma)
         + chamber_potential_energy(pb, c.v_mid_b_m3 - c.a_b_m2 * x, p_atm, gamma)
         + p_atm * c.a_r_m2 * x)  # Eq. (73), ch. IV with x0 = 0
    assert np.max(np.abs(e - e[0])) <= 1e-6 * abs(e[0])
    s = np.sign(x)
    i = np.flatnonzero(np.diff(s) != 0)
    period = 2.0 * np.median(np.diff(rows[i, 0] - x[i] / (x[i + 1] - x[i]) * 1e-3))
    osc = Oscillator(big_m, c.a_a_m2, c.a_b_m2, c.v_mid_a_m3, c.v_mid_b_m3, gamma, p_atm, 0.0)
    k_stiff = stiffness(3e5, osc)  # Eq. (13), ch. IV with g = 0 (ch. IV A1)
    assert period == pytest.approx(2 * math.pi * math.sqrt(big_m / k_stiff), rel=0.02)


def test_a_force_held_against_a_wall_penetrates_f_over_k():
    force, k_wall, x_wall = 40.0, 2e5, 0.02
    rig = load_rig("festo-slt20")
    plant = build_plant(rig, 10, {"friction": False, "x0_m": x_wall, "wall": (x_wall, k_wall, 300.0),
                                  "p_a0_pa": rig.air.p_atm_pa, "p_b0_pa": rig.air.p_atm_pa})
    ValveSet(rig, plant.chambers).prepare(plant.chamber_in)
    plant.chamber_in[:, OPENING] = -1e-6  # both chambers open to the exhaust: no actuator force
    plant.set_external_force(force)  # F pushes the rod into the wall
    rows = _integrate(plant, 1.0)
    x, f_ext = _columns(plant, rows, "x_m", "f_ext_n")
    assert x[-1] - x_wall == pytest.approx(force / k_wall, rel=0.01)
    assert f_ext[-1] == pytest.approx(force, rel=0.01)  # the load cell's truth: the wall's push on the rod


def test_the_load_cell_reads_the_plants_contact_force_within_its_noise():
    res = simulate(build(load_scenario("wall-push")))
    rig = res.setup.rig
    truth = res.column("/sim/truth", "f_ext_n")
    measured = res.column("/rig/state", "f_ext_n")
    cell = next(s for s in rig.sensors.values() if s.measures == "f_ext")
    noise_n = cell.noise_rms_v * abs(cell.si_per_volt)
    lsb_n = cell.lsb_v * abs(cell.si_per_volt)
    assert truth.max() > 20 * noise_n  # the push really reached the wall
    # the reading of step j is taken at the end of step j - 1, where truth row j is taken
    err = measured[1:] - truth[1:]
    assert np.sqrt(np.mean(err**2)) <= 1.2 * math.hypot(noise_n, lsb_n / math.sqrt(12))
    assert abs(np.mean(err)) <= 5 * noise_n / math.sqrt(len(err)) + lsb_n


def _linear_valve_set(rig):
    vs = ValveSet(rig, ("a", "b"))
    vs.lut_a[0] = (vs.lut_u[0] - 5.0) * 1e-6  # a linear area map: the area is as first order as the spool
    return vs


def test_a_proportional_valves_area_steps_to_63_percent_at_its_spool_time_constant():
    rig = load_rig("festo-slt16", ["simulated_plant.spool_time_constant_ms=4"])
    vs = _linear_valve_set(rig)
    vs.reset(closed=True)
    cin = np.zeros((2, 5))
    dt, tau = 1e-5, 4e-3
    area = []
    for _ in range(2000):  # 20 ms = 5 tau
        vs.actuate(np.array([7.0]), dt, cin)
        area.append(np.interp(vs.state[0, V_POS], vs.lut_u[0], vs.lut_a[0]))
    area = np.array(area) / (2.0 * 1e-6)
    t = (np.arange(len(area)) + 1) * dt
    assert np.interp(1 - math.exp(-1), area, t) == pytest.approx(tau, rel=0.05)
    assert area[-1] == pytest.approx(1.0, abs=0.01)


def test_a_second_order_spool_overshoots_as_its_damping_says():
    rig = load_rig("festo-slt16", ["simulated_plant.valve_characteristic=\"catalogue\""])
    from dataclasses import replace

    vb = rig.valves[0]
    valve = replace(vb.valve, spool_bandwidth_hz=100.0, spool_damping=0.5)
    rig = replace(rig, valves=(replace(vb, valve=valve),), simulated_plant=replace(rig.simulated_plant,
                                                                                  spool_time_constant_s=None))
    vs = _linear_valve_set(rig)
    vs.reset(closed=True)
    cin = np.zeros((2, 5))
    spool = []
    for _ in range(3000):
        vs.actuate(np.array([6.0]), 1e-5, cin)
        spool.append(vs.state[0, V_POS])
    overshoot = (max(spool) - 6.0) / 1.0
    zeta = 0.5
    assert overshoot == pytest.approx(math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)), rel=0.05)


def test_a_solenoid_charging_a_sealed_chamber_moves_the_mass_that_pv_over_rt_says():
    rig = load_rig("bimba-hopper")
    plant = build_plant(rig, 20, {"polytropic_index": 1.0})  # isothermal: m = P V / (R T) exactly
    vs = ValveSet(rig, plant.chambers)
    vs.reset(closed=True)
    vs.prepare(plant.chamber_in)
    c, air = rig.cylinder, rig.air
    (x, y, pa, m0) = [float(v[0]) for v in _columns(plant, plant.truth(0.0)[None, :], "x_m", "y_m", "p_a_pa",
                                                 "m_supply_kg")]

    def chamber_mass():
        row = plant.truth(0.0)
        r = row[plant.truth_index("x_m")] - row[plant.truth_index("y_m")]
        return row[plant.truth_index("p_a_pa")] * (c.v_mid_a_m3 + c.a_a_m2 * r) / (air.gas_constant_j_kg_k *
                                                                                     air.temperature_k)

    before = chamber_mass()
    for k in range(40):  # valve a charges for 40 ms (after its switching delay), b stays sealed
        vs.actuate(np.array([1.0, 0.0]), 1e-3, plant.chamber_in)
        plant.advance(k * 1e-3, 1e-3)
    drawn = plant.truth(0.0)[plant.truth_index("m_supply_kg")] - m0
    assert drawn > 0
    assert chamber_mass() - before == pytest.approx(drawn, rel=0.01)
    assert plant.truth(0.0)[plant.truth_index("x_m")] > x  # the charge lifted the housing


def test_sealed_frictionless_arm_on_the_hands_spring_conserves_its_energy():
    """The 2-DOF arm with its valves closed, no friction, the hand a pure spring to a fixed point
    off the tool: kinetic + both axes' chamber energies (Eq. 3, ch. IV) + the rod terms + the Z
    weight + the hand spring is constant."""
    rig = load_rig("festo-2dof-arm")
    k_hand = 3000.0
    plant = _sealed(rig, 5, {"friction": False, "polytropic_index": 1.4,
                             "hand": (k_hand, 0.0, ((0.0, 0.01, -0.005),))})
    rows = _integrate(plant, 5.0)
    x, xd, pa, pb, z, zd, pc, pd = _columns(plant, rows, "x_m", "xdot_m_s", "p_a_pa", "p_b_pa", "z_m", "zdot_m_s",
                                            "p_c_pa", "p_d_pa")
    p_atm, g, gamma = rig.air.p_atm_pa, 9.81, 1.4
    cx, cz = rig.cylinder, rig.axis_z.cylinder
    m_z = rig.axis_z.moving_mass_kg
    m_x = rig.load.total_mass_kg + m_z

    def chambers(c, s, p1, p2):
        return (chamber_potential_energy(p1, c.v_mid_a_m3 + c.a_a_m2 * s, p_atm, gamma)
                + chamber_potential_energy(p2, c.v_mid_b_m3 - c.a_b_m2 * s, p_atm, gamma) + p_atm * c.a_r_m2 * s)

    e = (0.5 * m_x * xd**2 + 0.5 * m_z * zd**2 + chambers(cx, x, pa, pb) + chambers(cz, z, pc, pd) + m_z * g * z
         + 0.5 * k_hand * ((0.01 - x) ** 2 + (-0.005 - z) ** 2))
    assert np.ptp(x) > 1e-3 and np.ptp(z) > 1e-3  # both axes move on the hand's pull
    assert np.max(np.abs(e - e[0])) <= 1e-6 * abs(e[0])


def test_the_z_load_cell_reads_the_hands_push():
    res = simulate(build(load_scenario("hand-guide")))
    rig = res.setup.rig
    truth, measured = res.column("/sim/truth", "f_z_n"), res.column("/rig/state", "f_z_n")
    cell = rig.sensors["load_cell"]
    noise_n = cell.noise_rms_v * abs(cell.si_per_volt)
    assert truth.min() < -5.0  # the hand pressed down on the tool
    err = measured[1:] - truth[1:]
    assert np.sqrt(np.mean(err**2)) <= 1.2 * math.hypot(noise_n, cell.lsb_v * abs(cell.si_per_volt) / math.sqrt(12))


def test_the_arms_work_surface_holds_the_tool_except_over_its_hole():
    """ch. II A3 (Fig. 2-16): pressed down, the tool stops on the surface (sinking only F/k into it)
    away from the hole, goes below the surface only over the hole, and the Z load cell between the
    handle and the slide carries the hand's push alone (the surface pushes the peg, not the handle)."""
    from conftest import REPO

    text = (REPO / "recipes" / "scenarios" / "hand-guide.toml").read_text()
    start, end = text.index("[[hand_point]]"), text.index("[[command]]")
    path_and_surface = "".join(
        f"[[hand_point]]\nt_s = {t}\nx_mm = {x}\nz_mm = {z}\n\n" for t, x, z in ((0, 0, 0), (0.5, 0, -20), (1.5, 15, -20),
                                                                               (2.5, 30, -20)))
    path_and_surface += ("[work_surface]\nz_mm = -5\nstiffness_n_m = 1.0e5\ndamping_n_s_m = 100\n\n"
                         "[[hole]]\nx_min_mm = 10\nx_max_mm = 20\ndepth_mm = 15\n\n")
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        sc_path = Path(d) / "peg.toml"
        sc_path.write_text(text[:start] + path_and_surface + text[end:])
        res = simulate(build(load_scenario(str(sc_path))))
    assert res.fault is None
    plant, rows = res.setup.plant, res.data["/sim/truth"]
    x, z, f_z, s_z, h = (rows[:, plant.truth_index(n)] for n in ("x_m", "z_m", "f_z_n", "f_surface_z_n", "t_s"))
    away = (x < 10e-3 - 5e-3) | (x > 20e-3 + 5e-3)
    assert np.all(z[away] >= -5e-3 - s_z[away] / 1e5 - 1e-4)  # on the surface, sunk only F/k into it
    assert s_z[away].max() > 5.0  # it was pressed on
    assert z[(x >= 10e-3) & (x <= 20e-3)].min() < -5e-3 - 2e-3  # over the hole the peg went in
    from pneumactl.plant.arm import hand_force

    zdot = rows[::50, plant.truth_index("zdot_m_s")]
    xdot = rows[::50, plant.truth_index("xdot_m_s")]
    hz_full = np.array([hand_force(t, xi, zi, vx, vz, plant.p)[1]
                        for t, xi, zi, vx, vz in zip(h[::50], x[::50], z[::50], xdot, zdot)])
    assert np.allclose(f_z[::50], hz_full, atol=1e-9)  # the load cell: the hand's push only


def test_a_holes_walls_hold_the_peg_in_x_below_the_surface():
    """The surface force law itself: in the hole and below the surface top, a peg 1 mm past the
    hole's edge is pushed back by k * 1 mm; above the surface there is no wall."""
    from pneumactl.plant import arm
    from pneumactl.rig.recipe import load_rig as _load

    plant = arm.build(_load("festo-2dof-arm"), 1, {"surface": (0.0, 1e5, 0.0, ((0.010, 0.020, 0.015),))})
    fx, fz = arm.surface_force(0.021, -0.005, 0.0, 0.0, plant.p)
    assert fx == pytest.approx(-1e5 * 0.001) and fz == 0.0  # against the wall at 20 mm, above the hole's bottom
    fx, fz = arm.surface_force(0.009, -0.005, 0.0, 0.0, plant.p)
    assert fx == pytest.approx(1e5 * 0.001)  # the other wall
    fx, fz = arm.surface_force(0.030, -0.001, 0.0, 0.0, plant.p)
    assert fx == 0.0 and fz == pytest.approx(1e5 * 0.001)  # off the hole: the surface pushes up, no wall
    fx, fz = arm.surface_force(0.015, -0.016, 0.0, 0.0, plant.p)
    assert fx == 0.0 and fz == pytest.approx(1e5 * 0.001)  # at the bottom of the hole

"""The compiled scalar kernels agree with the numpy forms of the same equations."""

import numpy as np
import pytest

from pneumactl.physics import kernels
from pneumactl.physics.friction import asymmetric_friction, stribeck_asymmetric_friction, stribeck_friction
from pneumactl.physics.orifice import chamber_mass_flow, flow_constants, psi

K, C1, C2, CR = 1.4, *flow_constants(1.4, 287.0)


def test_psi_kernel_matches_eq9():
    for pu in (2e5, 6e5, 7.01325e5):
        for ratio in np.linspace(0.0, 1.2, 121):
            expected = float(psi(pu, pu * ratio, 0.29, 293.0))
            assert kernels.psi(pu, pu * ratio, 0.29, 293.0, K, C1, C2, CR) == pytest.approx(expected, rel=1e-12, abs=1e-15)


def test_chamber_flow_kernel_matches_eq6_8():
    for area in (-3e-6, -1e-8, 0.0, 2e-6):
        for p in (1.0e5, 2.5e5, 6.9e5):
            expected = float(chamber_mass_flow(area, p, 7.01325e5, 1.01325e5, 0.29, 293.0))
            got = kernels.chamber_mass_flow(area, p, 7.01325e5, 1.01325e5, 0.29, 293.0, K, C1, C2, CR)
            assert got == pytest.approx(expected, rel=1e-12, abs=1e-18)


def test_friction_kernels_match_eq1_eq2():
    for v in (-0.2, -1e-3, 0.0, 2e-3, 0.3):
        assert kernels.sliding_friction(v, 0, 10.0, 4.2, 4.1, 0.0, 1.0) == pytest.approx(asymmetric_friction(v, 10.0, 4.2, 4.1))
        assert kernels.sliding_friction(v, 1, 10.0, 3.0, 3.0, 2.0, 0.01) == pytest.approx(
            stribeck_friction(v, 3.0, 2.0, 0.01, 10.0))
        assert kernels.sliding_friction(v, 2, 12.0, 3.4, 3.0, 1.0, 0.005) == pytest.approx(
            stribeck_asymmetric_friction(v, 12.0, 3.4, 3.0, 1.0, 0.005))
    # model 2 is Eq. (1)'s Stribeck excess on Eq. (2)'s levels: fast, it is Eq. (2); slow, Coulomb + excess
    assert stribeck_asymmetric_friction(1.0, 12.0, 3.4, 3.0, 1.0, 0.005) == pytest.approx(12.0 + 3.4)
    assert stribeck_asymmetric_friction(-1e-9, 12.0, 3.4, 3.0, 1.0, 0.005) == pytest.approx(-(3.0 + 1.0), abs=1e-6)


def test_benchmark_python_plant_is_the_same_plant():
    """The solve_ivp baseline of the benchmark and the compiled plant give the same derivative."""
    from pneumactl.bench.sim import physics_core_rhs
    from pneumactl.plant.cylinder import _derivatives
    from pneumactl.sim.engine import build
    from pneumactl.sim.scenario import load_scenario

    setup = build(load_scenario("step-60mm"))
    rhs = physics_core_rhs(setup)
    out = np.zeros(5)
    for y in ([0.01, 0.2, 3e5, 2.5e5, 0.0], [-0.02, -0.1, 1.5e5, 5e5, 0.0], [0.0, 0.5, 6.9e5, 1.1e5, 0.0]):
        for area in (-2e-6, 1e-6):
            cin = setup.plant.chamber_in.copy()
            setup.valves.prepare(cin)
            cin[0, 0], cin[1, 0] = area, -area  # a 4-way valve's openings, Eq. (7), ch. II
            _derivatives(np.array(y), setup.plant.p, cin, out)
            assert np.allclose(rhs(np.array(y), area, -area), out, rtol=1e-9, atol=1e-12)


def test_plant_flow_is_eq8_in_its_domain_and_reverses_beyond_it():
    ps, patm = 7.01325e5, 1.01325e5
    for area in (-2e-6, 2e-6):
        for p in (1.2e5, 4e5, 6.9e5):
            assert kernels.plant_mass_flow(area, p, ps, patm, 0.29, 293.0, K, C1, C2, CR) == \
                kernels.chamber_mass_flow(area, p, ps, patm, 0.29, 293.0, K, C1, C2, CR)
    assert kernels.plant_mass_flow(2e-6, 8e5, ps, patm, 0.29, 293.0, K, C1, C2, CR) < 0  # blows back into the supply
    assert kernels.plant_mass_flow(-2e-6, 0.8e5, ps, patm, 0.29, 293.0, K, C1, C2, CR) > 0  # draws in air
    # continuous through the supply and atmospheric pressures
    for area, p0 in ((2e-6, ps), (-2e-6, patm)):
        lo = kernels.plant_mass_flow(area, p0 * (1 - 1e-9), ps, patm, 0.29, 293.0, K, C1, C2, CR)
        hi = kernels.plant_mass_flow(area, p0 * (1 + 1e-9), ps, patm, 0.29, 293.0, K, C1, C2, CR)
        assert abs(lo - hi) < 1e-6


@pytest.mark.parametrize("scenario", ["payload-step-60mm", "force-20hz"])
def test_compiled_blocks_match_the_python_step_path_exactly(scenario, monkeypatch):
    """The engine's compiled block loop runs the controllers' own kernels: the results are
    identical, sample for sample, to calling controller.step from Python."""
    from pneumactl.sim.engine import build, simulate
    from pneumactl.sim.scenario import load_scenario

    sc = load_scenario(scenario, ["scenario.duration_s=12"] if scenario.startswith("payload") else [])
    fast = simulate(build(sc))
    setup = build(sc)
    monkeypatch.setattr(type(setup.controller), "compiled", None)  # force the per-step path
    slow = simulate(setup)
    for topic in fast.data:
        assert np.array_equal(fast.data[topic], slow.data[topic]), topic
    assert [e[0] for e in fast.events] == [e[0] for e in slow.events]


def test_the_plant_valves_spool_step_reaches_63_percent_at_its_time_constant():
    """The simulated rig's valve (the `sim` driver) with the recipe's first-order spool lag: after a
    step of the command the spool has made 1 - 1/e of its travel at t = tau (within 5 %), and the
    orifice is always the valve's area at where the spool is (the MPYE's round ports make that
    area a nonlinear function of the spool, so it is the spool that is first order)."""
    import math

    from pneumactl.hw.sim import SimDriver
    from pneumactl.plant.base import OPENING
    from pneumactl.plant.valve_set import V_POS
    from pneumactl.rig.recipe import load_rig

    rig = load_rig("festo-slt16", ['simulated_plant.valve_characteristic="catalogue"'])
    tau = rig.simulated_plant.spool_time_constant_s
    assert tau > 0
    now = [0.0]
    drv = SimDriver(rig, noise=False, clock=lambda: now[0])
    drv.open()
    drv.t_plant = drv.t_start = 0.0
    drv.write([7.0])  # from the 5 V null: 40 % of the travel
    dt = tau / 200
    spool = {}
    valves = drv.valves
    for k in range(1, 1001):
        now[0] = k * dt
        before = valves.state[0, V_POS]
        drv._advance()
        spool[k] = valves.state[0, V_POS]
        mid = 0.5 * (before + spool[k])  # the orifice sees the step's mean spool position
        area = drv.plant.chamber_in[0, OPENING]
        assert area == pytest.approx(float(np.interp(mid, valves.lut_u[0], valves.lut_a[0])), rel=1e-3, abs=1e-12)
        assert drv.plant.chamber_in[1, OPENING] == -area  # the 4-way valve's other side, Eq. (7), ch. II
    assert (spool[200] - 5.0) / (7.0 - 5.0) == pytest.approx(1 - math.exp(-1), rel=0.05)
    assert (spool[1000] - 5.0) / (7.0 - 5.0) == pytest.approx(1.0, abs=0.01)  # settled after 5 tau
    drv.close()


def test_interp_kernel_is_numpys_interp_to_the_bit():
    """The laws' and valves' table lookups: numpy's value exactly, at grid points, between them,
    beyond both ends, on flat pieces and repeated grid values (a valve's dead band), and NaN."""
    from pneumactl.plant.valve_set import LUT_POINTS

    rng = np.random.default_rng(3)
    u = np.linspace(0.0, 10.0, LUT_POINTS)
    area = np.where(np.abs(u - 5.0) < 0.3, 0.0, np.tanh(u - 5.0) * 2e-5)  # a dead band of repeated areas
    grids = [(u, area), (area.copy(), u), (np.array([0.0, 1.0, 1.0, 2.0, 5.0]), np.array([3.0, -1.0, 4.0, 4.0, 0.5]))]
    for xp, fp in grids:
        xp = np.maximum.accumulate(xp)  # increasing, with ties
        xs = np.concatenate([xp, rng.uniform(xp[0] - 1.0, xp[-1] + 1.0, 2000),
                             [xp[0] - 1e-300, xp[-1] + 1e-300, np.nan, np.inf, -np.inf]])
        got = np.array([kernels.interp(float(x), xp, fp) for x in xs])
        np.testing.assert_array_equal(got, np.interp(xs, xp, fp))

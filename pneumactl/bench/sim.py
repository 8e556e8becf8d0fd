"""Simulation performance, measured side by side in one run (issue: simulation engine).

    python -m pneumactl.bench.sim [--repeats 7]

Prints medians and ratios:
* one row per plant model (its shipped scenario, 10 s), interleaved with the others, as a
  multiple of real time and as a ratio to the single cylinder measured in the same rounds;
* the step-60mm scenario (10 s) at the converged sub-step, as a multiple of real time,
  excluding process start-up;
* the same plant (the same derivative function) integrated by scipy's solve_ivp between
  the 1 kHz controller updates, and the speed ratio;
* `pneumactl sim mrac --rig festo-slt16 --scenario step-60mm` end to end (a new process);
* the cost of writing the log, per control sample, as a share of the 1 ms period;
* `pneumactl --help` start-up time.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bench_engine(repeats: int) -> tuple[float, float]:
    from ..sim.engine import build, simulate
    from ..sim.scenario import load_scenario

    sc = load_scenario("step-60mm")
    simulate(build(sc))  # compile / load the kernels
    setups = [build(sc) for _ in range(repeats)]
    it = iter(setups)
    wall = _median_time(lambda: simulate(next(it)), repeats)
    return wall, sc.duration_s


# one scenario per plant model, 10 s each (controller, scenario, rig)
PLANT_RUNS = {
    "cylinder": ("step-60mm", None),
    "wall": ("wall-push", None),
    "hopper": ("hopper-drop", None),
    "oscillator": ("oscillator-free", None),
    "arm": ("hand-guide", None),
}


def bench_plants(repeats: int, seconds: float = 10.0) -> dict[str, tuple[float, float, int]]:
    """Each plant's scenario run for ``seconds``, the runs interleaved (one of each plant per
    round) so a noisy machine slows them alike: plant -> (median wall time [s], simulated s,
    sub-step rate [Hz])."""
    from ..sim.engine import build, simulate
    from ..sim.scenario import load_scenario

    scenarios = {name: load_scenario(sc, [f"scenario.duration_s={seconds}"]) for name, (sc, _) in PLANT_RUNS.items()}
    for name, sc in scenarios.items():
        simulate(build(sc))  # compile / load the kernels
    times: dict[str, list[float]] = {name: [] for name in scenarios}
    for _ in range(repeats):
        for name, sc in scenarios.items():
            setup = build(sc)
            t0 = time.perf_counter()
            simulate(setup)
            times[name].append(time.perf_counter() - t0)
    return {name: (statistics.median(times[name]), seconds, int(sc.substep_rate_hz)) for name, sc in scenarios.items()}


def physics_core_rhs(setup):
    """The plant written with the package's numpy physics functions, as a user of the
    library would write it for solve_ivp (same equations as plant/cylinder.py)."""
    from types import SimpleNamespace

    from ..physics.chamber import pressure_rate
    from ..physics.cylinder import actuator_force, end_stop_force
    from ..physics.friction import stribeck_asymmetric_friction
    from ..physics.orifice import chamber_mass_flow, psi
    from ..plant import base
    from ..plant import cylinder as c

    p, rig = setup.plant.p, setup.rig
    geo = rig.cylinder
    cf = setup.valves.chamber_setup[0, 1]
    prm = SimpleNamespace(p_supply_pa=p[base.P_S], p_atm_pa=p[base.P_ATM], temperature_k=p[base.TEMP],
                          discharge_coefficient=cf, mass_kg=p[c.MASS], gravity_along_x_m_s2=p[c.G_X],
                          x_min_m=p[c.X_MIN], x_max_m=p[c.X_MAX], stop_stiffness_n_m=p[c.STOP_K],
                          stop_damping_n_s_m=p[c.STOP_B], friction_model=int(p[c.FRICTION_MODEL]),
                          stribeck_n=p[c.F_STRIBECK], stick_velocity_m_s=p[c.V_STICK], coulomb_pos_n=p[c.F_CPOS],
                          coulomb_neg_n=p[c.F_CNEG], viscous_n_s_m=p[c.F_V], stribeck_velocity_m_s=p[c.V_STRIBECK],
                          polytropic_index=p[base.POLY])

    def _flow(area, p_, prm):
        # Eq. (6)-(8), plus the reverse flows of the plant (kernels.plant_mass_flow)
        ps, pe, cf, t = prm.p_supply_pa, prm.p_atm_pa, prm.discharge_coefficient, prm.temperature_k
        if area == 0.0:
            return 0.0
        if area >= 0:
            return chamber_mass_flow(area, p_, ps, pe, cf, t) if p_ <= ps else -area * psi(p_, ps, cf, t)
        return chamber_mass_flow(area, p_, ps, pe, cf, t) if p_ >= pe else -area * psi(pe, p_, cf, t)

    def rhs(y, area_a, area_b):
        x, v, pa, pb, _ = y
        va, vb = geo.volumes(x)
        mdot_a = _flow(area_a, pa, prm)
        mdot_b = _flow(area_b, pb, prm)
        f = (actuator_force(pa, pb, geo.a_a_m2, geo.a_b_m2, prm.p_atm_pa) + prm.mass_kg * prm.gravity_along_x_m_s2
             + end_stop_force(x, v, prm.x_min_m, prm.x_max_m, prm.stop_stiffness_n_m, prm.stop_damping_n_s_m))
        excess = prm.stribeck_n if prm.friction_model == 2 else 0.0  # breakaway above Coulomb (Eq. 1)
        if abs(v) < prm.stick_velocity_m_s and -prm.coulomb_neg_n - excess <= f <= prm.coulomb_pos_n + excess:
            acc = -v / 1e-3  # Karnopp hold, as the compiled plant
        else:
            acc = (f - stribeck_asymmetric_friction(v, prm.viscous_n_s_m, prm.coulomb_pos_n, prm.coulomb_neg_n, excess,
                                                    prm.stribeck_velocity_m_s)) / prm.mass_kg
        dva, dvb = geo.volume_rates(v)
        return [v, acc, pressure_rate(pa, va, dva, mdot_a, prm.polytropic_index),
                pressure_rate(pb, vb, dvb, mdot_b, prm.polytropic_index),
                (max(mdot_a, 0.0) if area_a > 0 else 0.0) + (max(mdot_b, 0.0) if area_b > 0 else 0.0)]

    return rhs


def bench_solve_ivp(sim_seconds: float, compiled_rhs: bool) -> float:
    """Wall time per simulated second with solve_ivp between controller updates.

    The right-hand side is the plant written with the numpy physics functions (the
    model a user of the library would hand to solve_ivp), or the engine's own compiled
    derivative."""
    from types import SimpleNamespace

    from scipy.integrate import solve_ivp

    from ..plant.base import OPENING
    from ..plant.cylinder import _derivatives
    from ..plant.valve_set import actuate
    from ..sim import engine
    from ..sim.scenario import load_scenario

    sc = load_scenario("step-60mm", [f"scenario.duration_s={sim_seconds}"])
    setup = engine.build(sc)
    out = np.zeros_like(setup.plant.s)
    python_rhs = physics_core_rhs(setup)

    def advance_ivp(s, p_, cin, dt):
        def rhs(_t, y):
            if not compiled_rhs:
                return python_rhs(y, cin[0, OPENING], cin[1, OPENING])
            _derivatives(y, p_, cin, out)
            return out.copy()

        sol = solve_ivp(rhs, (0.0, dt), s.copy(), method="RK45", rtol=1e-6, atol=[1e-9, 1e-7, 1.0, 1.0, 1e-12])
        s[:] = sol.y[:, -1]

    # run the engine's loop with the plant step swapped for solve_ivp (pure Python wrapper)
    original = engine.step_functions
    compiled = original(setup.plant)

    def actuate_py(j, command, area_term, ideal, t, dt, n_sub, vprm, vstate, lut_u, lut_a, cin, s, p_, scratch,
                   truth_rows, term_rows, terms, sources, table, normals, sensor_buf, slots, pipe_state, pipe_prm,
                   meas_rows, row):
        term_rows[j, :] = terms
        actuate(command, vprm, vstate, lut_u, lut_a, dt, np.nan, cin)
        setup.plant.truth_kernel(t, s, p_, cin, truth_rows[j])
        advance_ivp(s, p_, cin, dt)
        compiled.measure(s, p_, cin, sources, table, normals[j], sensor_buf[0], sensor_buf[1], sensor_buf[2], slots,
                         t + dt, pipe_state, pipe_prm, dt, meas_rows[j + 1], row)

    engine.step_functions = lambda plant, law=None: SimpleNamespace(measure=compiled.measure,
                                                                    actuate_and_measure=actuate_py)
    engine.COMPILED_BLOCKS = False
    try:
        t0 = time.perf_counter()
        engine.simulate(setup)
        wall = time.perf_counter() - t0
    finally:
        engine.step_functions = original
        engine.COMPILED_BLOCKS = True
    return wall / sim_seconds


def bench_end_to_end(repeats: int) -> float:
    with tempfile.TemporaryDirectory() as d:
        cmd = [sys.executable, "-m", "pneumactl", "sim", "mrac", "--rig", "festo-slt16", "--scenario", "step-60mm",
               "-o", str(Path(d) / "run.mcap"), "--force"]
        subprocess.run(cmd, check=True, capture_output=True)  # warm the numba cache
        return _median_time(lambda: subprocess.run(cmd, check=True, capture_output=True), repeats)


def bench_log_writing(repeats: int) -> tuple[float, int]:
    from ..log.writer import RunLogWriter
    from ..sim.engine import build, simulate
    from ..sim.scenario import load_scenario

    res = simulate(build(load_scenario("step-60mm")))
    n = len(res.data["/rig/state"])
    with tempfile.TemporaryDirectory() as d:
        def write():
            w = RunLogWriter(Path(d) / "w.mcap", {"bench": "log"})
            for topic, fields in res.channels.items():
                w.add_channel(topic, fields)
            for k in range(0, n, 1000):
                for topic, rows in res.data.items():
                    w.append(topic, rows[k:k + 1000])
                w.flush()
            w.close({"exit_status": "success"})

        write()
        return _median_time(write, repeats), n


def bench_help(repeats: int) -> float:
    cmd = [sys.executable, "-m", "pneumactl", "--help"]
    subprocess.run(cmd, check=True, capture_output=True)
    return _median_time(lambda: subprocess.run(cmd, check=True, capture_output=True), repeats)


def measure(tiny: bool = False) -> list:
    """The table rows of this benchmark (`python -m pneumactl.bench`); tiny: a second's worth, for the test."""
    from .table import Row

    repeats, seconds, ivp_s = (1, 0.3, 0.02) if tiny else (7, 10.0, 1.0)
    plants = bench_plants(repeats, seconds)
    base = plants["cylinder"][1] / plants["cylinder"][0]
    rows = [Row("sim", f"{name} plant ({PLANT_RUNS[name][0]}, {rate / 1e3:g} kHz sub-steps)", s_sim / w, "x real time",
                ">= 400", "cylinder", s_sim / w / base) for name, (w, s_sim, rate) in plants.items()]
    wall, sim_s = bench_engine(repeats)
    bench_solve_ivp(0.02, compiled_rhs=True)  # warm: the derivative's first call from Python compiles it (about 1.5 s)
    ivp = bench_solve_ivp(ivp_s, compiled_rhs=True)
    rows.append(Row("sim", "engine against solve_ivp on the same compiled derivative", ivp / (wall / sim_s), "x",
                    ">= 40", "solve_ivp RK45 rtol 1e-6, x real time", 1.0 / ivp))
    rows.append(Row("sim", "pneumactl sim mrac step-60mm, end to end", bench_end_to_end(max(1, repeats // 2)), "s",
                    "<= 3"))
    log_wall, n = bench_log_writing(repeats)
    rows.append(Row("sim", "log writing per control sample", log_wall / n / 1e-3 * 100, "% of 1 ms", "<= 2"))
    rows.append(Row("sim", "pneumactl --help start-up", bench_help(repeats) * 1e3, "ms", "<= 300"))
    return rows


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--ivp-seconds", type=float, default=1.0, help="simulated seconds for the solve_ivp run")
    ap.add_argument("--plants-only", action="store_true", help="only the per-plant rows")
    a = ap.parse_args(argv)
    plants = bench_plants(a.repeats)
    base = plants["cylinder"][1] / plants["cylinder"][0]
    print("plant        scenario          sub-steps   median wall   x real time   vs cylinder (target >= 200x)")
    for name, (w, s_sim, rate) in plants.items():
        print(f"{name:<12} {PLANT_RUNS[name][0]:<17} {rate / 1e3:>5g} kHz   {w * 1e3:>8.1f} ms   {s_sim / w:>9.0f}x   "
              f"{s_sim / w / base:>8.2f}")
    if a.plants_only:
        return
    wall, sim_s = bench_engine(a.repeats)
    rt = sim_s / wall
    ivp_per_s = bench_solve_ivp(a.ivp_seconds, compiled_rhs=False)
    bench_solve_ivp(0.02, compiled_rhs=True)  # warm (the derivative's first call from Python compiles it)
    ivp_compiled_per_s = bench_solve_ivp(a.ivp_seconds, compiled_rhs=True)
    e2e = bench_end_to_end(max(3, a.repeats // 2))
    log_wall, n = bench_log_writing(a.repeats)
    help_s = bench_help(a.repeats)
    per_sample = log_wall / n
    print(f"step-60mm, {sim_s:g} s at 5 kHz RK4 sub-steps: median {wall * 1e3:.1f} ms  ->  {rt:.0f}x real time "
          f"(target >= 200x)")
    print(f"same plant in Python with solve_ivp (RK45, rtol 1e-6) between 1 kHz updates: {1.0 / ivp_per_s:.1f}x "
          f"real time  ->  engine is {ivp_per_s / (wall / sim_s):.0f}x faster (target >= 40x)")
    print(f"  (solve_ivp with the compiled derivative: {1.0 / ivp_compiled_per_s:.1f}x real time, engine "
          f"{ivp_compiled_per_s / (wall / sim_s):.0f}x faster)")
    print(f"pneumactl sim mrac --rig festo-slt16 --scenario step-60mm, end to end: median {e2e:.2f} s (target <= 3 s)")
    print(f"log writing: {per_sample * 1e6:.1f} us per control sample (5 channels)  ->  {per_sample / 1e-3 * 100:.2f} % "
          f"of the 1 ms period (target <= 2 %)")
    print(f"pneumactl --help: median {help_s * 1e3:.0f} ms (target <= 300 ms)")


if __name__ == "__main__":
    main()

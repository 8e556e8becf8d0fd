"""`pneumactl design`: hopper, oscillator and impedance calculators."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Optional

import typer

from ..errors import UsageError
from .common import (
    ProgressBar,
    console,
    fmt,
    handle_errors,
    new_app,
    overlay_sets,
    print_json,
    styled,
    table,
    warn_lines,
)

app = new_app(help="Design calculators: hopper (ch. IV §3), oscillator (ch. IV A1), impedance (ch. III A2).",
                  no_args_is_help=True)

JSON_OPT = Annotated[bool, typer.Option("--json", help="One JSON object on stdout (keys documented in docs/json.md).")]


def _require_finite(**options: float | list[float]) -> None:
    """nan and inf are not designs: refuse them by the option's name."""
    for name, value in options.items():
        for v in value if isinstance(value, list) else [value]:
            if not math.isfinite(v):
                raise UsageError(f"--{name} must be a finite number, not {v:g}")


def _end_infeasible(problems: list[str]) -> None:
    """A design that cannot be built is exit 2 (after its numbers were printed or given as
    JSON): the first problem on the error line, any others as warnings."""
    if not problems:
        return
    warn_lines(problems[1:])
    typer.echo(f"pneumactl: error: the design cannot be built: {problems[0]}", err=True)
    raise typer.Exit(2)


def _results_table(title: str, rows: list[tuple[str, float, str, str]]):
    t = table(title, ["quantity", "value", "unit", "from"])
    for name, value, unit, how in rows:
        t.add_row(name, fmt(value), unit, how)
    return t


@app.command("hop")
@handle_errors
def hop(thop: Annotated[float, typer.Option("--thop", help="Desired full hopping period T_hop [s] (default: Case II of ch. IV §5-6).")] = 0.4,
        tair: Annotated[float, typer.Option("--tair", help="Desired flight time T_air [s] (default: Case II).")] = 0.2,
        rig: Annotated[Optional[str], typer.Option(help="Hopper rig name or recipe path (default bimba-hopper; with --refine the controller's: bimba-hopper-proportional for hop-energetic).")] = None,
        refine: Annotated[bool, typer.Option("--refine", help="Correct P_a0 and E_d by simulating the hopper until its steady T_hop and T_air are within --tolerance of the asked ones.")] = False,
        controller: Annotated[Optional[str], typer.Option(help="With --refine: the controller that flies it (hop-energetic, the default, or hop-solenoid).")] = None,
        tolerance: Annotated[float, typer.Option(help="With --refine: the relative miss of T_hop and T_air accepted.")] = 0.01,
        max_iterations: Annotated[int, typer.Option(help="With --refine: simulations at most.")] = 8,
        overlay: Annotated[Optional[Path], typer.Option("--overlay", metavar="OVERLAY.toml", help="With --refine: "
                                                        "a recipe overlay (identify --write) for the simulated hopper.")] = None,
        set_: Annotated[Optional[list[str]], typer.Option("--set", metavar="controller.KEY=VALUE", help="With --refine: "
                                                          "a setting of the controller that flies it, e.g. "
                                                          "controller.chamber_a=stance-pump; repeatable.")] = None,
        as_json: JSON_OPT = False):
    """Hopper parameters from a desired hop period and flight time (ch. IV, Eq. 15-35)."""
    from ..design.hopper import HopperInputs, design_hopper
    from ..rig.recipe import load_rig

    _require_finite(thop=thop, tair=tair)
    if refine:
        _refine(thop, tair, rig, controller or "hop-energetic", tolerance, max_iterations, as_json, overlay, set_)
        return
    if set_:
        raise UsageError("--set sets the controller that flies the design in a simulation: it needs --refine")
    if overlay is not None:
        raise UsageError("--overlay sets the simulated plant: it needs --refine (the analytic design uses the recipe)")
    if controller is not None:
        raise UsageError("--controller chooses who flies the design in a simulation: it needs --refine")
    r = load_rig(rig or "bimba-hopper")
    if r.load.foot_mass_kg is None:
        raise UsageError(f"rig {r.name} has no load.foot_mass: it is not a hopper")
    c = r.cylinder
    inp = HopperInputs(
        m_housing_kg=r.load.total_mass_kg, m_piston_kg=r.load.foot_mass_kg, a_a_m2=c.a_a_m2, a_b_m2=c.a_b_m2,
        v_mid_a_m3=c.v_mid_a_m3, v_mid_b_m3=c.v_mid_b_m3, gamma=r.air.heat_capacity_ratio,
        p_atm_pa=r.air.p_atm_pa, p_supply_pa=r.air.p_supply_pa, g_m_s2=r.gravity_m_s2,
        t_hop_s=thop, t_air_s=tair, half_stroke_m=c.stroke_m / 2.0)
    d = design_hopper(inp)
    if as_json:
        out = d.to_json()
        out["rig"] = r.name
        out["feasible"] = not d.warnings
        print_json(out)
        _end_infeasible(d.warnings)
        return
    rows = [
        ("T2, compression period", d.t2_s, "s", "root of Eq. (34)"),
        ("T1, launch period", d.t1_s, "s", "Eq. (33)"),
        ("K_stiff", d.k_stiff_n_m, "N/m", "Eq. (26)"),
        ("x(t1), lift-off position", d.x_t1_m * 1e3, "mm", "Eq. (27)"),
        ("x'(t1), launch velocity", d.xdot_t1_m_s, "m/s", "Eq. (29)"),
        ("h, hop height", d.h_m * 1e3, "mm", "Eq. (30)"),
        ("P_a0", d.pa0_pa / 1e3, "kPa abs", "Eq. (15)"),
        ("P_b0", d.pb0_pa / 1e3, "kPa abs", "Eq. (8)"),
        ("E_d, desired energy", d.e_d_j, "J", "Eq. (35)"),
    ]
    con = console()
    con.print(_results_table(f"Hopper design for T_hop = {thop:g} s, T_air = {tair:g} s on {r.name} "
                             "(ch. IV §3)", rows))
    con.print(f"M = {inp.m_housing_kg:g} kg, m = {inp.m_piston_kg:g} kg, V_mida = {inp.v_mid_a_m3 * 1e6:.3f} cm3, "
              f"V_midb = {inp.v_mid_b_m3 * 1e6:.3f} cm3, supply {inp.p_supply_pa / 1e3:.1f} kPa abs")
    if not d.warnings:
        con.print(styled(("feasible:", "green"), " pressures within atmosphere..supply, motion within the stroke"))
    _end_infeasible(d.warnings)


def _refine(thop: float, tair: float, rig: str | None, controller: str, tolerance: float, max_iterations: int,
            as_json: bool, overlay: "Path | None" = None, settings=None) -> None:
    from ..rig.recipe import load_rig
    from ..study.refine import TEMPLATES, check_settings, refine_hop, refined_json

    if controller not in TEMPLATES:
        raise UsageError(f"--controller {controller}: refine flies {' or '.join(TEMPLATES)}")
    if not (math.isfinite(tolerance) and 0.0 < tolerance < 0.5):
        raise UsageError("--tolerance must be a fraction between 0 and 0.5 (0.01: 1 %)")
    if not 1 <= max_iterations <= 50:
        raise UsageError("--max-iterations must be 1 ... 50")
    if not 0.0 < tair < thop:
        raise UsageError(f"--tair ({tair:g} s) must be positive and shorter than --thop ({thop:g} s)")
    settings = check_settings(controller, settings)
    r = load_rig(rig or {"hop-energetic": "bimba-hopper-proportional", "hop-solenoid": "bimba-hopper"}[controller],
                 overlay_sets(overlay))
    if r.load.foot_mass_kg is None:
        raise UsageError(f"rig {r.name} has no load.foot_mass: it is not a hopper")
    con = console(stderr=as_json)
    bar = ProgressBar("refine", max_iterations)
    rows = []

    def show(step) -> None:
        e_hop, e_air = step.error(thop, tair)
        rows.append(step)
        con.print(f"  iteration {step.iteration}: P_a0 {step.p_a0_pa / 1e3:.2f} kPa, E_d {step.e_d_j:.4f} J -> "
                  f"T_hop {step.t_hop_s:.4f} s ({e_hop * 100:+.2f} %), T_air {step.t_air_s:.4f} s ({e_air * 100:+.2f} %)")
        bar.update(step.iteration, f"T_hop {e_hop * 100:+.1f} %, T_air {e_air * 100:+.1f} %")

    try:
        result = refine_hop(controller, r, thop, tair, tolerance=tolerance, max_iterations=max_iterations,
                            progress=show, settings=settings)
    finally:
        bar.stop()
    out = refined_json(result)
    if as_json:
        print_json(out)
    else:
        a, b = out["analytic"], out["refined"]
        t = table(f"Refined hopper design for T_hop = {thop:g} s, T_air = {tair:g} s on {r.name}, flown by {controller}",
                  ["quantity", "analytic (Eq. 13-35)", "refined", "unit"])
        t.add_row("P_a0", fmt(a["p_a0_pa"] / 1e3), fmt(b["p_a0_pa"] / 1e3), "kPa abs")
        t.add_row("P_b0", fmt(a["p_b0_pa"] / 1e3), fmt(b["p_b0_pa"] / 1e3), "kPa abs")
        t.add_row("E_d", fmt(a["e_d_j"]), fmt(b["e_d_j"]), "J")
        t.add_row("simulated T_hop", fmt(a["simulated_t_hop_s"], 4), fmt(b["simulated_t_hop_s"], 4), "s")
        t.add_row("simulated T_air", fmt(a["simulated_t_air_s"], 4), fmt(b["simulated_t_air_s"], 4), "s")
        con.print(t)
        con.print(f"fly it: --set controller.p_a0_kpa={b['p_a0_pa'] / 1e3:.3f} --set controller.e_d_j={b['e_d_j']:.5f}")
    if not out["converged"]:
        typer.echo(f"pneumactl: error: not within {tolerance * 100:g} % after {out['iterations']} simulations "
                   f"(best: T_hop {_pct_err(out, 't_hop_error')}, T_air {_pct_err(out, 't_air_error')})", err=True)
        raise typer.Exit(1)


def _pct_err(out: dict, key: str) -> str:
    return f"{out['refined'][key] * 100:+.2f} %"


@app.command("oscillator")
@handle_errors
def oscillator(pa0: Annotated[float, typer.Option("--pa0", help="Equilibrium pressure of chamber a, P_a0 [Pa abs].")],
               xmax: Annotated[float, typer.Option("--xmax", help="Desired amplitude x_max [m].")],
               rig: Annotated[str, typer.Option(help="Oscillator rig name or recipe path.")] = "bimba-oscillator",
               as_json: JSON_OPT = False):
    """Desired energy E_d (Eq. 77), stiffness and natural frequency of the horizontal oscillator."""
    from ..design.oscillator import OscillatorInputs, design_oscillator
    from ..rig.recipe import load_rig

    _require_finite(pa0=pa0, xmax=xmax)
    r = load_rig(rig)
    if r.orientation != "horizontal":
        raise UsageError(f"rig {r.name} is {r.orientation}: the oscillator design (ch. IV A1, Eq. 13 with g = 0) "
                         "is for a horizontal cylinder")
    c = r.cylinder
    inp = OscillatorInputs(r.load.total_mass_kg, c.a_a_m2, c.a_b_m2, c.v_mid_a_m3, c.v_mid_b_m3,
                           r.air.heat_capacity_ratio, r.air.p_atm_pa, r.air.p_supply_pa, pa0, xmax, c.stroke_m / 2.0)
    d = design_oscillator(inp)
    if as_json:
        out = d.to_json()
        out["rig"] = r.name
        out["feasible"] = not d.warnings
        print_json(out)
        _end_infeasible(d.warnings)
        return
    rows = [
        ("P_b0", d.pb0_pa / 1e3, "kPa abs", "static balance, Eq. (74)"),
        ("E_d, desired energy", d.e_d_j, "J", "Eq. (77)"),
        ("K_stiff", d.k_stiff_n_m, "N/m", "Eq. (13), g = 0"),
        ("natural frequency", d.natural_frequency_hz, "Hz", "sqrt(K_stiff/M)/2pi, Eq. (14)"),
        ("period", 1.0 / d.natural_frequency_hz, "s", "linearised"),
    ]
    console().print(_results_table(f"Oscillator design for P_a0 = {pa0 / 1e3:g} kPa, x_max = {xmax * 1e3:g} mm "
                                   f"on {r.name}, M = {inp.mass_kg:g} kg (ch. IV A1)", rows))
    _end_infeasible(d.warnings)


@app.command("impedance")
@handle_errors
def impedance(fd: Annotated[list[float], typer.Option("--fd", help="Desired actuator force F_d [N]; repeat for several.")] = [0.0, 20.0, 40.0],  # noqa: B006
              psum: Annotated[float, typer.Option("--psum", help="Pressure sum P_a + P_b [Pa] (ch. III A3: 400 kPa).")] = 400e3,
              zeta: Annotated[float, typer.Option(help="Target damping ratio (ch. III A3: 5).")] = 5.0,
              wn: Annotated[float, typer.Option("--wn", help="Target natural frequency [rad/s] (ch. III A3: 40).")] = 40.0,
              mass: Annotated[list[float], typer.Option("--mass", help="Target inertia m [kg]; repeat (ch. III A3: 0.5, 1, 2).")] = [0.5, 1.0, 2.0],  # noqa: B006
              rig: Annotated[str, typer.Option(help="Rig name or recipe path.")] = "festo-slt20",
              as_json: JSON_OPT = False):
    """Chamber pressure set-points (Eq. 55-57) and target impedances (Eq. 52) for impedance control."""
    from ..design.impedance import chamber_setpoints, impedance_target
    from ..rig.recipe import load_rig

    _require_finite(fd=fd, psum=psum, zeta=zeta, wn=wn, mass=mass)
    if zeta <= 0 or wn <= 0 or any(m <= 0 for m in mass):
        raise UsageError("--zeta, --wn and every --mass must be positive")
    if psum <= 0:
        raise UsageError("--psum must be a positive absolute pressure sum")
    r = load_rig(rig)
    c = r.cylinder
    points = [chamber_setpoints(f, psum, c.a_a_m2, c.a_b_m2, r.air.p_atm_pa) for f in fd]
    beyond = UsageError(f"--wn {wn:g} rad/s with --zeta {zeta:g} and --mass {', '.join(f'{m:g}' for m in mass)} kg "
                        "gives an impedance beyond floating point (k = m w_n^2): give a physical natural frequency")
    try:
        targets = [impedance_target(m, wn, zeta) for m in mass]
    except OverflowError:
        raise beyond from None
    if not all(math.isfinite(t.k_n_m) and math.isfinite(t.b_n_s_m) for t in targets):
        raise beyond
    warnings = []
    for p in points:
        for side, value in (("P_ad", p.p_ad_pa), ("P_bd", p.p_bd_pa)):
            if value < r.air.p_atm_pa:
                warnings.append(f"F_d = {p.f_d_n:g} N: {side} = {value / 1e3:.1f} kPa is below atmosphere; raise --psum")
            elif value > r.air.p_supply_pa:
                warnings.append(f"F_d = {p.f_d_n:g} N: {side} = {value / 1e3:.1f} kPa is above the supply; lower --psum")
    if as_json:
        print_json({"rig": r.name, "inputs": {"p_sum_pa": psum, "zeta": zeta, "omega_n_rad_s": wn,
                                              "a_a_m2": c.a_a_m2, "a_b_m2": c.a_b_m2, "p_atm_pa": r.air.p_atm_pa},
                    "setpoints": [p.to_json() for p in points],
                    "targets": [{"m_kg": t.m_kg, "b_n_s_m": t.b_n_s_m, "k_n_m": t.k_n_m} for t in targets],
                    "warnings": warnings, "feasible": not warnings})
        _end_infeasible(warnings)
        return
    con = console()
    t = table(f"Chamber pressure set-points on {r.name}, P_sum = {psum / 1e3:g} kPa (Eq. 57, ch. III)",
              ["F_d [N]", "P_ad [kPa]", "P_bd [kPa]"])
    for p in points:
        t.add_row(fmt(p.f_d_n), fmt(p.p_ad_pa / 1e3), fmt(p.p_bd_pa / 1e3))
    con.print(t)
    t = table(f"Target impedance for zeta = {zeta:g}, w_n = {wn:g} rad/s (Eq. 52, ch. III)",
              ["m [kg]", "b [N s/m]", "k [N/m]"])
    for tg in targets:
        t.add_row(fmt(tg.m_kg), fmt(tg.b_n_s_m), fmt(tg.k_n_m))
    con.print(t)
    _end_infeasible(warnings)

"""`pneumactl valve`: characterise a proportional valve from a measured flow table."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from ..errors import UsageError
from ..rig.flow_table import shipped_table
from .common import console, fmt, handle_errors, new_app, print_json, table, writable_file

app = new_app(help="Valve characterisation (ch. II Addendum A1).", no_args_is_help=True)


@app.command("fit")
@handle_errors
def fit(table_csv: Annotated[Optional[Path], typer.Argument(
            metavar="TABLE.csv", help="Flow table with unit-suffixed columns (voltage_v, measured_flow_l_min, ...). "
                                     "Default: the dissertation's Table 2-2, shipped with pneumactl.")] = None,
        valve: Annotated[str, typer.Option(help="Valve recipe name or path (geometry and nominal point).")] = "mpye-5-m5-010-b",
        p_up: Annotated[Optional[float], typer.Option("--p-up-pa", help="Upstream pressure of the test [Pa]; default the valve's nominal.")] = None,
        p_down: Annotated[Optional[float], typer.Option("--p-down-pa", help="Downstream pressure of the test [Pa].")] = None,
        temperature: Annotated[Optional[float], typer.Option("--temperature-k", help="Air temperature [K].")] = None,
        as_json: Annotated[bool, typer.Option("--json", help="One JSON object on stdout (docs/json.md).")] = False,
        plot: Annotated[Optional[Path], typer.Option("--plot", metavar="FILE.png", help="Calculated vs measured flow, like Fig. 2-12.")] = None,
        export: Annotated[Optional[Path], typer.Option("--export", metavar="FILE.csv", help="Write a voltage/area/mass-flow lookup a rig recipe can reference.")] = None):
    """Fit Cf, spool offset and spool gain to a measured flow table; compare with the paper."""
    from ..design.valve_fit import FlowConditions, NominalPoint, export_lookup, fit_valve, plot_fit
    from ..physics.valves import ProportionalValve
    from ..rig.flow_table import load_flow_table
    from ..rig.recipe import load_valve

    recipe = load_valve(valve)
    if not isinstance(recipe.valve, ProportionalValve):
        raise UsageError(f"{recipe.path}: valve fit needs a proportional valve recipe")
    nominal_cond = FlowConditions(recipe.nominal_p_up_pa, recipe.nominal_p_down_pa, recipe.nominal_temperature_k,
                                  recipe.reference_density_kg_m3)
    cond = FlowConditions(p_up if p_up is not None else nominal_cond.p_up_pa,
                          p_down if p_down is not None else nominal_cond.p_down_pa,
                          temperature if temperature is not None else nominal_cond.temperature_k,
                          nominal_cond.density_kg_m3)
    if not 1e3 <= cond.p_down_pa < cond.p_up_pa <= 1e8 or not 100.0 <= cond.temperature_k <= 1000.0:
        raise UsageError("need 1 kPa <= --p-down-pa < --p-up-pa <= 100 MPa and --temperature-k of 100 ... 1000 K")
    for option, out in (("--plot", plot), ("--export", export)):
        if out is not None:
            writable_file(out, option)
    path = table_csv if table_csv is not None else shipped_table()
    data = load_flow_table(path, cond.density_kg_m3)
    result = fit_valve(data, recipe.valve, NominalPoint(recipe.nominal_flow_m3_s, nominal_cond), cond)
    written = []
    if plot is not None:
        written.append(("plot", plot_fit(result, plot)))
    if export is not None:
        written.append(("lookup", export_lookup(result, export)))
    if as_json:
        out = result.to_json()
        out["valve"] = recipe.valve.model
        out["written"] = {k: str(v) for k, v in written}
        print_json(out)
        return
    l_min = 60_000.0
    con = console()
    nom = result.nominal
    t = table(f"{recipe.valve.model}: discharge coefficient from the catalogue point (Eq. 36, ch. II)",
              ["quantity", "value", "unit", "from"])
    t.add_row("nominal mass flow", fmt(nom["mass_flow_kg_s"]), "kg/s", "100 l/min x 1.204 kg/m3")
    t.add_row("C_m at Pd/Pu", fmt(nom["c_m"]), "", "Eq. (35), unchoked")
    t.add_row("A_v,max", fmt(nom["area_max_m2"] * 1e6), "mm2", "ports x pi d^2/4")
    t.add_row("Cf", fmt(nom["cf"], 4), "", "Eq. (36)")
    t.add_row("Cf, paper's rounding", fmt(nom["cf_paper_rounding"], 4), "", "mdot = 0.002 kg/s, C_m = 0.0309")
    con.print(t)
    shown = path.name if path == shipped_table() else path
    t = table(f"Least-squares fit to {shown} ({len(data.voltage_v)} points, "
              f"{cond.p_up_pa / 1e3:g} -> {cond.p_down_pa / 1e3:g} kPa)", ["parameter", "value", "95 % interval", "unit"])
    labels = {"discharge_coefficient": "Cf, discharge coefficient", "spool_offset_m": "spool offset at null",
              "spool_gain_m_v": "spool travel per volt"}
    for p in result.parameters:
        scale, unit = (1e3, "mm") if p.unit == "m" else (1e3, "mm/V") if p.unit == "m/V" else (1.0, "")
        t.add_row(labels.get(p.name, p.name), fmt(p.value * scale, 5), f"[{fmt(p.ci95_low * scale, 4)}, {fmt(p.ci95_high * scale, 4)}]", unit)
    con.print(t)
    t = table("Residual against the measured flow", ["model", "RMS [l/min]", "max [l/min]"])
    if result.paper_rms_m3_s is not None:
        t.add_row("paper's calculated column", fmt(result.paper_rms_m3_s * l_min, 4), fmt(result.paper_max_m3_s * l_min, 4))
    t.add_row(f"nominal model (Cf = {nom['cf']:.4f})", fmt(result.nominal_rms_m3_s * l_min, 4),
              fmt(result.nominal_max_m3_s * l_min, 4))
    t.add_row("fitted model", fmt(result.residual_rms_m3_s * l_min, 4), fmt(result.residual_max_m3_s * l_min, 4))
    con.print(t)
    con.print(f"ISO 6358 equivalent: C = {result.iso_sonic_conductance_m3_s_pa * 1e8:.4g} l/(s bar) "
              f"({result.iso_sonic_conductance_m3_s_pa:.4g} m3/(s Pa)), b = {result.iso_critical_ratio:.3f}")
    for kind, p in written:
        con.print(f"wrote {kind}: {p}")

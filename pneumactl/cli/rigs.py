"""`pneumactl rigs`: the shipped rig recipes and what they resolve to."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from .common import console, fmt, handle_errors, new_app, print_json, styled, table

app = new_app(help="List rig recipes and show their values in SI, with sources.", no_args_is_help=True)


@app.command("list")
@handle_errors
def list_rigs(as_json: Annotated[bool, typer.Option("--json", help="One JSON object on stdout.")] = False):
    """The rig recipes shipped with pneumactl."""
    from ..rig.recipe import list_names, load_rig

    rigs = [load_rig(n) for n in list_names("rigs")]
    if as_json:
        print_json({"rigs": [{"name": r.name, "title": r.title, "path": r.path} for r in rigs]})
        return
    t = table("Rig recipes (use a name, or a path to your own .toml, wherever --rig is asked)",
              ["name", "title", "orientation"])
    for r in rigs:
        t.add_row(r.name, r.title, r.orientation)
    console().print(t)


@app.command("show")
@handle_errors
def show(rig: Annotated[str, typer.Argument(help="Rig name or path to a rig recipe (.toml).")],
         overlay: Annotated[Optional[Path], typer.Option("--overlay", metavar="OVERLAY.toml", help="A recipe overlay "
                                                         "(identify --write) over the recipe.")] = None,
         as_json: Annotated[bool, typer.Option("--json", help="One JSON object on stdout.")] = False):
    """Every value of a rig recipe resolved to SI, with its source."""
    from ..rig.differences import plant_differences
    from ..rig.overlay import overlay_overrides
    from ..rig.recipe import derived_values, load_rig
    from ..units import unit_symbol

    r = load_rig(rig, overlay_overrides(overlay) if overlay else None)
    rows = [(e.key, e.value, e.si_suffix, e.source, e.written) for e in r.entries]
    valve_rows = [(f"valve.{vb.name}." + e.key.split(".", 1)[1], e.value, e.si_suffix, e.source, e.written)
                  for vb in r.valves for e in vb.valve_entries]
    derived = derived_values(r)
    if as_json:
        print_json({
            "name": r.name, "path": r.path,
            "values": [{"key": k, "value": v, "unit": u, "source": s, "written_as": w} for k, v, u, s, w in rows],
            "valves": [{"key": k, "value": v, "unit": u, "source": s, "written_as": w} for k, v, u, s, w in valve_rows],
            "derived": [{"key": k, "value": v, "unit": u, "how": h} for k, v, u, h in derived],
            "simulated_plant_differences": [{k: d[k] for k in ("what", "plant", "law")} for d in plant_differences(r)],
        })
        return
    t = table(f"{r.name}: {r.title}\n{r.path}", ["key", "value", "unit", "source"])
    for k, v, u, s, _ in rows + valve_rows:
        t.add_row(k, fmt(v) if isinstance(v, float) else str(v), unit_symbol(u), s)
    for k, v, u, h in derived:
        t.add_row(styled((k, "cyan")), fmt(v), unit_symbol(u), styled((f"derived: {h}", "cyan")))
    console().print(t)
    differences = plant_differences(r)
    if differences:
        d = table("the simulated plant beyond what the laws are told", ["", "plant", "laws"])
        for row in differences:
            d.add_row(row["what"], row["plant"], row["law"])
        console().print(d)
    else:
        from rich.markup import escape

        console().print(escape("the simulated plant is the laws' own model (no [simulated_plant] differences)"))


@app.command("check")
@handle_errors
def check(rig: Annotated[str, typer.Argument(help="Rig name or path to a rig recipe (.toml).")],
          driver: Annotated[str, typer.Option(help="sim (the embedded simulated rig), recipe (the recipe's own "
                                                   "drivers), nidaqmx, uldaq or labjack.")] = "sim",
          as_json: Annotated[bool, typer.Option("--json", help="One JSON object on stdout.")] = False):
    """Preflight before a live run: open every device, read each sensor, write each valve's safe
    state, time the loop and report the output watchdog; close cleanly.

    Exit codes: 0 all sensors inside their range, 1 a sensor outside it, 69 a package, library
    or device missing."""
    from ..hw.factory import make_driver
    from ..rig.recipe import load_rig
    from ..run.preflight import display_value, preflight

    r = load_rig(rig)
    result = preflight(r, make_driver(driver, r, at_rest=True))
    if as_json:
        print_json(result.to_json())
    else:
        con = console()
        t = table(f"{r.name} through {result.driver}: sensors (mean of the first readings)",
                  ["sensor", "channel", "volts", "value", "unit", "output span", "verdict"])
        for s in result.sensors:
            value, unit = display_value(s.quantity, s.value_si)
            t.add_row(s.name, s.channel, f"{s.volts_mean_v:.4f} V", f"{value:.3f}", unit,
                      f"{s.span_v[0]:g}..{s.span_v[1]:g} V",
                      "inside" if s.in_range else styled((f"outside ({s.volts_min_v:.3f}..{s.volts_max_v:.3f} V)", "red")))
        con.print(t)
        v = table("valves: safe state written", ["valve", "channel", "safe state"])
        for vb in result.valves:
            v.add_row(vb["name"], vb["channel"], vb["safe"])
        con.print(v)
        con.print(f"loop: I/O per cycle p50 {result.io_p50_s * 1e6:.0f} us, p99 {result.io_p99_s * 1e6:.0f} us "
                  f"(achievable about {result.achievable_rate_hz:,.0f} Hz); paced at {r.control_rate_hz:g} Hz for "
                  f"{result.timed_cycles} cycles: period p50 {result.period_p50_s * 1e6:.0f} us, "
                  f"{result.late_cycles} late, {result.missed_cycles} missed")
        colour = "green" if result.watchdog_present else "yellow"
        con.print(styled("output watchdog: ", (result.watchdog, colour)))
        for n in result.notes:
            con.print(f"note: {n}")
    if not result.ok:
        bad = ", ".join(s.name for s in result.sensors if not s.in_range)
        typer.echo(f"pneumactl: error: sensor(s) outside their output range: {bad}", err=True)
        raise typer.Exit(1)

"""`pneumactl rigs`: the shipped rig recipes and what they resolve to."""

from __future__ import annotations

from typing import Annotated

import typer

from .common import console, fmt, handle_errors, print_json, table

app = typer.Typer(help="List rig recipes and show their values in SI, with sources.", no_args_is_help=True)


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
         as_json: Annotated[bool, typer.Option("--json", help="One JSON object on stdout.")] = False):
    """Every value of a rig recipe resolved to SI, with its source."""
    from ..rig.recipe import derived_values, load_rig

    r = load_rig(rig)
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
        })
        return
    t = table(f"{r.name}: {r.title}\n{r.path}", ["key", "value", "unit", "source"])
    for k, v, u, s, _ in rows + valve_rows:
        t.add_row(k, fmt(v) if isinstance(v, float) else str(v), u, s)
    for k, v, u, h in derived:
        t.add_row(f"[cyan]{k}[/cyan]", fmt(v), u, f"[cyan]derived: {h}[/cyan]")
    console().print(t)

"""`pneumactl paper list` and `pneumactl paper check`: the dissertation's results as a checklist."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from .common import (
    OVERLAY_HELP,
    ProgressBar,
    console,
    fmt,
    handle_errors,
    new_app,
    overlay_sets,
    print_json,
    styled,
    table,
    writable_file,
)

app = new_app(help="The dissertation's figures and tables as checked claims (paper value, ours, the paper's law).",
              no_args_is_help=True)


@app.command("list")
@handle_errors
def list_claims(as_json: Annotated[bool, typer.Option("--json", help="One JSON object on stdout.")] = False):
    """Every figure and table value pneumactl reproduces, with the paper's words and line."""
    from ..paper.claims import CLAIMS

    rows = [{"id": c.id, "figure": c.figure, "quantity": c.quantity, "paper": c.paper, "line": c.line,
             "scenario": c.scenario or "computed", "paper_value": c.paper_value} for c in CLAIMS]
    if as_json:
        print_json({"claims": rows})
        return
    t = table("Claims of the dissertation (line numbers into seed/000_096ca488be852ccf.txt)",
              ["id", "figure", "quantity", "paper says (line)", "scenario"])
    for r in rows:
        t.add_row(r["id"], r["figure"], r["quantity"], f"{r['paper']} ({r['line']})", r["scenario"])
    console().print(t)


@app.command("check")
@handle_errors
def check(claims: Annotated[Optional[list[str]], typer.Argument(
              metavar="[CLAIM|FIG ...]", help="Claim ids or prefixes (fig2-6, table2-2); default all.")] = None,
          as_json: Annotated[bool, typer.Option("--json", help="One JSON object on stdout (docs/fidelity.md is made from it).")] = False,
          plot: Annotated[Optional[Path], typer.Option("--plot", metavar="DIR", help="One PNG per simulated figure, both laws overlaid.")] = None,
          duration: Annotated[Optional[float], typer.Option(help="Shorten every run to this many seconds [s] (tests); default the scenarios' own.")] = None,
          rig: Annotated[Optional[str], typer.Option("--rig", help="Only the claims whose scenario runs on this rig.")] = None,
          overlay: Annotated[Optional[Path], typer.Option("--overlay", metavar="OVERLAY.toml", help=OVERLAY_HELP
                                                          + " Needs --rig: the claims of that rig run on it.")] = None):
    """Run each claim's scenario with our law and the paper's literal law; print paper value,
    ours, tolerance and verdict. Exit 0 whatever the verdicts: they are measurements."""
    import math

    from .. import __version__
    from ..errors import UsageError
    from ..paper.check import check as run_check
    from ..paper.check import plant_summary
    from ..paper.claims import find

    chosen = find(claims or [])
    if overlay is not None and rig is None:
        raise UsageError("--overlay needs --rig: the rig whose plant it describes (its claims run on the overlay)")
    over = []
    if rig is not None:
        from ..rig.recipe import load_rig
        from ..sim.scenario import load_scenario

        over = overlay_sets(overlay)
        name = load_rig(rig, over).name  # (an unknown rig or a bad overlay: one line, before any run)
        chosen = [c for c in chosen if c.scenario and load_scenario(c.scenario).rig == name]
        if not chosen:
            raise UsageError(f"--rig {rig}: none of the chosen claims runs on it")
    if duration is not None and not (math.isfinite(duration) and 0.5 <= duration <= 3600):
        raise UsageError("--duration must be 0.5 ... 3600 s")
    if plot is not None:
        if plot.exists() and not plot.is_dir():
            raise UsageError(f"--plot {plot}: expected a folder for the PNGs")
        writable_file(plot / "probe.png", "--plot")
    bar = ProgressBar("paper check", len({(c.scenario, law) for c in chosen for law in c.laws if c.scenario}) or 1)
    try:
        rows = run_check(chosen, duration, progress=lambda done, total: bar.update(done), overlay=over)
    finally:
        bar.stop()
    written = []
    if plot is not None:
        from ..paper.plots import plot_claims

        written = [str(p) for p in plot_claims(chosen, plot, duration, over)]
    result = {"pneumactl_version": __version__, "plant": plant_summary(), "rows": rows, "plots": written,
              **({"rig": rig, "overlay": str(overlay) if overlay else None} if rig is not None else {})}
    if as_json:
        print_json(result)
        return
    con = console()
    on = f" on {rig}" + (f" with overlay {overlay.name}" if overlay else "") if rig is not None else ""
    t = table(f"pneumactl paper check{on}: the paper's value, ours (scenario law) and the paper's literal law",
              ["claim", "quantity", "paper", "tolerance", "ours", "verdict", "paper's law", "verdict "])
    colour = {"meets": "green", "misses": "red", "reported": "cyan", "not measured": "yellow"}
    for r in rows:
        tol = {"<=": "at most", "~": f"+-{r['tolerance'] * 100:g} %", "report": "-"}[r["comparison"]]
        ours, lit = r["laws"].get("pneumactl"), r["laws"].get("paper")
        t.add_row(r["id"], r["quantity"], fmt(r["paper_value"], 4), tol, fmt(ours["value"], 4),
                  styled((ours["verdict"], colour[ours["verdict"]])),
                  fmt(lit["value"], 4) if lit else "-",
                  styled((lit["verdict"], colour[lit["verdict"]])) if lit else "-")
    con.print(t)
    for r in rows:
        ours = r["laws"].get("pneumactl", {})
        if ours.get("why"):
            con.print(f"  {r['id']} misses: {ours['why']}")
    for p in written:
        con.print(f"wrote plot: {p}")

"""`pneumactl identify` and `pneumactl replay`: a model of the user's own rig from its logs."""

from __future__ import annotations

import datetime
from pathlib import Path
from typing import Annotated, Optional

import typer

from ..errors import UsageError
from .common import OVERLAY_HELP, ProgressBar, console, fmt, print_json, table, writable_file

FIELD_UNITS = {"x_m": ("x", 1e3, "mm"), "y_m": ("y", 1e3, "mm"), "p_a_pa": ("P_a", 1e-3, "kPa"),
               "p_b_pa": ("P_b", 1e-3, "kPa")}


def _rig_and_recordings(logs: list[Path], rig: Optional[str], overlay: Optional[Path]):
    from ..identify.replay import load_recording
    from ..log.reader import read_log
    from ..rig.recipe import load_rig
    from .common import overlay_sets

    if not logs:
        raise UsageError("give at least one LOG.mcap")
    name = rig or read_log(logs[0]).metadata.get("pneumactl.run", {}).get("rig")
    if not name:
        raise UsageError(f"{logs[0]}: the log names no rig; give --rig")
    base = overlay_sets(overlay)
    r = load_rig(name, base)
    return name, base, r, [load_recording(p, r) for p in logs]


def identify(logs: Annotated[list[Path], typer.Argument(metavar="LOG.mcap ...", help="Run logs of the rig (fit jointly).")],
             rig: Annotated[Optional[str], typer.Option(help="Rig name or recipe path (default: the log's rig).")] = None,
             fit: Annotated[str, typer.Option("--fit", metavar="GROUP,...", help="Parameter groups: friction, valve, "
                                              "stribeck, spool, volume, air, leak, mass, sensor.")] = "friction,valve,volume",
             overlay: Annotated[Optional[Path], typer.Option("--overlay", metavar="OVERLAY.toml", help=OVERLAY_HELP)] = None,
             write: Annotated[Optional[Path], typer.Option("--write", metavar="OVERLAY.toml", help="Write the identified "
                                                           "values as a recipe overlay.")] = None,
             force: Annotated[bool, typer.Option("--force", help="Overwrite an existing --write file.")] = False,
             bootstrap: Annotated[int, typer.Option("--bootstrap", metavar="N", min=0, max=100,
                                                    help="N refits of each --bootstrap-mode kind: intervals that "
                                                         "also hold the spread the Jacobian misses (each refit costs "
                                                         "about the fit's time).")] = 0,
             bootstrap_mode: Annotated[str, typer.Option("--bootstrap-mode", metavar="replay|closed|both",
                                                         help="replay: each refit to the model's replay of the "
                                                              "logged commands; closed: to the logs' runs made "
                                                              "again on the model, their controllers closing the "
                                                              "loop through fresh sensor noise; both (the default): "
                                                              "N of each, each value's larger spread.")] = "both",
             as_json: Annotated[bool, typer.Option("--json", help="One JSON object on stdout.")] = False):
    """Fit the rig's simulated plant to logged runs: grey-box, with 95 % intervals."""
    from ..identify.fit import identify as run_identify
    from ..identify.fit import overlay_text

    if write is not None:
        writable_file(write, "--write")
        if write.exists() and not force:
            raise UsageError(f"--write {write}: exists; give --force to overwrite it")
    from ..identify.fit import BOOTSTRAP_MODES

    if bootstrap_mode not in BOOTSTRAP_MODES:
        raise UsageError(f"--bootstrap-mode {bootstrap_mode!r}: one of {', '.join(BOOTSTRAP_MODES)}")
    groups = [g.strip() for g in fit.split(",") if g.strip()]
    name, base, r, recordings = _rig_and_recordings(logs, rig, overlay)
    bar = ProgressBar("identify: simulations", 200)
    try:
        result = run_identify(name, recordings, groups, base_overrides=base, bootstrap=bootstrap,
                              bootstrap_mode=bootstrap_mode, progress=lambda k, n, extra="": bar.update(k, extra))
    finally:
        bar.stop()
    date = datetime.date.today().isoformat()
    if write is not None:
        write.write_text(overlay_text(result, r.name, [str(p) for p in logs], date))
    if as_json:
        print_json({"rig": r.name, "logs": [str(p) for p in logs], "groups": groups, **result.to_json(),
                    "written": str(write) if write else None})
        return
    t = table(f"identify {r.name} from {len(logs)} log(s): {result.evaluations} simulations, {result.segments} segments "
              f"({result.segments_left_out} left out: they restart while the rod creeps; {result.segments_rough} "
              "left out: their replay jumps, not bends, within the intervals); [simulated_plant] values",
              ["parameter", "recipe", "identified", "95 % interval", "determined",
               *(["sd: Jacobian", f"sd: {bootstrap} refits"] if bootstrap else [])])
    for p in result.to_json()["parameters"]:
        lo, hi = p["interval_95"]
        sds = [fmt(p["sd_jacobian"]), fmt(p["sd_bootstrap"])] if bootstrap else []
        t.add_row(p["key"].split(".", 1)[1], fmt(p["start"]), fmt(p["value"]), f"{fmt(lo)} ... {fmt(hi)}",
                  "yes" if p["determined"] else "NO", *sds)
    console().print(t)
    _print_fits(recordings, result.fit_before, result.fit_after, "recipe", "identified")
    for w in result.warnings:
        typer.echo(f"warning: {w}", err=True)
    if not bootstrap and any("coulomb" in n or "stribeck" in n for n in result.names):
        typer.echo("note: these intervals are the Jacobian's alone, too narrow where Coulomb friction decides sticking: "
                   "they held the truth for 85 % of the coverage cases' values, --bootstrap 6 for 95 % "
                   "(docs/identify.md, Intervals); --bootstrap N widens them to the spread of 2 N refits", err=True)
    if write is not None:
        typer.echo(f"overlay: {write}")


def _print_fits(recordings, before, after, label_a, label_b) -> None:
    t = table("fit per channel (NRMSE fit %, 100 = exact)", ["log", "channel", f"{label_a} fit %", f"{label_b} fit %",
                                                              f"{label_b} rms"])
    for rec, fa, fb in zip(recordings, before, after):
        for f, m in fb.items():
            name, k, unit = FIELD_UNITS[f]
            t.add_row(Path(rec.path).name, name, f"{fa[f]['fit_percent']:.1f}" if fa else "—",
                      f"{m['fit_percent']:.1f}", f"{m['rms'] * k:.3g} {unit}")
    console().print(t)


def replay(log: Annotated[Path, typer.Argument(metavar="LOG.mcap", help="A run log.")],
           rig: Annotated[Optional[str], typer.Option(help="Rig name or recipe path (default: the log's rig).")] = None,
           overlay: Annotated[Optional[Path], typer.Option("--overlay", metavar="OVERLAY.toml", help=OVERLAY_HELP)] = None,
           mode: Annotated[str, typer.Option(help="open: the log's recorded commands through the model, from its "
                                                  "first measured state; closed: the log's controller and reference "
                                                  "re-run on the model (its scenario and seed).")] = "open",
           as_json: Annotated[bool, typer.Option("--json", help="One JSON object on stdout.")] = False,
           plot: Annotated[Optional[Path], typer.Option("--plot", metavar="FILE.png", help="Each channel, rig and "
                                                        "model overlaid, with the error.")] = None):
    """The model against a logged run, channel by channel (is my model right?)."""
    import tempfile

    from ..analyze.log_report import analyze
    from ..identify.replay import closed_loop, compare, report_side_by_side, simulate
    from ..log.reader import read_log

    if mode not in ("open", "closed"):
        raise UsageError(f"--mode {mode!r}: open (the recorded commands through the model) or closed (the "
                         "log's controller re-run on the model)")
    if plot is not None:
        writable_file(plot, "--plot")
    _, _, r, (rec,) = _rig_and_recordings([log], rig, overlay)
    side = []
    if mode == "open":
        sim = simulate(rec, r, None)
    else:
        with tempfile.TemporaryDirectory() as d:
            model_log = Path(d) / "model.mcap"
            sim = closed_loop(rec, r, model_log)
            side = report_side_by_side(analyze(read_log(log)), analyze(read_log(model_log)))
        n = len(next(iter(sim.values())))
        rec.t_s, rec.measured = rec.t_s[:n], {f: v[:n] for f, v in rec.measured.items()}
    fits = compare(rec, sim)
    if plot is not None:
        _plot(rec, sim, plot)
    if as_json:
        print_json({"rig": r.name, "log": str(log), "mode": mode, "overlay": str(overlay) if overlay else None,
                    "duration_s": rec.duration_s, "channels": fits, "report": side, "plot": str(plot) if plot else None})
        return
    t = table(f"replay ({mode} loop) of {log.name} on {r.name}" + (f" + {overlay.name}" if overlay else "")
              + f", {rec.duration_s:.1f} s", ["channel", "fit %", "rms", "max", "lag"])
    for f, m in fits.items():
        name, k, unit = FIELD_UNITS[f]
        t.add_row(name, f"{m['fit_percent']:.1f}", f"{m['rms'] * k:.3g} {unit}", f"{m['max'] * k:.3g} {unit}",
                  f"{m['lag_s'] * 1e3:.0f} ms")
    console().print(t)
    if side:
        s = table("the run's report, rig and model (analyze, SI units)", ["metric", "rig", "model", "difference"])
        for row in side:
            s.add_row(row["metric"], fmt(row["rig"]), fmt(row["model"]), fmt(row["difference"]))
        console().print(s)


def _plot(rec, sim, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(sim), 1, figsize=(9, 2.4 * len(sim)), sharex=True, squeeze=False)
    t = rec.t_s - rec.t_s[0]
    for ax, (f, y) in zip(axes[:, 0], sim.items()):
        name, k, unit = FIELD_UNITS[f]
        ax.plot(t, rec.measured[f] * k, label="rig (measured)", lw=1.0)
        ax.plot(t, y * k, label="model", lw=1.0, ls="--")
        ax.plot(t, (y - rec.measured[f]) * k, label="model - rig", lw=0.8, color="0.5")
        ax.set_ylabel(f"{name} [{unit}]")
        ax.legend(loc="upper right", fontsize=7)
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

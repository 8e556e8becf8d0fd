"""`pneumactl analyze LOG [LOG ...]` and `pneumactl log recover`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from ..errors import EXIT_DATA_LOSS, BadInputFile, UsageError
from .common import console, fmt, handle_errors, new_app, print_json, report_with_progress, styled, table, writable_file
from .report_view import print_chapter2, print_sections


def analyze(logs: Annotated[list[Path], typer.Argument(metavar="LOG.mcap...", help="One run log, or several to compare.")],
            as_json: Annotated[bool, typer.Option("--json", help="One JSON object on stdout (docs/analyze-json.md).")] = False,
            plot: Annotated[Optional[Path], typer.Option("--plot", metavar="FILE.png", help="Paper-style panels (several logs overlay).")] = None):
    """Error and convergence report of a run log; several logs side by side with their differences.

    Exit code 3 when a log is partial (truncated, a corrupt chunk, or no recorded end)."""
    from ..analyze.log_report import NEEDED_COLUMNS, columns_for_run, compare
    from ..analyze.log_report import analyze as analyze_log
    from ..log import schemas
    from ..log.reader import read_log, read_metadata

    if plot is not None:
        writable_file(plot, "--plot")

    def columns(path: Path) -> dict[str, tuple[str, ...]]:
        if plot is None:  # what this run's controller's report reads (an hour of MRAC: 6 of 27 fields)
            return columns_for_run(read_metadata(path, schemas.RUN_METADATA))
        from ..analyze.plot import PLOT_COLUMNS  # the panels also draw pressures, velocities and valve signals

        return {t: tuple(dict.fromkeys(NEEDED_COLUMNS.get(t, ()) + PLOT_COLUMNS.get(t, ())))
                for t in set(NEEDED_COLUMNS) | set(PLOT_COLUMNS)}

    written = None
    if plot is None:  # one log at a time, each read whole or streamed (log_report.analyze_file)
        reports = [report_with_progress(p, columns(p)) for p in logs]
    else:
        from ..analyze.plot import plot_logs

        runs = [read_log(p, columns=columns(p)) for p in logs]
        reports = [analyze_log(r) for r in runs]
        written = plot_logs(runs, plot)
    partial = any(not r["general"]["complete"] for r in reports)
    if as_json:
        out = reports[0] if len(reports) == 1 else {"runs": reports, "comparison": compare(reports)}
        if written is not None:
            out = {**out, "plot": str(written)}
        print_json(out)
    else:
        for rep in reports:
            _print_report(rep)
        if len(reports) > 1:
            _print_comparison(logs, compare(reports))
        if written is not None:
            console().print(f"wrote plot: {written}")
    if partial:
        for rep in reports:
            g = rep["general"]
            if not g["complete"]:
                what = "; ".join(i["message"] for i in g["issues"]) or g["reason"]
                typer.echo(f"pneumactl: warning: {g['file']} is partial: {what}", err=True)
        raise typer.Exit(EXIT_DATA_LOSS)


def _print_report(rep: dict) -> None:
    con = console()
    g = rep["general"]
    status = g["exit_status"] or "unfinished"
    con.print(styled((g["file"], "bold"), f": {g['controller']} on {g['rig']}, scenario {g['scenario']}, "
              f"driver {g['driver']}"))
    late = "not recorded" if g["late_cycles"] is None else g["late_cycles"]
    con.print(f"  {g['duration_s']:.3f} s, {g['samples']} samples, late cycles {late}, "
              f"exit status {status} ({g['reason']})")
    if not g["complete"]:
        lost = []
        if g.get("missing_s"):
            lost.append(f"about {g['missing_s']:.2f} s of the planned run missing")
        if g["chunks_lost"]:
            lost.append(f"{g['chunks_lost']} chunk(s) lost ({g['messages_lost']} messages)")
        if g["unreadable_bytes"]:
            lost.append(f"{g['unreadable_bytes']} unreadable trailing bytes")
        con.print(styled("  ", ("partial:", "yellow"), " " + ("; ".join(lost) or "see issues")
                          + "".join(f"\n    - {i['message']}" for i in g["issues"])))
    for e in g["events"]:
        con.print(f"  event {e['t_s']:.3f} s: {e['message']}")
    print_chapter2(con, rep.get("chapter2", {}))
    print_sections(con, rep)


# how a comparison metric is shown: its SI suffix -> (unit as printed, factor from SI);
# lengths in mm and rise times in ms, as in the per-run tables
_DISPLAY_UNITS = {"_m": ("mm", 1e3), "_s": ("s", 1.0), "_pct": ("%", 1.0), "_deg": ("deg", 1.0),
                  "_n": ("N", 1.0), "_n_s_m": ("N s/m", 1.0)}


def metric_label(key: str) -> tuple[str, float]:
    """`max_tracking_error_m` -> ("max_tracking_error [mm]", 1e3)."""
    if key.endswith("_rise_time_s"):
        return f"{key[:-2]} [ms]", 1e3
    for suffix, (unit, factor) in sorted(_DISPLAY_UNITS.items(), key=lambda kv: -len(kv[0])):
        if key.endswith(suffix):
            return f"{key[:-len(suffix)]} [{unit}]", factor
    return key, 1.0


def _print_comparison(logs: list[Path], cmp: dict) -> None:
    names = [p.name for p in logs]
    t = table("Comparison (differences from the first log)", ["metric", *names, *[f"{n} - {names[0]}" for n in names[1:]]])
    for key, values in cmp["metrics"].items():
        label, factor = metric_label(key)
        diffs = cmp["differences_from_first"][key]
        t.add_row(label, *[fmt(v * factor, 5) for v in values], *[fmt(d * factor, 4) for d in diffs])
    console().print(t)


log_app = new_app(help="Run-log tools: recover a damaged log.", no_args_is_help=True)


@log_app.command("recover")
@handle_errors
def recover(broken: Annotated[Path, typer.Argument(metavar="BROKEN.mcap", help="A truncated or damaged log.")],
            output: Annotated[Path, typer.Option("-o", "--output", metavar="FIXED.mcap", help="Where to write the complete file.")],
            force: Annotated[bool, typer.Option("--force", help="Replace an existing file.")] = False):
    """Rewrite everything readable in a damaged log into a complete, indexed MCAP file.

    Exit code 3 when the source had lost data (the recovered file records what was lost)."""
    from ..log.paths import claim_log_path
    from ..log.recover import recover as do_recover

    if output.exists() and output.resolve() == broken.resolve():
        raise UsageError(f"-o {output}: the recovered file must not overwrite the damaged one")
    if not broken.is_file():
        raise BadInputFile(f"{broken}: no such file")
    output = claim_log_path(output, "recovered", broken.stem, force)
    s = do_recover(broken, output)
    console().print(f"wrote {output}: {s['messages']} messages from {s['chunks_read']} intact chunk(s); "
                    f"{s['chunks_lost']} chunk(s) lost ({s['messages_lost']} messages counted by their index)"
                    + ("" if s["complete_source"] else "; the source had no summary (truncated)"))
    if not s["lossless"]:
        typer.echo(f"pneumactl: warning: {broken} had lost data; {output} says so (metadata pneumactl.recovered "
                   "and an event), and analyze reads it as partial", err=True)
        raise typer.Exit(EXIT_DATA_LOSS)

"""`pneumactl sim CONTROLLER`: offline simulation of a controller on a rig, logged to MCAP."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from ..errors import UsageError
from .common import OVERLAY_HELP, ProgressBar, console, overlay_sets, print_json, report_with_progress, styled
from .report_view import print_chapter2, print_sections

# the summary's report is read back from the log whole up to this many bytes of columns (a
# ten-minute position loop: 29 MB), in passes over its chunks beyond (flat memory however long the run)
SIM_REPORT_MEMORY_BYTES = 32 * 2**20
# the summary lists the first steps only (an hour of step-60mm has 2160; `analyze` of the log lists all)
SIM_LISTED_STEPS = 1000
FROM_HELP = "playback: the teach run's log (MCAP) to replay; the run lasts as long as it."


def recording_overrides(controller: str, recording: Path | None, overrides: list[str],
                        duration_key: str | None = "scenario.duration_s") -> list[str]:
    """--from TEACH.mcap as scenario overrides: the recording, and (unless set) its duration."""
    if recording is None:
        return overrides
    if controller != "playback":
        raise UsageError(f"--from is playback's (the teach log to replay), not {controller}'s")
    import json

    from ..control.playback import recording_duration_s

    extra = [f"controller.recording={json.dumps(str(recording))}"]
    if duration_key and not any(o.split("=", 1)[0].strip() == duration_key for o in overrides):
        extra.append(f"{duration_key}={recording_duration_s(recording)!r}")
    return [*overrides, *extra]


def sim(controller: Annotated[str, typer.Argument(help="Controller: mrac, force-smc, open-loop, teach, playback, sigmoid-contact, passive-force, pressure-smc, impedance, hop-energetic, hop-solenoid, hop-raibert, oscillator, or an installed plug-in's (docs/architecture.md).")],
        rig: Annotated[Optional[str], typer.Option(help="Rig name or recipe path (default: the scenario's rig).")] = None,
        scenario: Annotated[Optional[str], typer.Option(help="Scenario name or path (pneumactl scenarios list).")] = None,
        output: Annotated[Optional[Path], typer.Option("-o", "--output", help="Log file, or a folder for the default name (default runs/<time>-<controller>-<scenario>.mcap).")] = None,
        force: Annotated[bool, typer.Option("--force", help="Replace an existing log file.")] = False,
        set_: Annotated[Optional[list[str]], typer.Option("--set", metavar="SECTION.KEY=VALUE", help="Override a scenario value, e.g. controller.kp=500; repeatable.")] = None,
        recording: Annotated[Optional[Path], typer.Option("--from", metavar="TEACH.mcap", help=FROM_HELP)] = None,
        overlay: Annotated[Optional[Path], typer.Option("--overlay", metavar="OVERLAY.toml", help=OVERLAY_HELP)] = None,
        as_json: Annotated[bool, typer.Option("--json", help="Print the summary as one JSON object.")] = False):
    """Simulate CONTROLLER on a rig for a scenario; write an MCAP log and print a summary.

    Exit code 1 when the simulated plant leaves its physical range (the log keeps the run up to there)."""
    from ..analyze.log_report import report_columns
    from ..control.registry import controller_spec, default_scenario
    from ..log.paths import claim_log_path, release_if_empty
    from ..sim.run import run_simulation
    from ..sim.scenario import load_scenario

    spec = controller_spec(controller)
    sc = load_scenario(scenario or default_scenario(controller),
                       recording_overrides(controller, recording, set_ or []))
    if sc.controller != controller:
        raise UsageError(f"scenario {sc.name} is for controller {sc.controller}, not {controller}")
    if overlay is not None:
        from ..rig.recipe import load_rig

        rig = load_rig(rig or sc.rig, overlay_sets(overlay))
    path = claim_log_path(output, controller, sc.name, force)
    progress = ProgressBar(f"{controller} {sc.name}", 0, after_s=1.0, percent=True)
    try:
        outcome = run_simulation(sc, rig, path, lambda done, total: progress.update(done, total=total),
                                 keep=False)  # streamed: flat memory
    except BaseException:
        release_if_empty(path)
        raise
    finally:
        progress.stop()
    res = outcome.result
    # from the log just written: only what this controller's report reads, without log times
    load_cell = any(sn.measures == "f_ext" for sn in res.setup.rig.sensors.values())
    full = report_with_progress(path, report_columns(spec.reference_quantity, load_cell, spec.tracks_pressures),
                                memory_bytes=SIM_REPORT_MEMORY_BYTES, log_times=False, max_listed=SIM_LISTED_STEPS)
    report = full.get("chapter2", {})
    n = res.samples
    summary = {"log": str(path), "controller": controller, "scenario": sc.name, "rig": res.setup.rig.name,
               "duration_s": sc.duration_s, "samples": n, "wall_time_s": outcome.wall_s,
               "exit_status": outcome.exit_status, "reason": outcome.reason, "report": report}
    for section in ("hopping", "oscillation", "contact", "passivity", "pressure_tracking", "playback"):
        if section in full:
            summary[section] = full[section]
    if as_json:
        print_json(summary)
    else:
        _print_summary(summary)
    if outcome.exit_status == "fail":
        typer.echo(f"pneumactl: error: {outcome.reason}; the log keeps the run up to there", err=True)
        raise typer.Exit(1)
    exit_if_recording_partial(full)


def exit_if_recording_partial(report: dict) -> None:
    """A playback of a damaged or unfinished teach log ran on partial input: exit 3, as `analyze`
    of a partial log does (the run and its log are whole; what it replayed was not)."""
    from ..errors import EXIT_DATA_LOSS

    if report.get("playback", {}).get("recording_complete") is False:
        typer.echo("pneumactl: warning: the teach log was damaged or unfinished; it was played back as far as "
                   "it reads (exit 3)", err=True)
        raise typer.Exit(EXIT_DATA_LOSS)


def _print_summary(s: dict) -> None:
    con = console()
    con.print(styled((s["controller"], "bold"), f" on {s['rig']}, scenario {s['scenario']}: {s['duration_s']:g} s simulated, "
              f"{s['samples']} samples in {s['wall_time_s']:.2f} s ({s['exit_status']})"))
    con.print(f"log: {s['log']}")
    print_chapter2(con, s["report"])
    print_sections(con, s)

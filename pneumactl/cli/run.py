"""`pneumactl run CONTROLLER --rig RIG`: the controller on a rig, live, through a driver."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Optional

import typer

from ..errors import PneumactlError, UsageError
from .common import OVERLAY_HELP, console, overlay_sets, print_json, styled
from .report_view import print_chapter2, print_sections
from .sim import FROM_HELP, exit_if_recording_partial, recording_overrides

MAX_RUN_S = 86400.0
LATE_KEY = "limits.max_consecutive_late_cycles"
# on the sim driver: a late streak this long is tolerated (a loaded 2-core machine stalls the loop
# for tens to hundreds of ms while another process compiles or swaps; measured in the closing note)
SIM_LATE_STREAK_S = 0.5


def split_sets(sets: list[str]) -> tuple[list[str], list[str]]:
    """--set items as (rig overrides, scenario overrides): a key of a rig recipe section goes to the rig."""
    from ..rig.recipe import RIG_SCHEMA

    rig = [s for s in sets if s.split("=", 1)[0].strip().split(".", 1)[0] in RIG_SCHEMA]
    return rig, [s for s in sets if s not in rig]


def run(controller: Annotated[str, typer.Argument(help="Controller: mrac, force-smc, open-loop, teach, playback, sigmoid-contact, passive-force, pressure-smc, impedance, hop-energetic, hop-solenoid, hop-raibert, oscillator, or an installed plug-in's (docs/architecture.md).")],
        rig: Annotated[Optional[str], typer.Option(help="Rig name or recipe path (default: the scenario's rig).")] = None,
        driver: Annotated[str, typer.Option(help="sim (the embedded simulated rig), recipe (the recipe's [daq] drivers), nidaqmx, uldaq or labjack.")] = "sim",
        scenario: Annotated[Optional[str], typer.Option(help="Scenario: reference and gains (pneumactl scenarios list).")] = None,
        duration: Annotated[Optional[float], typer.Option(help="Run length [s] (default: the scenario's).")] = None,
        output: Annotated[Optional[Path], typer.Option("-o", "--output", help="Log file, or a folder for the default name (default runs/<time>-<controller>-<scenario>.mcap).")] = None,
        force: Annotated[bool, typer.Option("--force", help="Replace an existing log file.")] = False,
        set_: Annotated[Optional[list[str]], typer.Option("--set", metavar="SECTION.KEY=VALUE", help="Override a scenario or rig value (controller.kp=500, limits.max_consecutive_late_cycles=100); repeatable.")] = None,
        recording: Annotated[Optional[Path], typer.Option("--from", metavar="TEACH.mcap", help=FROM_HELP)] = None,
        overlay: Annotated[Optional[Path], typer.Option("--overlay", metavar="OVERLAY.toml", help=OVERLAY_HELP
                                                        + " (the sim driver's plant)")] = None,
        as_json: Annotated[bool, typer.Option("--json", help="Print the summary as one JSON object.")] = False):
    """Run CONTROLLER live at the rig's control rate; log to MCAP; stop safely on any interlock or signal.

    Exit codes: 0 done, 1 interlock or driver fault, 69 driver unavailable, 129/130/131/143
    SIGHUP/SIGINT/SIGQUIT/SIGTERM (the outputs are put safe first in every case)."""
    from ..analyze.log_report import NEEDED_COLUMNS, analyze_file
    from ..control.registry import controller_spec, default_scenario
    from ..hw.factory import make_driver
    from ..log.paths import claim_log_path, release_if_empty
    from ..rig.recipe import load_rig
    from ..run.loop import StopRequest, install_signal_handlers, restore_signal_handlers, run_live
    from ..sim.engine import plant_options
    from ..sim.scenario import check_fits_rig, load_scenario

    spec = controller_spec(controller)
    rig_sets, scenario_sets = split_sets(set_ or [])
    sc = load_scenario(scenario or default_scenario(controller),
                       recording_overrides(controller, recording, scenario_sets, None if duration else "scenario.duration_s"))
    if sc.controller != controller:
        raise UsageError(f"scenario {sc.name} is for controller {sc.controller}, not {controller}")
    r = load_rig(rig or sc.rig, overlay_sets(overlay) + rig_sets)
    notes = []
    if driver == "sim" and not any(o.split("=", 1)[0].strip() == LATE_KEY for o in rig_sets):
        # a simulated rig cannot be harmed by a late cycle: tolerate what a loaded machine stalls for
        tolerated = max(r.limits.max_consecutive_late_cycles, math.ceil(SIM_LATE_STREAK_S * r.control_rate_hz))
        if tolerated > r.limits.max_consecutive_late_cycles:
            notes.append(f"late-cycle limit {tolerated} consecutive cycles ({SIM_LATE_STREAK_S:g} s) on the sim "
                         f"driver, which no late cycle can harm; the recipe's {r.limits.max_consecutive_late_cycles} "
                         f"holds on hardware (--set {LATE_KEY}=N to choose)")
            r = load_rig(rig or sc.rig, overlay_sets(overlay) + rig_sets + [f"{LATE_KEY}={tolerated}"])
    check_fits_rig(sc, r)
    ctrl = spec.build(r, sc.controller_settings, sc.reference, sc)
    x0 = sc.initial_position_m
    if x0 is None:
        x0 = ctrl.reference_at(0.0) if hasattr(ctrl, "reference_at") else 0.0
    drv = make_driver(driver, r, x0_m=x0, seed=sc.seed, plant_options=plant_options(sc, x0))
    length = sc.duration_s if duration is None else duration
    if not 0 < length <= MAX_RUN_S:
        raise UsageError(f"--duration must be a positive number of seconds up to {MAX_RUN_S:g} (24 h), not {length:g}")
    path = claim_log_path(output, controller, sc.name, force)
    stop = StopRequest()
    previous = install_signal_handlers(stop)
    try:
        import sys

        outcome = run_live(r, sc, ctrl, drv, path, length, stop, display=sys.stderr.isatty() and not as_json,
                           notes=notes)
    except BaseException:
        release_if_empty(path)
        raise
    finally:
        restore_signal_handlers(previous)
    try:
        report = analyze_file(path, NEEDED_COLUMNS)  # (streamed when long: a day's run in flat memory)
    except PneumactlError as exc:  # a log cut short by a full disk or a dead writer: the run's end says why
        report = {"unreadable": str(exc)}
    loop = outcome.loop.summary() if outcome.loop is not None else {}
    summary = {"log": str(path), "controller": controller, "rig": r.name, "driver": drv.name, "scenario": sc.name,
               "exit_status": outcome.exit_status, "reason": outcome.reason, "samples": outcome.samples,
               "late_cycles": outcome.late_cycles, "trip_latency_s": outcome.trip_latency_s,
               "outputs_safe": outcome.outputs.ok if outcome.outputs is not None else None,
               "loop": loop, "report": report}
    if as_json:
        print_json(summary)
    else:
        con = console()
        con.print(styled((controller, "bold"), f" on {r.name} through {drv.name}, scenario {sc.name}: "
                  f"{outcome.samples} cycles, {outcome.late_cycles} late, {outcome.exit_status} ({outcome.reason})"))
        lp = summary["loop"]
        if lp:
            con.print(f"loop period error p50 {lp['period_error_p50_s'] * 1e6:.0f} us, p99 {lp['period_error_p99_s'] * 1e6:.0f} us, "
                      f"max {lp['period_error_max_s'] * 1e6:.0f} us; late {lp['late_fraction'] * 100:.2f} %")
        con.print(f"log: {path}")
        if "unreadable" in report:
            con.print(f"report: the log cannot be read back ({report['unreadable']})")
        print_chapter2(con, report.get("chapter2", {}))
        print_sections(con, report)
    if outcome.exit_code:
        if outcome.exit_status == "fail":
            safe = outcome.outputs is None or outcome.outputs.ok
            tail = "outputs were put safe" if safe else "outputs NOT confirmed safe: see the log's last events"
            typer.echo(f"pneumactl: error: {_escape_newlines(outcome.reason)}; {tail}", err=True)
        raise typer.Exit(outcome.exit_code)
    exit_if_recording_partial(report)


def _escape_newlines(text: str) -> str:
    """The error is one line, whatever a vendor's message held."""
    return " ".join(text.split("\n"))

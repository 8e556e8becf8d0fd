"""`pneumactl scenarios`: the shipped scenarios, and the sample logs made from them."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from .common import console, handle_errors, new_app, print_json, table

app = new_app(help="List scenarios; regenerate the sample logs.", no_args_is_help=True)

# scenario -> duration of its sample log [s]: short enough to keep the repository small,
# long enough to show what the figure shows (the payload runs change the mass at 10 s)
CHAPTER_II = {"force-1hz": 2.0, "force-20hz": 0.5, "step-20mm": 6.0, "step-60mm": 6.0, "sine-0.5hz": 4.0,
              "sine-1hz": 3.0, "payload-step-60mm": 16.0, "payload-sine-0.5hz": 14.0}
# chapter IV: a few hops past the first three (the steady ones), a few cycles of the oscillator
CHAPTER_IV = {"hop-case-1": 3.5, "hop-case-2": 3.0, "hop-case-3": 2.5, "hop-solenoid-case-1": 3.0,
              "hop-solenoid-case-2": 3.0, "hop-solenoid-case-3": 3.5, "hop-raibert-case-2": 4.0,
              "oscillator-450kpa": 5.0}
# chapter III: the approach, the impact and the force held
CHAPTER_III = {"impact-40n": 1.5, "impact-40n-damped": 1.5, "pressure-10hz": 0.6, "impedance-sine-1.5hz": 1.5,
               "impedance-contact-m0.5": 2.6, "impedance-contact-m1": 2.6, "impedance-contact-m2": 2.6}
CHAPTER_II_ADDENDA = {"contact-sigmoid-90n": 2.0,  # ch. II A2: the approach and the contact
                      "teach-peg": 10.0,  # ch. II A3: the whole taught task, the recording ...
                      "playback-peg": 10.0}  # ... and its playback
SAMPLES = {**CHAPTER_II, **CHAPTER_II_ADDENDA, **CHAPTER_III, **CHAPTER_IV}
RECORDINGS = {"playback-peg": "teach-teach-peg.mcap"}  # a playback's sample replays this sample (made before it)


@app.command("list")
@handle_errors
def list_scenarios(as_json: Annotated[bool, typer.Option("--json", help="One JSON object on stdout.")] = False,
                   wide: Annotated[bool, typer.Option("--wide", help="One column per field, however narrow the terminal.")] = False):
    """The scenarios shipped with pneumactl."""
    from ..sim.scenario import list_scenarios as names
    from ..sim.scenario import load_scenario

    items = [load_scenario(n) for n in names()]
    if as_json:
        print_json({"scenarios": [{"name": s.name, "controller": s.controller, "rig": s.rig, "title": s.title,
                                   "duration_s": s.duration_s} for s in items]})
        return
    con = console()
    title = "Scenarios (pneumactl sim CONTROLLER --scenario NAME)"
    if wide or con.width >= 110:
        t = table(title, ["name", "controller", "rig", "duration [s]", "title"])
        for s in items:
            t.add_row(s.name, s.controller, s.rig, f"{s.duration_s:g}", s.title)
    else:  # a narrow terminal: the names one under another, so that none is cut in two
        t = table(title, ["name / controller / rig, duration", "title"])
        for s in items:
            t.add_row(f"{s.name}\n  {s.controller}\n  {s.rig}, {s.duration_s:g} s", s.title)
    con.print(t)


@app.command("samples")
@handle_errors
def samples(out_dir: Annotated[Path, typer.Argument(help="Where to write the logs.")] = Path("sample_logs"),
            only: Annotated[Optional[list[str]], typer.Option("--only", help="Just this scenario's sample; repeatable.")] = None):
    """Regenerate one short log per chapter II, III and IV scenario (the shipped sample_logs/)."""
    from ..errors import UsageError
    from ..sim.run import run_simulation
    from ..sim.scenario import load_scenario

    unknown = sorted(set(only or ()) - set(SAMPLES))
    if unknown:
        raise UsageError(f"--only {unknown[0]}: no sample log is made from it (they are: {', '.join(SAMPLES)})")
    con = console(stderr=True)
    for name, duration_s in SAMPLES.items():
        if only and name not in only:
            continue
        recording = [f"controller.recording={json.dumps(str(out_dir / RECORDINGS[name]))}"] if name in RECORDINGS else []
        sc = load_scenario(name, [f"scenario.duration_s={duration_s}", *recording])
        path = out_dir / f"{sc.controller}-{name}.mcap"
        outcome = run_simulation(sc, None, path, keep=False)
        con.print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB, {outcome.wall_s:.2f} s)")

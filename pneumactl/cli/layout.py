"""`pneumactl layout foxglove|plotjuggler`: a viewer layout for a rig's run logs."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from ..errors import UsageError
from .common import handle_errors, new_app

app = new_app(help="Foxglove and PlotJuggler layouts for a rig's run logs (docs/viewers.md).", no_args_is_help=True)

TARGET_HELP = "Rig name or recipe path (its default controller's channels), or a run log (.mcap): its own channels."
KIND_HELP = "run: a live run's log (loop timing); sim: a simulation's (the plant's truth)."


def _channels(target: str, controller: str | None, scenario: str | None, kind: str,
              recording: Path | None) -> tuple[str, dict, bool]:
    """(name, topic -> fields, has events) of the logs the layout is for."""
    from ..log import schemas

    if target.endswith(".mcap") or Path(target).suffix == ".mcap":
        if controller or scenario or recording:
            raise UsageError("--controller, --scenario and --from are for a rig; a log's channels are its own")
        from ..log.reader import read_log

        log = read_log(target, columns={})
        channels = {t: c.all_fields for t, c in log.channels.items() if c.all_fields and c.count > 0}
        return Path(target).stem, channels, schemas.EVENTS_TOPIC in log.channels or bool(log.events)
    if kind not in ("run", "sim"):
        raise UsageError(f"--for {kind}: give run (a live run's log) or sim (a simulation's)")
    from ..control.measurement import MeasurementPipeline
    from ..control.registry import CONTROLLERS
    from ..rig.recipe import load_rig
    from ..sim.scenario import load_scenario
    from .sim import recording_overrides

    rig = load_rig(target)
    defaults = {name: spec.default_scenario for name, spec in CONTROLLERS.items() if spec.default_scenario}
    if controller is None and scenario is None:
        runs_here = [c for c, s in defaults.items() if load_scenario(s, []).rig == rig.name]
        if not runs_here:
            raise UsageError(f"{target}: no controller's default scenario runs on this rig; name one with "
                             f"--controller ({', '.join(defaults)})")
        controller = runs_here[0]
    if scenario is None:
        if controller not in defaults:
            raise UsageError(f"--controller {controller}: no such controller ({', '.join(defaults)})")
        scenario = defaults[controller]
    sc = load_scenario(scenario, recording_overrides(controller or load_scenario(scenario, []).controller, recording, []))
    if controller is not None and sc.controller != controller:
        raise UsageError(f"scenario {sc.name} is for controller {sc.controller}, not {controller}")
    if kind == "sim":
        from ..sim.engine import build

        channels = dict(build(sc, rig).channels)
    else:
        from ..control.registry import controller_spec
        from ..run.loop import live_channels
        from ..sim.engine import check_fits_rig

        check_fits_rig(sc, rig)
        law = controller_spec(sc.controller).build(rig, sc.controller_settings, sc.reference, sc)
        channels = live_channels(MeasurementPipeline(rig).fields, law)
    return f"{rig.name}-{sc.controller}-{kind}", channels, True


def _write(text: str, output: Path | None, force: bool) -> None:
    if output is None:
        typer.echo(text, nl=False)
        return
    from .common import writable_file

    if output.exists() and not force:
        raise UsageError(f"-o {output}: the file exists; pass --force to replace it or give another name")
    writable_file(output, "-o").write_text(text)
    typer.echo(f"wrote {output}", err=True)


def _command(viewer: str):
    def command(target: Annotated[str, typer.Argument(metavar="RIG|LOG.mcap", help=TARGET_HELP)],
                controller: Annotated[Optional[str], typer.Option(help="The controller whose channels to lay out (default: the first whose default scenario runs on the rig).")] = None,
                scenario: Annotated[Optional[str], typer.Option(help="A scenario of that controller (default: its default scenario).")] = None,
                kind: Annotated[str, typer.Option("--for", help=KIND_HELP)] = "run",
                recording: Annotated[Optional[Path], typer.Option("--from", metavar="TEACH.mcap", help="playback: the teach run's log it replays.")] = None,
                output: Annotated[Optional[Path], typer.Option("-o", "--output", help="Layout file (default: stdout).")] = None,
                force: Annotated[bool, typer.Option("--force", help="Replace an existing file.")] = False):
        from ..log import layouts

        name, channels, events = _channels(target, controller, scenario, kind, recording)
        layout = layouts.build_layout(name, channels, events)
        _write(layouts.foxglove_json(layout) if viewer == "foxglove" else layouts.plotjuggler_xml(layout), output, force)

    return command


app.command("foxglove", help="A Foxglove layout (JSON; Layouts > Import from file) for a rig's logs.")(
    handle_errors(_command("foxglove")))
app.command("plotjuggler", help="A PlotJuggler layout (XML; File > Load layout) for a rig's logs.")(
    handle_errors(_command("plotjuggler")))

"""The `pneumactl` command: a thin shell over the library.

Heavy imports (numpy, scipy, pandas, matplotlib) happen inside the commands that
need them, so `pneumactl --help` starts fast.
"""

from __future__ import annotations

import typer

from .. import __version__
from . import analyze, design, identify, layout, paper, rigs, run, scenarios, sim, study, valve
from .common import handle_errors, new_app, quiet_end_of_pipe

app = new_app(
    name="pneumactl",
    help="Design, tune, simulate and run controllers on pneumatic servo rigs (Zhu's dissertation).",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
app.add_typer(rigs.app, name="rigs")
app.add_typer(valve.app, name="valve")
app.add_typer(design.app, name="design")
app.add_typer(scenarios.app, name="scenarios")
app.add_typer(paper.app, name="paper")
app.add_typer(layout.app, name="layout")


def _command(name: str, help_text: str, fn) -> None:
    """A top-level command; its whole one-line help in the command list (see new_app)."""
    app.command(name, help=help_text, short_help=help_text)(fn)


_command("sim", "Simulate a controller on a rig for a scenario; log to MCAP.", handle_errors(sim.sim))
_command("analyze", "Error and convergence report of run logs; compare several.", handle_errors(analyze.analyze))
app.add_typer(analyze.log_app, name="log")
_command("run", "Run a controller live on a rig through a DAQ driver (default: the simulated rig).",
         handle_errors(run.run))
_command("tune", "Find gains by optimisation over simulated runs (local cores or a Dask cluster).",
         handle_errors(study.tune))
_command("sweep", "Monte-Carlo or grid sweep: how metrics spread as rig and scenario values vary.",
         handle_errors(study.sweep))
_command("identify", "Fit the rig's simulated plant to logged runs (grey-box, 95 % intervals); write an overlay.",
         handle_errors(identify.identify))
_command("replay", "The model against a logged run, channel by channel (fit %, rms, lag).",
         handle_errors(identify.replay))

def _version(value: bool):
    if value:
        typer.echo(f"pneumactl {__version__}")
        raise typer.Exit()


@app.callback()
def root(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                      help="Print the version and exit.")):
    """Design, tune, simulate and run controllers on pneumatic servo rigs."""


def main() -> None:
    try:
        app()
    except BrokenPipeError:  # while printing help or a usage error into a closed pipe
        raise SystemExit(quiet_end_of_pipe().exit_code) from None


if __name__ == "__main__":
    main()

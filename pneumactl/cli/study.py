"""`pneumactl tune` and `pneumactl sweep`: many simulated runs, on local cores or a Dask cluster."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Optional

import typer

from ..errors import EXIT_UNAVAILABLE, PneumactlError, UsageError
from .common import (
    OVERLAY_HELP,
    ProgressBar,
    console,
    fmt,
    overlay_sets,
    print_json,
    styled,
    table,
    terminate_as_interrupt,
    writable_file,
)

SCHEDULER = Annotated[Optional[str], typer.Option(
    "--scheduler", metavar="tcp://HOST:PORT",
    help="Run on an existing Dask distributed cluster instead of the local cores.")]
WORKERS = Annotated[Optional[int], typer.Option("--workers", help="Local worker processes (default: every core).")]
BATCH = Annotated[Optional[int], typer.Option("--batch", help="Simulations per task (default: about 8 tasks per worker).")]
SET = Annotated[Optional[list[str]], typer.Option("--set", metavar="SECTION.KEY=VALUE",
                                                   help="A fixed scenario or rig value for every run; repeatable.")]
REQUIRE = Annotated[Optional[list[str]], typer.Option("--require", metavar="METRIC<=VALUE",
                                                       help="A requirement on a metric (SI), e.g. 'mean_rise_time_s<=0.25'; repeatable.")]
EXPORT = Annotated[Optional[Path], typer.Option("--export", metavar="FILE.csv|FILE.parquet",
                                                 help="Every evaluation as a table.")]
PLOT = Annotated[Optional[Path], typer.Option("--plot", metavar="FILE.png", help="A picture of the study.")]
OVERLAY = Annotated[Optional[Path], typer.Option("--overlay", metavar="OVERLAY.toml", help=OVERLAY_HELP)]
MAX_SAT = Annotated[float, typer.Option("--max-saturation", help="Share of samples the valve command may sit beyond its range.")]


def _job(controller: str, scenario: Optional[str], rig: Optional[str], sets: list[str], keys, max_saturation: float):
    from ..control.registry import controller_spec, default_scenario
    from ..sim.scenario import load_scenario
    from ..study.evaluate import Job
    from ..study.spec import is_scenario_key

    controller_spec(controller)
    name = scenario or default_scenario(controller)
    sc_sets = [s for s in sets if is_scenario_key(s.split("=", 1)[0])]
    rig_sets = [s for s in sets if not is_scenario_key(s.split("=", 1)[0])]
    sc = load_scenario(name, sc_sets)  # fails here, once, on a bad --set
    if sc.controller != controller:
        raise UsageError(f"scenario {sc.name} is for controller {sc.controller}, not {controller}")
    if not 0.0 <= max_saturation <= 1.0:
        raise UsageError("--max-saturation must be a share of 0 ... 1")
    return Job(controller, name, rig, tuple(sc_sets), tuple(rig_sets), max_saturation, tuple(keys)), sc


def _check_outputs(outputs: list[tuple[str, Path | None]], force: bool) -> None:
    """Output files, checked before the work: writable, not existing unless --force, and no two
    options naming the same file (one would overwrite the other)."""
    seen: dict[Path, str] = {}
    for option, out in outputs:
        if out is None:
            continue
        writable_file(out, option)
        if out.exists() and not force:
            raise UsageError(f"{option} {out}: the file exists; pass --force to replace it")
        key = out.resolve()
        if key in seen:
            raise UsageError(f"{option} {out}: {seen[key]} names the same file")
        seen[key] = option


def _sidecar_output(export: Path | None) -> list[tuple[str, Path | None]]:
    return [("--export (its spec)", spec_sidecar(export))] if export is not None and export.suffix == ".csv" else []


def _check_options(seed: int, workers: int | None, batch: int | None, export: Path | None) -> None:
    """What can be refused before any simulation runs (each a usage error naming the option)."""
    if seed < 0:
        raise UsageError(f"--seed must be a non-negative integer, not {seed}")
    if workers is not None and workers < 1:
        raise UsageError(f"--workers must be at least 1, not {workers}")
    if batch is not None and batch < 1:
        raise UsageError(f"--batch must be at least 1 simulation per task, not {batch}")
    if export is not None:
        if export.suffix not in (".csv", ".parquet"):
            raise UsageError(f"--export {export}: give a .csv or .parquet file name")
        if export.suffix == ".parquet":
            import importlib.util

            if importlib.util.find_spec("pyarrow") is None:
                raise PneumactlError("--export .parquet needs pyarrow: pip install 'pneumactl[parquet]' (or export "
                                     ".csv)", EXIT_UNAVAILABLE)


def _trial_values(option: str, spec) -> list[float]:
    """The values of a --param or --vary that bound what the study will try."""
    if option == "--param":
        return [spec.low, spec.high]
    if spec.kind in ("uniform", "grid"):
        return [spec.args[0], spec.args[1]]
    if spec.kind == "normal":
        return [spec.args[0]]
    return list(spec.args)


def _check_keys(job, option: str, specs) -> None:
    """Each searched or varied key, at the ends of its range, through the recipes' own validation
    (no simulation): an unknown key, a unit suffix the key does not take or a range the value may
    not have is refused here with its option, not as a study whose every sample failed."""
    from ..errors import PneumactlError
    from ..rig.recipe import load_rig
    from ..sim.scenario import load_scenario
    from ..study.spec import is_scenario_key

    for spec in specs:
        for value in _trial_values(option, spec):
            item = f"{spec.key}={float(value)!r}"
            sc_over = [*job.scenario_overrides, *([item] if is_scenario_key(spec.key) else [])]
            rig_over = [*job.rig_overrides, *([] if is_scenario_key(spec.key) else [item])]
            try:
                sc = load_scenario(job.scenario, sc_over)
                load_rig(job.rig or sc.rig, rig_over)
            except PneumactlError as exc:
                text = str(exc).split(": ", 1)[-1] if str(exc).startswith(("--set", "rig override")) else str(exc)
                raise UsageError(f"{option} {spec.key}={value:g}: {text}") from None


def _check_baseline(job, metric_names: list[tuple[str, str]] = ()) -> None:
    """One run with the fixed values before the study: a bad --set or rig value is reported
    here, once, not as thousands of failed samples; and the kernels are compiled (or loaded)
    here, once, before the workers start and load them from the cache. Every metric an
    --objective or --require names must be one this run reports."""
    from ..study.evaluate import evaluate

    first = evaluate(job, {})
    if "duration_s" not in first:  # refused before it simulated: a bad fixed value
        raise UsageError(first["failure"])
    known = sorted(k for k, v in first.items() if isinstance(v, (int, float)) and not isinstance(v, bool))
    for option, name in metric_names:
        if name not in first:
            raise UsageError(f"{option}: no metric {name!r} in a {job.controller} run of {job.scenario} "
                             f"(its metrics: {', '.join(known)})")


COUNT_COLUMNS = ("sample", "evaluation", "samples", "bounces")
COUNT_ENDINGS = ("_count", "_hops", "_cycles", "_switchings")


def spec_sidecar(path: Path) -> Path:
    """Where a CSV export's spec goes: beside it, `<name>.csv.spec.json`."""
    return path.with_name(path.name + ".spec.json")


def _export(frame, path: Path, spec: dict) -> Path:
    """Every evaluation as a table that records how it was made: the spec (with the pneumactl
    version) in a `.spec.json` beside a CSV, or in the Parquet file's pandas metadata."""
    import json

    frame = frame.copy()
    frame.attrs["pneumactl_spec"] = spec
    for name in frame.columns:  # counts are integers (nullable: a failed run has none)
        if name in COUNT_COLUMNS or name.endswith(COUNT_ENDINGS):
            values = frame[name]
            if values.dtype.kind == "f" and (values.dropna() == values.dropna().round()).all():
                frame[name] = values.astype("Int64")
    if path.suffix == ".parquet":
        try:
            frame.to_parquet(path)
        except ImportError:
            from ..errors import PneumactlError

            raise PneumactlError("--export .parquet needs pyarrow: pip install 'pneumactl[parquet]' (or export .csv)",
                                 69) from None
    elif path.suffix == ".csv":
        frame.to_csv(path, index=False)  # a plain table: pandas.read_csv(path) reads it as it is
        spec_sidecar(path).write_text(json.dumps(spec, default=str, indent=2) + "\n")
    else:
        raise UsageError(f"--export {path}: give a .csv or .parquet file name")
    return path


def tune(controller: Annotated[str, typer.Argument(help="Controller: mrac, force-smc.")],
         param: Annotated[list[str], typer.Option("--param", metavar="KEY=LO:HI[:log]",
                                                  help="A value to search, in the key's unit; repeatable.")],
         objective: Annotated[str, typer.Option(help="Metric to minimise, or a weighted sum (w*metric+...).")],
         rig: Annotated[Optional[str], typer.Option(help="Rig name or recipe path (default: the scenario's).")] = None,
         scenario: Annotated[Optional[str], typer.Option(help="Scenario name or path.")] = None,
         set_: SET = None, overlay: OVERLAY = None, require: REQUIRE = None, max_saturation: MAX_SAT = 0.25,
         generations: Annotated[int, typer.Option(help="Differential-evolution generations at most.")] = 12,
         population: Annotated[int, typer.Option(help="Population size per searched value (scipy popsize).")] = 6,
         seed: Annotated[int, typer.Option(help="Seed of the search.")] = 1,
         scheduler: SCHEDULER = None, workers: WORKERS = None, batch: BATCH = None,
         export: EXPORT = None, plot: PLOT = None,
         write: Annotated[Optional[Path], typer.Option("--write", metavar="TUNED.toml",
                                                       help="The scenario with the tuned values written in.")] = None,
         force: Annotated[bool, typer.Option("--force", help="Replace existing --export, --plot and --write files.")] = False,
         as_json: Annotated[bool, typer.Option("--json", help="One JSON object on stdout.")] = False):
    """Search gains (any scenario or rig value) that minimise an objective under requirements,
    by differential evolution over simulated runs (scipy.optimize)."""
    from ..study.execute import StudyLost, make_executor
    from ..study.spec import Objective, Param, Requirement
    from ..study.tune import max_evaluations, run_tune, write_tuned_scenario

    _check_options(seed, workers, batch, export)
    params = [Param.parse(p) for p in param]
    obj = Objective.parse(objective)
    reqs = [Requirement.parse(r) for r in require or []]
    if not 1 <= generations <= 1000 or not 2 <= population <= 100:
        raise UsageError("--generations must be 1 ... 1000 and --population 2 ... 100")
    _check_outputs([("--export", export), ("--plot", plot), ("--write", write), *_sidecar_output(export)], force)
    job, sc = _job(controller, scenario, rig, [*(set_ or []), *overlay_sets(overlay)], [p.key for p in params],
                   max_saturation)
    _check_keys(job, "--param", params)
    _check_baseline(job, [("--objective", name) for _, name in obj.terms]
                    + [("--require", r.metric) for r in reqs])
    start = _starting_point(sc, params)
    terminate_as_interrupt()
    executor = make_executor(scheduler, workers, batch)
    bar = ProgressBar(f"tune {controller}", max_evaluations(len(params), population, generations))
    bar.update(0, "starting the workers")  # the first batch may wait for the kernels to compile
    t0 = time.perf_counter()
    try:
        result = run_tune(job, params, obj, reqs, executor, start, generations, population, seed,
                          progress=lambda done, best: bar.update(done, f"best {best:.4g}"))
    except StudyLost as exc:  # the search cannot go on without its evaluations
        raise PneumactlError(str(exc), EXIT_UNAVAILABLE) from None
    finally:
        bar.stop()
        executor.close()
    wall = time.perf_counter() - t0
    how = (f"pneumactl tune, differential evolution, {result.evaluations} evaluations, objective {obj}"
           + (f", requiring {', '.join(map(str, reqs))}" if reqs else ""))
    written = {}
    if export is not None:
        written["export"] = str(_export(result.table, export, _tune_spec(job, params, obj, reqs, generations,
                                                                         population, seed)))
    if plot is not None:
        written["plot"] = str(_plot_tune(result, plot))
    if write is not None and result.best is not None:
        write_tuned_scenario(sc.path, list(job.scenario_overrides), result.best, how, write)
        written["write"] = str(write)
    summary = {"controller": controller, "scenario": sc.name, "objective": str(obj),
               "requirements": [str(r) for r in reqs], "evaluations": result.evaluations, "wall_time_s": wall,
               "where": executor.where, "optimiser": result.message, "best": result.best, "written": written}
    if as_json:
        print_json(summary)
    else:
        con = console()
        con.print(styled(("tune", "bold"), f" {controller} on {sc.name}: {result.evaluations} evaluations in "
                                           f"{wall:.1f} s on {executor.where}; objective {obj}"))
        if result.best is not None:
            t = table("Best feasible evaluation", ["value", "tuned"])
            for k, v in result.best["values"].items():
                t.add_row(k, fmt(v, 5))
            con.print(t)
            m = table("Its metrics", ["metric", "value"])
            shown = ("mean_rise_time_s", "max_overshoot_pct", "max_steady_state_error_m", "rms_tracking_error_m",
                     *[r.metric for r in reqs], *[n for _, n in obj.terms])
            for k in dict.fromkeys(shown):
                if k in result.best["metrics"]:
                    m.add_row(k, fmt(result.best["metrics"][k], 5))
            con.print(m)
        for kind, p in written.items():
            con.print(f"wrote {kind}: {p}")
    if result.best is None:
        typer.echo("pneumactl: error: no evaluation met the requirements and the rig's limits", err=True)
        raise typer.Exit(1)


def _tune_spec(job, params, obj, reqs, generations, population, seed) -> dict:
    from .. import __version__

    return {"command": "tune", "controller": job.controller, "scenario": job.scenario, "rig": job.rig,
            "scenario_overrides": list(job.scenario_overrides), "rig_overrides": list(job.rig_overrides),
            "param": [f"{p.key}={p.low:g}:{p.high:g}" + (":log" if p.log else "") for p in params],
            "objective": str(obj), "require": [str(r) for r in reqs], "generations": generations,
            "population": population, "seed": seed, "max_saturation": job.max_saturation,
            "pneumactl_version": __version__}


def _starting_point(sc, params) -> dict[str, float]:
    """Each searched value as the scenario (with --set) has it, in the key's own unit."""
    from ..units import from_si

    start = {}
    for p in params:
        section, written = p.key.split(".", 1)
        entry = next((e for e in sc.entries if e.written == written and e.key.startswith(section + ".")), None)
        if entry is None or isinstance(entry.value, bool) or not isinstance(entry.value, (int, float)):
            continue
        base = entry.key.split(".", 1)[1]
        suffix = written[len(base) + 1:]
        value = from_si(float(entry.value), suffix) if suffix else float(entry.value)
        if p.low <= value <= p.high:
            start[p.key] = value
    return start


def _plot_tune(result, path: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..analyze.plot import save_figure

    frame = result.table
    fig, ax = plt.subplots(figsize=(7, 4))
    feasible = frame["feasible"].astype(bool)
    ax.semilogy(frame.loc[feasible, "evaluation"], frame.loc[feasible, "score"], ".", ms=3, label="feasible")
    ax.semilogy(range(1, len(result.history) + 1), result.history, "k-", lw=1.2, label="best so far")
    ax.set_xlabel("evaluation")
    ax.set_ylabel("objective (infeasible >= 1e3)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path, "--plot")


def sweep(controller: Annotated[str, typer.Argument(help="Controller: mrac, force-smc.")],
          vary: Annotated[list[str], typer.Option("--vary", metavar="KEY=DIST",
                                                  help="uniform:LO:HI, normal:MU:SIGMA, choice:A,B or grid:LO:HI:N, in the key's unit; repeatable.")],
          rig: Annotated[Optional[str], typer.Option(help="Rig name or recipe path (default: the scenario's).")] = None,
          scenario: Annotated[Optional[str], typer.Option(help="Scenario name or path.")] = None,
          samples: Annotated[int, typer.Option(help="Monte-Carlo samples (per grid point when grids are given).")] = 100,
          seed: Annotated[int, typer.Option(help="Seed: sample i is drawn from (seed, i).")] = 1,
          set_: SET = None, overlay: OVERLAY = None, require: REQUIRE = None, max_saturation: MAX_SAT = 0.25,
          scheduler: SCHEDULER = None, workers: WORKERS = None, batch: BATCH = None,
          export: EXPORT = None, plot: PLOT = None,
          force: Annotated[bool, typer.Option("--force", help="Replace existing --export and --plot files.")] = False,
          as_json: Annotated[bool, typer.Option("--json", help="One JSON object on stdout.")] = False):
    """Monte-Carlo or grid sweep over rig and scenario values: each metric's spread, the failure
    rate against --require, and each metric's sensitivity to each varied value."""
    from ..study.execute import make_executor
    from ..study.spec import Requirement, Vary
    from ..study.sweep import plot_sweep, run_sweep

    _check_options(seed, workers, batch, export)
    varies = [Vary.parse(v) for v in vary]
    reqs = [Requirement.parse(r) for r in require or []]
    if not 1 <= samples <= 1_000_000:
        raise UsageError("--samples must be 1 ... 1000000")
    _check_outputs([("--export", export), ("--plot", plot), *_sidecar_output(export)], force)
    job, sc = _job(controller, scenario, rig, [*(set_ or []), *overlay_sets(overlay)], [v.key for v in varies],
                   max_saturation)
    _check_keys(job, "--vary", varies)
    _check_baseline(job, [("--require", r.metric) for r in reqs])
    terminate_as_interrupt()
    executor = make_executor(scheduler, workers, batch)
    t0 = time.perf_counter()
    bar = None
    try:
        from ..study.sweep import sample_points

        bar = ProgressBar(f"sweep {controller}", len(sample_points(varies, samples, seed)))
        failed = [0]

        def progress(done, total, batch_done):
            failed[0] += sum(1 for _, r in batch_done if not r.get("ok"))
            bar.update(done, f"{failed[0]} failed")

        result = run_sweep(job, varies, samples, seed, reqs, executor, progress)
    finally:
        if bar is not None:
            bar.stop()
        executor.close()
    wall = time.perf_counter() - t0
    written = {}
    if export is not None:
        written["export"] = str(_export(result.table, export, result.spec))
    if result.lost is not None:  # what was done is kept; the one line says what was lost
        raise PneumactlError(f"{result.lost}" + (f"; the {len(result.table)} samples done are in {export} "
                                                  "(marked partial)" if export is not None else ""),
                             result.lost.exit_code)
    if plot is not None:
        written["plot"] = str(plot_sweep(result, varies, plot))
    s = result.summary
    if as_json:
        print_json({"spec": result.spec, "summary": s, "wall_time_s": wall, "where": executor.where,
                    "written": written})
        return
    con = console()
    con.print(styled(("sweep", "bold"), f" {controller} on {sc.name}: {s['samples']} samples in {wall:.1f} s on "
                                        f"{executor.where}; {s['physically_failed']} broke a physical limit; "
                                        f"failure rate {s['failure_rate'] * 100:.1f} %"
                                        + (f" against {', '.join(s['requirements'])}" if s["requirements"] else "")))
    t = table("Metrics over the samples that kept the rig's limits", ["metric", "p5", "p50", "p95", "worst"])
    for m, d in s["metrics"].items():
        t.add_row(m, fmt(d["p5"], 4), fmt(d["p50"], 4), fmt(d["p95"], 4), fmt(d["worst"], 4))
    con.print(t)
    keys = [v.key for v in varies]
    t = table("Sensitivity (Spearman rank correlation of metric with value)", ["metric", *keys])
    for m, sens in s["sensitivity"].items():
        t.add_row(m, *[fmt(sens.get(k), 3) for k in keys])
    con.print(t)
    for kind, p in written.items():
        con.print(f"wrote {kind}: {p}")

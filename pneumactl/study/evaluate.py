"""One evaluation of a study: a real simulation through the same engine and report code as
`pneumactl sim` and `analyze` (no log file), reduced to flat metrics.

This module is what a worker process or a Dask worker imports; a `Job` is small and
picklable, and `run_batch` evaluates several points per task so scheduling costs little
beside a 20 ms simulation.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from .spec import is_scenario_key


@dataclass(frozen=True)
class Job:
    """Everything a worker needs: which controller, scenario and rig, the fixed overrides,
    and the physical limits a run must respect."""

    controller: str
    scenario: str  # name or path
    rig: str | None  # name or path; None: the scenario's rig
    scenario_overrides: tuple[str, ...] = ()
    rig_overrides: tuple[str, ...] = ()
    max_saturation: float = 0.25  # share of samples the valve command may sit beyond its range
    keys: tuple[str, ...] = field(default=())  # the varied keys, in order


def _text(value: float) -> str:
    return repr(float(value))


@functools.lru_cache(maxsize=8)
def _scenario(name: str, overrides: tuple[str, ...]):
    """A study's scenario, read once per worker while its samples vary only rig values (a Scenario is frozen)."""
    from ..sim.scenario import load_scenario

    return load_scenario(name, list(overrides))


def evaluate(job: Job, values: dict[str, float]) -> dict:
    """Simulate with ``values`` applied and return its metrics (SI), `ok` and `failure`."""
    from ..errors import PneumactlError
    from ..rig.recipe import load_rig
    from ..sim.engine import build, simulate
    sc_over = list(job.scenario_overrides) + [f"{k}={_text(v)}" for k, v in values.items() if is_scenario_key(k)]
    rig_over = list(job.rig_overrides) + [f"{k}={_text(v)}" for k, v in values.items() if not is_scenario_key(k)]
    try:
        sc = _scenario(job.scenario, tuple(sc_over))
        rig = load_rig(job.rig or sc.rig, rig_over)
        setup = build(sc, rig)
        result = simulate(setup)
    except PneumactlError as exc:  # a value the recipe refuses, a reference beyond the travel ...
        return {"ok": False, "failure": str(exc)}
    return run_metrics(result, job)


def run_metrics(result, job: Job) -> dict:
    from ..analyze.log_report import scalar_metrics
    from ..analyze.report import from_result
    from ..log import schemas

    setup = result.setup
    rig = setup.rig
    state = result.data[schemas.STATE_TOPIC]
    n = len(state)
    report = {"general": {"duration_s": n * setup.control_dt_s, "samples": n}, "chapter2": from_result(result)}
    m = scalar_metrics(report)
    steps = report["chapter2"].get("steps", [])
    if steps:
        m["max_steady_state_error_m"] = max(abs(s["steady_state_error_m"]) for s in steps)
        m["max_steady_state_error_max_m"] = max(s["steady_state_error_max_m"] for s in steps)
    truth = result.data[schemas.TRUTH_TOPIC]
    x, p_a, p_b = result.column(schemas.TRUTH_TOPIC, "x_m"), result.column(schemas.TRUTH_TOPIC, "p_a_pa"), \
        result.column(schemas.TRUTH_TOPIC, "p_b_pa")
    f_a = result.column(schemas.STATE_TOPIC, "f_a_n") if "f_a_n" in result.channels[schemas.STATE_TOPIC] else None
    m.update({
        "peak_force_n": float(np.max(np.abs(f_a))) if n and f_a is not None else math.nan,
        "max_pressure_pa": float(max(p_a.max(), p_b.max())) if len(truth) else math.nan,
        "x_min_m": float(x.min()) if len(truth) else math.nan,
        "x_max_m": float(x.max()) if len(truth) else math.nan,
        "valve_saturated_fraction": _saturated_fraction(result, rig) if n else math.nan,
    })
    failure = ""
    lim = rig.limits
    if result.fault:
        failure = result.fault
    elif m["max_pressure_pa"] > lim.p_max_pa:
        failure = f"pressure {m['max_pressure_pa'] / 1e5:.2f} bar above the limit {lim.p_max_pa / 1e5:g} bar"
    elif lim.f_max_n is not None and m["peak_force_n"] > lim.f_max_n:
        failure = f"actuator force {m['peak_force_n']:.1f} N above the limit {lim.f_max_n:g} N"
    elif m["x_min_m"] < lim.x_min_m or m["x_max_m"] > lim.x_max_m:
        failure = f"travel {m['x_min_m'] * 1e3:.1f} ... {m['x_max_m'] * 1e3:.1f} mm beyond the limits"
    elif m["valve_saturated_fraction"] > job.max_saturation:
        failure = (f"valve command saturated {m['valve_saturated_fraction'] * 100:.0f} % of the time "
                   f"(allowed {job.max_saturation * 100:g} %)")
    m["ok"] = not failure
    m["failure"] = failure
    return m


def _saturated_fraction(result, rig) -> float:
    """Share of samples any proportional valve's command (a controller's `u_..._v` volts, one per
    valve) lay beyond its valve's range; NaN for a rig of on/off valves, which cannot saturate."""
    from ..log import schemas

    fields = [f for f in result.channels.get(schemas.COMMAND_TOPIC, ()) if f.startswith("u_") and f.endswith("_v")]
    valves = [vb.valve for vb in rig.valves if not vb.is_solenoid]
    if not fields or not valves:
        return math.nan
    lo, hi = min(v.min_voltage_v for v in valves), max(v.max_voltage_v for v in valves)
    out = np.zeros(len(result.data[schemas.COMMAND_TOPIC]), dtype=bool)
    for f in fields:
        u = result.column(schemas.COMMAND_TOPIC, f)
        out |= (u < lo) | (u > hi)
    return float(np.mean(out))


def run_batch(job: Job, batch: list[tuple[int, dict[str, float]]]) -> list[tuple[int, dict]]:
    """Evaluate (index, values) pairs in order; what a worker task does."""
    return [(i, evaluate(job, values)) for i, values in batch]

"""`pneumactl tune`: gains by global optimisation over simulated runs.

scipy's differential evolution does the search (a population method: each generation is
one batch of independent simulations, which is what a process pool or a Dask cluster runs
well). Every evaluation is a real simulation through the engine and the report code; a run
that breaks a requirement or a physical limit scores above every run that keeps them
(penalty 1e3 + its violations), so the optimiser is steered back into the feasible region.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .spec import Objective, Param, Requirement

INFEASIBLE = 1e3


def score(metrics: dict, objective: Objective, requires: list[Requirement]) -> tuple[float, bool]:
    """(value to minimise, feasible)."""
    if not metrics.get("ok", False):
        return INFEASIBLE * 10, False
    value = objective.value(metrics)
    violation = sum(r.violation(metrics) for r in requires)
    if not math.isfinite(value):
        return INFEASIBLE * 10, False
    if violation > 0:
        return INFEASIBLE + violation, False
    return value, True


@dataclass
class TuneResult:
    table: object  # pandas DataFrame of every evaluation, in order
    best: dict | None  # values, metrics, score of the best feasible evaluation
    evaluations: int
    message: str
    history: list[float] = field(default_factory=list)  # best score after each evaluation


class _Evaluations:
    """The `workers` map scipy's optimiser calls with each generation: evaluates the whole
    generation as one batch on the executor and records every evaluation."""

    def __init__(self, job, params: list[Param], objective, requires, executor, progress=None):
        self.job, self.params, self.objective, self.requires = job, params, objective, requires
        self.executor, self.progress = executor, progress
        self.rows: list[dict] = []
        self.best_score = math.inf
        self.history: list[float] = []

    def values(self, x) -> dict[str, float]:
        return {p.key: float(p.from_search(xi)) for p, xi in zip(self.params, x)}

    def __call__(self, func, population):
        xs = [np.asarray(x, dtype=float) for x in population]
        start = len(self.rows)
        points = [(start + k, self.values(x)) for k, x in enumerate(xs)]
        results = self.executor.run(self.job, points)
        scores = []
        for i, values in points:
            m = results[i]
            s, feasible = score(m, self.objective, self.requires)
            self.best_score = min(self.best_score, s)
            self.history.append(self.best_score)
            self.rows.append({"evaluation": i, **values, "score": s, "feasible": feasible, **m})
            scores.append(s)
        if self.progress is not None:
            self.progress(len(self.rows), self.best_score)
        return scores


def max_evaluations(n_params: int, population: int, generations: int) -> int:
    """The evaluations differential_evolution makes at most (it may stop earlier, at its tol): a
    population of popsize x N members, at least 5, rounded up to a power of two for the Sobol
    start, evaluated once at the start and once per generation (scipy's DifferentialEvolutionSolver)."""
    members = max(5, population * max(1, n_params))
    return 2 ** math.ceil(math.log2(members)) * (generations + 1)


def run_tune(job, params: list[Param], objective: Objective, requires: list[Requirement], executor,
             start: dict[str, float] | None = None, generations: int = 12, population: int = 6, seed: int = 1,
             progress=None) -> TuneResult:
    import pandas as pd
    from scipy.optimize import differential_evolution

    ev = _Evaluations(job, params, objective, requires, executor, progress)
    bounds = [p.bounds for p in params]
    x0 = None
    if start:
        x0 = np.array([min(max(p.to_search(start[p.key]), lo), hi) if p.key in start else 0.5 * (lo + hi)
                       for p, (lo, hi) in zip(params, bounds)])
    res = differential_evolution(lambda x: math.nan, bounds, workers=ev, updating="deferred", maxiter=generations,
                                 popsize=population, seed=seed, polish=False, x0=x0, tol=1e-3, init="sobol")
    frame = pd.DataFrame(ev.rows)
    best = None
    feasible = frame[frame["feasible"]] if len(frame) else frame
    if len(feasible):
        row = feasible.loc[feasible["score"].idxmin()]
        best = {"values": {p.key: float(row[p.key]) for p in params}, "score": float(row["score"]),
                "evaluation": int(row["evaluation"]),
                "metrics": {k: row[k] for k in frame.columns
                            if k not in {p.key for p in params} | {"evaluation", "score", "feasible"}}}
    return TuneResult(frame, best, len(frame), str(res.message), ev.history)


def write_tuned_scenario(scenario_path: str, overrides: list[str], best: dict, how: str, out) -> None:
    """The scenario as used (with --set), the tuned values written in, each with a comment
    saying how it was found."""
    from pathlib import Path

    import tomlkit

    from ..rig.overrides import apply_overrides
    from ..rig.schema import read_toml

    doc = read_toml(Path(scenario_path))
    apply_overrides(doc, overrides, scenario_path)
    for key, value in best["values"].items():
        section, name = key.split(".", 1)
        if section not in doc:
            continue  # a rig value: reported, not written into the scenario
        item = tomlkit.item(float(value))  # full precision: the file reproduces the tuned run exactly
        item.comment(f"tuned: {how}")
        doc[section][name] = item
    doc["scenario"]["name"] = f"{doc['scenario']['name']}-tuned"
    Path(out).write_text(tomlkit.dumps(doc))

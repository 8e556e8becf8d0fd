"""`pneumactl sweep`: how a controller's metrics spread when rig and scenario values vary.

Monte-Carlo samples are drawn per sample index from (seed, index), so sample i is the same
values whichever worker ran it and however many samples were asked; grid sweeps enumerate
the product of their axes.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from .. import __version__
from ..errors import UsageError
from .spec import Requirement, Vary


def sample_points(varies: list[Vary], samples: int, seed: int) -> list[tuple[int, dict[str, float]]]:
    grids = [v for v in varies if v.kind == "grid"]
    draws = [v for v in varies if v.kind != "grid"]
    if grids:
        axes = list(itertools.product(*[g.grid() for g in grids]))
        n = len(axes) * (samples if draws else 1)
    else:
        axes, n = [()], samples
    if n > 1_000_000:
        raise UsageError(f"the sweep asks for {n} simulations; at most 1000000")
    points = []
    for i in range(n):
        rng = np.random.default_rng(np.random.SeedSequence([seed, i]))
        values = dict(zip((g.key for g in grids), axes[i % len(axes)]))
        values.update({v.key: v.draw(rng) for v in draws})
        points.append((i, values))
    return points


@dataclass
class SweepResult:
    table: object  # pandas DataFrame: sample, the varied values, the metrics, ok, failure
    summary: dict  # per metric: p5, p50, p95, worst, mean; failure rate; sensitivities
    spec: dict
    lost: object = None  # StudyLost: the cluster went away; the table holds the samples done before


HEADLINE = ("mean_rise_time_s", "max_overshoot_pct", "max_steady_state_error_m", "rms_tracking_error_m",
            "max_tracking_error_m", "force_amplitude_ratio", "force_phase_lag_deg", "peak_force_n",
            "valve_saturated_fraction", "final_f_v_hat_n_s_m", "final_f_cpos_hat_n", "final_f_cneg_hat_n")
# metrics whose worst case is the farthest from an ideal value, not the largest
_IDEAL = {"force_amplitude_ratio": 1.0}


def summarise(frame, varies: list[Vary], requires: list[Requirement]) -> dict:
    from scipy.stats import spearmanr

    keys = [v.key for v in varies]
    metrics = [c for c in HEADLINE if c in frame.columns and frame[c].notna().any()]
    metrics += [r.metric for r in requires if r.metric in frame.columns and r.metric not in metrics]
    ok = frame["ok"].astype(bool)
    met = ok.copy()
    for r in requires:
        met &= frame.apply(lambda row, r=r: r.violation(row.to_dict()) == 0.0, axis=1)
    out = {"samples": int(len(frame)), "physically_failed": int((~ok).sum()),
           "failure_rate": float(1.0 - met.mean()) if len(frame) else math.nan,
           "requirements": [str(r) for r in requires], "metrics": {}, "sensitivity": {}}
    for m in metrics:
        col = frame.loc[ok, m].astype(float).dropna()
        if col.empty:
            continue
        worst = float(col.loc[(col - _IDEAL[m]).abs().idxmax()] if m in _IDEAL else col.max())
        out["metrics"][m] = {"p5": float(col.quantile(0.05)), "p50": float(col.quantile(0.5)),
                             "p95": float(col.quantile(0.95)), "worst": worst, "mean": float(col.mean())}
        sens = {}
        for k in keys:
            x = frame.loc[col.index, k].astype(float)
            if x.nunique() > 1 and col.nunique() > 1:
                rho = spearmanr(x, col).statistic
                sens[k] = float(rho) if math.isfinite(rho) else math.nan
        out["sensitivity"][m] = sens
    return out


def run_sweep(job, varies: list[Vary], samples: int, seed: int, requires: list[Requirement], executor,
              progress=None) -> SweepResult:
    import pandas as pd

    from .execute import StudyLost

    points = sample_points(varies, samples, seed)
    lost = None
    try:
        results = executor.run(job, points, progress)
    except StudyLost as exc:
        if not exc.done:
            raise
        results, lost = exc.done, exc
    rows = []
    for i, values in points:
        if i not in results:
            continue
        r = results[i]
        rows.append({"sample": i, **values, **{k: v for k, v in r.items()}})
    frame = pd.DataFrame(rows)
    if "failure" not in frame:
        frame["failure"] = ""
    spec = {"command": "sweep", "controller": job.controller, "scenario": job.scenario, "rig": job.rig,
            "scenario_overrides": list(job.scenario_overrides), "rig_overrides": list(job.rig_overrides),
            "vary": [f"{v.key}={v.kind}:{':'.join(map(str, v.args))}" for v in varies], "samples": samples,
            "seed": seed, "require": [str(r) for r in requires], "pneumactl_version": __version__}
    if lost is not None:
        spec["partial"] = f"{len(rows)} of {len(points)} samples: {lost}"
    return SweepResult(frame, summarise(frame, varies, requires), spec, lost)


def plot_sweep(result: SweepResult, varies: list[Vary], path) -> object:
    """One row per headline metric: its histogram, then the metric against each varied value."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..analyze.plot import save_figure

    frame = result.table
    metrics = list(result.summary["metrics"])[:6] or ["samples"]
    cols = 1 + len(varies)
    fig, axes = plt.subplots(len(metrics), cols, figsize=(3.2 * cols, 2.4 * len(metrics)), squeeze=False)
    ok = frame["ok"].astype(bool)
    for r, m in enumerate(metrics):
        if m not in frame:
            continue
        axes[r, 0].hist(frame.loc[ok, m].astype(float).dropna(), bins=30, color="tab:blue")
        axes[r, 0].set_xlabel(m, fontsize=8)
        axes[r, 0].set_ylabel("samples [count]", fontsize=7)
        for c, v in enumerate(varies, start=1):
            axes[r, c].plot(frame.loc[ok, v.key], frame.loc[ok, m], ".", ms=2)
            axes[r, c].plot(frame.loc[~ok, v.key], [np.nan] * int((~ok).sum()), "rx")
            axes[r, c].set_xlabel(v.key, fontsize=8)
            axes[r, c].set_ylabel(m, fontsize=7)
    fig.suptitle(f"sweep of {result.spec['controller']} on {result.spec['scenario']}: {len(frame)} samples")
    fig.tight_layout()
    return save_figure(fig, path, "--plot")

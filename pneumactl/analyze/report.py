"""Chapter II run reports from logged channels (the same arrays a log holds).

A report is a dict of sections with unit-suffixed keys; `sections` picks what
applies from the channels present: step responses, periodic tracking, force
tracking, adaptive estimates, payload changes.
"""

from __future__ import annotations

import math

import numpy as np

from ..log import schemas
from . import metrics

ESTIMATES = ("f_v_hat_n_s_m", "f_cpos_hat_n", "f_cneg_hat_n")


class Channels:
    """topic -> (fields, rows) with column access by name."""

    def __init__(self, data: dict[str, tuple[tuple[str, ...], np.ndarray]]):
        self.data = data

    def has(self, topic: str, field: str) -> bool:
        return topic in self.data and field in self.data[topic][0]

    def col(self, topic: str, field: str) -> np.ndarray:
        fields, rows = self.data[topic]
        return rows[:, fields.index(field)]


def _reference_kind(x_d: np.ndarray) -> str:
    jumps = np.abs(np.diff(x_d))
    if len(x_d) < 3 or np.ptp(x_d) == 0:
        return "constant"
    return "steps" if np.count_nonzero(jumps > 0.25 * np.ptp(x_d)) >= 1 else "periodic"


def _period_s(t: np.ndarray, x_d: np.ndarray) -> float:
    """Fundamental period of a periodic reference from its crossings of the mid-level: twice
    the median spacing of all crossings (up and down), so two seconds of a 1 Hz sine that
    crosses upward only once still give 1 s. NaN when the reference crosses fewer than twice."""
    centred = x_d - 0.5 * (x_d.max() + x_d.min())
    above = centred >= 0
    i = np.flatnonzero(above[:-1] != above[1:])
    if len(i) < 2:
        return math.nan
    # each crossing time interpolated between the two samples around it
    t_cross = t[i] + (t[i + 1] - t[i]) * centred[i] / (centred[i] - centred[i + 1])
    return float(2.0 * np.median(np.diff(t_cross)))


# fewer samples than this and a section is not computed (a note says why instead)
MIN_SAMPLES = 3


def chapter2_report(ch: Channels, payload_changes_s: list[float] | None = None,
                    plant_truth: dict[str, float] | None = None, position_shape: bool = True) -> dict:
    """``plant_truth``: the simulated plant's own friction values (estimate name -> value),
    when the run was simulated, so each estimate is also reported against what it estimates.
    ``position_shape=False``: no step or periodic-tracking report of x_d (a taught path is
    neither; the playback report has its error)."""
    out: dict = {}
    notes: list[str] = []
    st, ref, est = schemas.STATE_TOPIC, schemas.REFERENCE_TOPIC, schemas.ESTIMATE_TOPIC
    if position_shape and ch.has(ref, "x_d_m") and ch.has(st, "x_m"):
        t, x_d, x = ch.col(ref, "t_s"), ch.col(ref, "x_d_m"), ch.col(st, "x_m")
        n = min(len(t), len(x))
        t, x_d, x = t[:n], x_d[:n], x[:n]
        kind = _reference_kind(x_d) if n >= MIN_SAMPLES else "too short"
        if kind == "too short":
            notes.append(f"position: {n} sample(s) logged, too few for a step or tracking report")
        elif kind == "steps":
            steps = metrics.step_metrics(t, x_d, x)
            out["steps"] = [s.to_json() for s in steps]
            if not steps:
                notes.append("steps: no complete step in the log")
            for plateau in ("upper", "lower"):
                errs = [abs(s.steady_state_error_m) for s in steps if s.plateau == plateau]
                if errs:
                    out[f"max_steady_state_error_{plateau}_m"] = max(errs)
        elif kind == "periodic":
            period = _period_s(t, x_d)
            if math.isfinite(period) and t[-1] - t[0] > period:
                out["tracking"] = metrics.tracking_error(t, x_d, x, after_s=t[0] + period).to_json()
                out["tracking"]["period_s"] = period
            else:
                notes.append("tracking: the log holds less than one period of the reference after the first")
    if (ch.has(ref, "f_d_n") and ch.has(st, "f_a_n") and not ch.has(ref, "x_d_m")
            and np.ptp(ch.col(ref, "f_d_n")) > 0):  # (a constant F_d is a set-point: the contact report's)
        t, f_d, f_a = ch.col(ref, "t_s"), ch.col(ref, "f_d_n"), ch.col(st, "f_a_n")
        n = min(len(t), len(f_a))
        period = _period_s(t[:n], f_d[:n]) if n >= MIN_SAMPLES else math.nan
        after = t[0] + min(period, 0.2) if math.isfinite(period) else math.nan
        if math.isfinite(period) and period > 0 and t[n - 1] - after >= period:
            fr = metrics.frequency_response(t[:n], f_d[:n], f_a[:n], 1.0 / period, after_s=after)
            out["force_tracking"] = fr.to_json()
            out["force_tracking"]["amplitude_error_pct"] = abs(fr.amplitude_ratio - 1.0) * 100.0
        else:
            notes.append(f"force tracking: {n} sample(s) hold less than one whole period of the reference "
                         "(or the reference is not periodic)")
    if all(ch.has(est, e) for e in ESTIMATES):
        # every channel of a run shares the control grid: a reader that skipped the estimates'
        # t_s (an hour-long run's report) gives the reference's
        t = ch.col(est, "t_s") if ch.has(est, "t_s") else ch.col(ref, "t_s")
        n = min(len(t), len(ch.col(est, ESTIMATES[0])))  # (a damaged log may hold more of one channel)
        t = t[:n]
        if len(t) < MIN_SAMPLES:
            notes.append(f"estimates: {len(t)} sample(s) logged, too few for a convergence report")
        else:
            period = _period_s(ch.col(ref, "t_s"), ch.col(ref, "x_d_m")) if ch.has(ref, "x_d_m") else None
            out["estimates"] = {e: metrics.estimate_convergence(t, ch.col(est, e)[:n], e, period_s=period).to_json()
                                for e in ESTIMATES}
            for e, truth in (plant_truth or {}).items():
                if e in out["estimates"]:
                    out["estimates"][e]["plant_value"] = truth
                    out["estimates"][e]["error_against_plant"] = out["estimates"][e]["final_value"] - truth
        for tc in (payload_changes_s or []) if len(t) >= MIN_SAMPLES else []:
            window = min(1.0, max(tc - t[0], 0.0))
            if window <= 0 or tc >= t[-1]:
                continue
            shifts = {}
            for e in ESTIMATES:
                before, after = metrics.value_before_after(t, ch.col(est, e)[:n], tc, window)
                shifts[e] = {"before": before, "after": after, "shift": after - before}
            out.setdefault("payload_changes", []).append({"t_s": tc, "estimates": shifts})
    if notes:
        out["notes"] = notes
    return out


def from_result(result) -> dict:
    """A report straight from a simulation result."""
    ch = Channels({topic: (result.channels[topic], rows) for topic, rows in result.data.items()})
    return chapter2_report(ch, [ev.t_s for ev in result.setup.scenario.events], plant_friction(result.setup.rig))


def plant_friction(rig) -> dict[str, float]:
    """What each adaptive estimate estimates, as the simulated plant has it (Eq. 2, ch. II)."""
    fr = rig.plant_friction
    return friction_truth(fr.model, fr.viscous_n_s_m, fr.coulomb_pos_n, fr.coulomb_neg_n, fr.coulomb_n)


def friction_truth(model: str, viscous: float, coulomb_pos: float, coulomb_neg: float,
                   coulomb: float) -> dict[str, float]:
    """Estimate name -> the plant's value for it, from a friction recipe's values (SI): Eq. (2)'s
    Coulomb estimates estimate the Coulomb levels; a Stribeck excess has no estimate of its own."""
    if model == "none":
        return {"f_v_hat_n_s_m": 0.0, "f_cpos_hat_n": 0.0, "f_cneg_hat_n": 0.0}
    pos, neg = (coulomb, coulomb) if model == "stribeck" else (coulomb_pos, coulomb_neg)
    return {"f_v_hat_n_s_m": viscous, "f_cpos_hat_n": pos, "f_cneg_hat_n": neg}

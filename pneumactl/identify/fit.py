"""Grey-box output-error identification of a rig's [simulated_plant] from its logs.

The parameters are recipe values of [simulated_plant], in the units the overlay writes. For a
trial value the rig is loaded with them (the same validation as any recipe), every log's
recorded commands are replayed through the plant on short segments from the measured state
(`identify.replay`, multiple shooting), and the simulated position and pressures are compared
with the measured ones, each channel weighted by its sensor's noise (so the weighted residual
of a right model is white, unit variance). scipy's `least_squares` (trust-region reflective,
bounded) minimises it. At the optimum the covariance is Newey-West's sandwich (J^T J)^-1 Omega (J^T J)^-1, Omega the
autocovariance of the score J_t r_t over one segment's lags (a model error is not white noise;
`sandwich_covariance`); the 95 % interval is +-1.96 sigma.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import UsageError
from .replay import MEASURES, sensor_noise_si, slope_noise_si

# group -> ([simulated_plant] key as written, typical magnitude for scaling, lower, upper)
GROUPS: dict[str, tuple[tuple[str, float, float, float], ...]] = {
    "friction": (("viscous_n_s_m", 10.0, 0.0, 1e4), ("coulomb_pos_n", 3.0, 0.0, 1e4), ("coulomb_neg_n", 3.0, 0.0, 1e4)),
    # Eq. (1)'s excess over the Coulomb level and its velocity: only slow motion both ways shows them
    "stribeck": (("stribeck_n", 1.0, 0.0, 1e4), ("stribeck_velocity_mm_s", 5.0, 0.1, 1e3)),
    # (the null offset is a proportional valve's; a rig of solenoids fits the flow alone)
    "valve": (("valve_flow_scale", 1.0, 0.05, 20.0), ("valve_null_offset_mv", 20.0, -2000.0, 2000.0)),
    "spool": (("spool_time_constant_ms", 2.0, 0.0, 1000.0),),
    "volume": (("dead_volume_a_cm3", 2.0, 0.0, 1e6), ("dead_volume_b_cm3", 2.0, 0.0, 1e6)),
    "air": (("polytropic_index", 1.2, 1.0, 1.4),),
    "leak": (("leak_a_l_s_bar", 1e-3, 0.0, 100.0), ("leak_b_l_s_bar", 1e-3, 0.0, 100.0),
             ("leak_across_piston_l_s_bar", 1e-3, 0.0, 100.0)),
    "mass": (("payload_mass_kg", 0.5, 0.0, 1e5),),
    # each sensor's calibration offset (only the sensors the logs compare); a position offset is
    # the dead volumes' twin unless the rod reaches a stop, so the pressures' are the usual ones
    "sensor": (("sensor_offset_x_mm", 0.1, -100.0, 100.0), ("sensor_offset_y_mm", 0.1, -100.0, 100.0),
               ("sensor_offset_p_a_kpa", 1.0, -100.0, 100.0), ("sensor_offset_p_b_kpa", 1.0, -100.0, 100.0)),
}
POSITION_OFFSETS = ("sensor_offset_x_mm", "sensor_offset_y_mm")
# values about zero (a negative lower bound) -> their typical size: "determined" against it, not their value
SIGNED = {e[0]: e[1] for group in GROUPS.values() for e in group if e[2] < 0.0}
MOTION_GROUPS = ("friction", "stribeck", "mass")  # what only a moving rod shows
MIN_TRAVEL_M = 1e-3
# the hopper's seals have one Coulomb level (plant.hopper): coulomb_neg follows coulomb_pos
HOPPER_FRICTION = (("viscous_n_s_m", 2.0, 0.0, 1e4), ("coulomb_pos_n", 0.5, 0.0, 1e4))
TIES = {"hopper": {"coulomb_neg_n": "coulomb_pos_n"}}
DIFF_STEP = 1e-2  # finite-difference step, relative to each scaled value: wide enough to step over stick-slip
# the first passes' segments [s], the plant's values alone: short segments keep the cost nearly
# quadratic far from the optimum (on 0.5 s segments from the recipe the fit stalled in a local minimum)
CONTINUATION_SEGMENTS_S = (0.1,)
# tolerances of the last pass, its inner LSMR solve included: with scipy's defaults the trust
# region stopped at 2-5 x the noise floor's cost (festo-slt20-3way, bimba-hopper-proportional)
TIGHT = {"ftol": 1e-9, "xtol": 1e-9, "gtol": 1e-9}
OFFSETS_FIRST = True  # fit the restart offsets alone (plant held) before the joint pass
TIGHT_LSMR = {"atol": 1e-12, "btol": 1e-12}
# the finite differences are simulated on this many worker processes (scipy's `workers`), for
# logs this long or longer: below it a worker's start costs more than it saves
PARALLEL_WORKERS = 2
PARALLEL_MIN_SAMPLES = 8000
# multiple-shooting segment [s]: short against a slide's drift and a stick-slip's chaos (each restart's
# state is fitted, so its noise costs nothing); on 0.5 s segments a festo-slt16 step log stayed at
# 180 x the noise floor's cost, and the truth fell inside its interval for 51 % of values, not 73 %
SEGMENT_S = 0.1
WELL_DETERMINED = 0.5  # a 95 % half-width above half the value: the logs did not determine it
NOISE_FLOOR_FACTOR = 2.0  # a fitted cost above twice the noise's: the model does not reproduce the logs
UNSEPARATED = 1e-6  # a value's Jacobian column this small once the restart offsets are partialled out
CORRELATED = 0.9  # |correlation| above which a pair is reported as badly separated
# The screen for segments whose replay is not smooth in the plant's values (`_rough_segments`): each
# value is moved along its valley (`valley_directions`) by these multiples of its sigma, and a segment whose
# cost strays from a parabola through the steps by more than ROUGH_COST (rms) is left out, the optimum
# moved by one Gauss-Newton step (`_gauss_newton_step`); at most ROUGH_ROUNDS rounds. Measured on
# the proportional hopper's hop-case-2 log (seed 1): its first segment, the valve opening at 10 V with the
# foot pressed into the ground, jumped by 220 (the 95 % interval is a rise of 1.92) between two values
# 0.005 sigma apart; every other segment strayed by under 1.
ROUGH_STEPS_SIGMA = (-2.0, -1.0, 1.0, 2.0)
ROUGH_COST = 0.5
ROUGH_ROUNDS = 2


def start_values(rig) -> dict[str, float]:
    """Each parameter's value in the rig as loaded (the fit starts there), in overlay units."""
    sp, fr, c = rig.simulated_plant, rig.plant_friction, rig.plant_cylinder
    taus = [getattr(vb.valve, "spool_time_constant_s", 0.0) for vb in rig.valves if not vb.is_solenoid]
    tau = sp.spool_time_constant_s if sp.spool_time_constant_s is not None else max(taus, default=0.0)
    return {
        "viscous_n_s_m": fr.viscous_n_s_m, "coulomb_pos_n": fr.coulomb_pos_n, "coulomb_neg_n": fr.coulomb_neg_n,
        # (a plant without a Stribeck excess starts at none, its velocity at a seal's typical 5 mm/s)
        "stribeck_n": fr.stribeck_n, "stribeck_velocity_mm_s": (fr.stribeck_velocity_m_s * 1e3 if fr.stribeck_n > 0
                                                                and math.isfinite(fr.stribeck_velocity_m_s) else 5.0),
        "valve_flow_scale": sp.valve_flow_scale, "spool_time_constant_ms": tau * 1e3,
        "dead_volume_a_cm3": c.dead_volume_a_m3 * 1e6, "dead_volume_b_cm3": c.dead_volume_b_m3 * 1e6,
        "polytropic_index": sp.polytropic_index or rig.air.polytropic_index,
        "leak_a_l_s_bar": sp.leak_a_m3_s_pa * 1e8, "leak_b_l_s_bar": sp.leak_b_m3_s_pa * 1e8,
        "leak_across_piston_l_s_bar": sp.leak_across_piston_m3_s_pa * 1e8,
        "payload_mass_kg": rig.plant_mass_kg - rig.load.moving_mass_kg,
        "valve_null_offset_mv": sp.valve_null_offset_v * 1e3,
        "sensor_offset_x_mm": sp.sensor_offset("x") * 1e3, "sensor_offset_y_mm": sp.sensor_offset("y") * 1e3,
        "sensor_offset_p_a_kpa": sp.sensor_offset("p_a") * 1e-3, "sensor_offset_p_b_kpa": sp.sensor_offset("p_b") * 1e-3,
    }


def parameter_spec(rig, groups, recordings) -> list[tuple[str, float, float, float]]:
    """The fitted parameters of the groups on this rig and these logs: the hopper's one Coulomb
    level, a null offset only with a proportional valve, a sensor offset only for a channel the
    logs measure and the rig has a sensor for."""
    compared = {MEASURES[f] for rec in recordings for f in rec.measured if f in MEASURES and np.ptp(rec.measured[f]) > 0}
    sensed = {s.measures for s in rig.sensors.values()}
    out = []
    for g in groups:
        for entry in (HOPPER_FRICTION if g == "friction" and rig.plant == "hopper" else GROUPS[g]):
            name = entry[0]
            if name == "valve_null_offset_mv" and all(vb.is_solenoid for vb in rig.valves):
                continue
            if name.startswith("sensor_offset_"):
                measures = name[len("sensor_offset_"):].rsplit("_", 1)[0]
                if measures not in compared or measures not in sensed:
                    continue
            out.append(entry)
    return out


def fixed_overrides(rig, groups) -> list[str]:
    """What a fitted friction needs beside its values: the plant's friction model (with
    `stribeck`: Eq. (1)'s excess on Eq. (2)'s levels) and what is held of it, when the
    recipe's plant friction is [friction] itself."""
    if "friction" not in groups and "stribeck" not in groups:
        return []
    fr = rig.plant_friction
    if fr.model not in ("asymmetric", "stribeck-asymmetric"):
        raise UsageError(f"identify fits the asymmetric Coulomb levels of Eq. (2); rig {rig.name}'s plant friction "
                         f"is {fr.model!r}")
    model = "stribeck-asymmetric" if "stribeck" in groups else fr.model
    out = [f'simulated_plant.friction_model="{model}"']
    if "friction" not in groups:  # the levels held
        out += [f"simulated_plant.{k}={start_values(rig)[k]!r}" for k in ("viscous_n_s_m", "coulomb_pos_n", "coulomb_neg_n")]
    if model == "stribeck-asymmetric" and "stribeck" not in groups:  # the excess held
        out += [f"simulated_plant.stribeck_n={fr.stribeck_n!r}",
                f"simulated_plant.stribeck_velocity_mm_s={fr.stribeck_velocity_m_s * 1e3!r}"]
    return out


def check_groups(rig, groups) -> list[str]:
    unknown = [g for g in groups if g not in GROUPS]
    if unknown:
        raise UsageError(f"--fit {unknown[0]!r}: no such group (groups: {', '.join(GROUPS)})")
    if "stribeck" in groups and rig.plant == "hopper":
        raise UsageError(f"--fit stribeck: rig {rig.name}'s seals have no Stribeck term (the hopper plant: viscous "
                         "and one Coulomb level)")
    if "spool" in groups and all(vb.is_solenoid for vb in rig.valves):
        raise UsageError(f"--fit spool: rig {rig.name} has no proportional valve (a solenoid has no spool lag)")
    return list(dict.fromkeys(groups))


def sandwich_covariance(jac: np.ndarray, r: np.ndarray, blocks: list, bandwidth: int) -> np.ndarray:
    """Newey-West (HAC) covariance of a least-squares estimate, (J^T J)^-1 Omega (J^T J)^-1, with
    Omega the Bartlett-weighted sum of the autocovariances of the score up to ``bandwidth`` lags,
    within each block of residuals: a log, given as n samples or (n samples, c channels), its
    channels one after another. The score of a sample, g_t = sum over its channels of J_t r_t,
    takes the channels together: one wrong restart state moves position and both pressures at
    once. A model error is not white noise: each correlated residual is not new evidence, and
    s^2 (J^T J)^-1 would make the intervals far too narrow."""
    p = jac.shape[1]
    omega = np.zeros((p, p))
    start = 0
    for block in blocks:
        n, c = (block, 1) if np.isscalar(block) else block
        g = (jac[start:start + n * c] * r[start:start + n * c, None]).reshape(c, n, p).sum(axis=0)
        start += n * c
        m = 1 << int(np.ceil(np.log2(2 * n)))
        f = np.fft.rfft(g, m, axis=0)
        lags = min(bandwidth, n - 1)
        w = 1.0 - np.arange(lags + 1) / (lags + 1.0)  # Bartlett
        for i in range(p):
            cross = np.fft.irfft(f[:, i:i + 1] * np.conj(f), m, axis=0)  # c_ij(l) = sum_t g_i(t + l) g_j(t)
            pos, neg = cross[:lags + 1], cross[::-1][:lags]  # lags 0..L and -1..-L
            omega[i] += w @ pos + w[1:] @ neg
    omega = 0.5 * (omega + omega.T)
    bread = np.linalg.pinv(jac.T @ jac)
    return bread @ omega @ bread


@dataclass
class Identified:
    names: list[str]
    start: np.ndarray
    value: np.ndarray
    half_width_95: np.ndarray  # +- around value
    correlation: np.ndarray
    fit_before: list[dict]  # per log: channel -> fit metrics
    fit_after: list[dict]
    cost_before: float
    cost_after: float
    evaluations: int
    warnings: list[str] = field(default_factory=list)
    fixed: list[str] = field(default_factory=list)
    noise_floor_cost: float = float("nan")  # what a right model's residuals would cost
    segments: int = 0  # the last pass's multiple-shooting segments ...
    segments_left_out: int = 0  # ... and those left out, restarting in a creep (`replay.creeping`)
    segments_rough: int = 0  # ... and those left out as not smooth in the values (`_rough_segments`)
    sd_jacobian: np.ndarray | None = None  # each value's sigma from the Jacobian (the overlay's units)
    sd_bootstrap: np.ndarray | None = None  # ... and over the bootstrap's refits (`identify.bootstrap`)
    bootstrap_replicates: int = 0
    bootstrap_mode: str = "both"  # the refits' replicates (BOOTSTRAP_MODES)
    sd_bootstrap_by_mode: dict = field(default_factory=dict)  # with "both": each kind's spread alone

    def determined(self, i: int) -> bool:
        size = abs(self.value[i])
        size = max(size, SIGNED.get(self.names[i], 0.0))  # an offset about zero: against its typical size
        return bool(np.isfinite(self.half_width_95[i]) and self.half_width_95[i] <= WELL_DETERMINED * max(size, 1e-12))

    def to_json(self) -> dict:
        def sd(a, i):
            return None if a is None or not np.isfinite(a[i]) else float(a[i])

        return {
            "parameters": [{"key": f"simulated_plant.{n}", "start": float(s), "value": float(v),
                            "interval_95": [float(v - h), float(v + h)], "determined": self.determined(i),
                            "sd_jacobian": sd(self.sd_jacobian, i), "sd_bootstrap": sd(self.sd_bootstrap, i)}
                           for i, (n, s, v, h) in enumerate(zip(self.names, self.start, self.value, self.half_width_95))],
            "bootstrap_replicates": self.bootstrap_replicates, "bootstrap_mode": self.bootstrap_mode,
            "correlated_pairs": self.correlated_pairs(),
            "fit_before": self.fit_before, "fit_after": self.fit_after,
            "cost_before": self.cost_before, "cost_after": self.cost_after, "noise_floor_cost": self.noise_floor_cost,
            "evaluations": self.evaluations, "segments": self.segments,
            "segments_left_out_creeping": self.segments_left_out,
            "segments_left_out_rough": self.segments_rough,
            "warnings": self.warnings,
        }

    def correlated_pairs(self) -> list[dict]:
        out = []
        for i in range(len(self.names)):
            for j in range(i + 1, len(self.names)):
                r = self.correlation[i, j]
                if np.isfinite(r) and abs(r) > CORRELATED:
                    out.append({"pair": [self.names[i], self.names[j]], "correlation": float(r)})
        return out



def _restart_scale(rig, rec, field: str) -> float:
    """A restart state's typical error, for scaling its fitted offset: the sensor's noise, or for
    a velocity the noise of the +-8-sample slope through it."""
    if field.startswith("d/dt "):
        return slope_noise_si(rig, rec, MEASURES[field[5:]])
    return sensor_noise_si(rig, MEASURES[field])


@dataclass
class _Layout:
    """Where each log's residuals and restart offsets sit in the fit's vectors."""

    rows: list[tuple[int, int, int]]  # per log: first row, samples, channels
    restarts: list[np.ndarray]  # per log: restart samples
    columns: list[tuple[int, int]]  # per log: first offset column, states per restart
    scales: list[np.ndarray]  # per log: each restart state's scale (SI per unit of theta)

    def offsets(self, theta_states: np.ndarray, k: int) -> np.ndarray:
        first, q = self.columns[k]
        return theta_states[first:first + len(self.restarts[k]) * q].reshape(-1, q) * self.scales[k]

    def segment_rows(self, k: int, j: int) -> np.ndarray:
        first, n, c = self.rows[k]
        starts = self.restarts[k]
        a, b = starts[j], (starts[j + 1] if j + 1 < len(starts) else n)
        return (first + np.arange(c)[:, None] * n + np.arange(a, b)[None, :]).ravel()

    def sparsity(self, p: int, n_rows: int):
        """The Jacobian's structure: the plant's values move every row, a restart offset only
        its segment's rows (scipy then differences all segments' offsets in one simulation)."""
        from scipy.sparse import lil_matrix

        n_states = sum(len(s) * q for s, (_, q) in zip(self.restarts, self.columns))
        sp = lil_matrix((n_rows, p + n_states), dtype=np.int8)
        sp[:, :p] = 1
        for k, (first, q) in enumerate(self.columns):
            for j in range(len(self.restarts[k])):
                rows = self.segment_rows(k, j)
                for i in range(q):
                    sp[rows, p + first + j * q + i] = 1
        return sp.tocsr()

    def profile_out(self, jac, p: int) -> np.ndarray:
        """The plant columns of the Jacobian with the restart offsets partialled out, segment by
        segment (Frisch-Waugh-Lovell): the sandwich on them is the plant values' covariance with
        the offsets estimated too."""
        jp = np.asarray(jac[:, :p].todense() if hasattr(jac, "todense") else jac[:, :p], dtype=float)
        js_all = jac[:, p:]
        for k, (first, q) in enumerate(self.columns):
            for j in range(len(self.restarts[k])):
                rows = self.segment_rows(k, j)
                cols = first + j * q + np.arange(q)
                js = js_all[rows][:, cols]
                js = np.asarray(js.todense() if hasattr(js, "todense") else js, dtype=float)
                coef = np.linalg.lstsq(js, jp[rows], rcond=None)[0]
                jp[rows] -= js @ coef
        return jp


@dataclass
class _Problem:
    """What one residual evaluation needs. It lives in this module, in the fitting process and
    in each worker process (`_use`), so scipy's workers pickle only a small `_Residuals`."""

    rig_name: str
    base: list[str]  # the rig's overrides before the fitted values (an earlier overlay)
    fixed: list[str]  # held or tied overrides the fit needs (the friction model)
    names: list[str]
    scale: np.ndarray
    ties: dict[str, str]
    recordings: list
    weights: dict[str, float]
    n_rows: int

    def rig_at(self, theta_p):
        from ..rig.recipe import load_rig

        values = dict(zip(self.names, theta_p * self.scale))
        values.update({a: values[b] for a, b in self.ties.items()})
        return load_rig(self.rig_name, [*self.base, *self.fixed,
                                        *(f"simulated_plant.{n}={float(v)!r}" for n, v in values.items())])

    def residuals(self, theta, segment_s, layout, kept=None) -> np.ndarray:
        from ..errors import PneumactlError
        from .replay import simulate

        p = len(self.names)
        try:
            rig = self.rig_at(theta[:p])
        except PneumactlError:  # a trial value the recipe refuses: far from the data
            return np.full(self.n_rows, 1e6)
        parts = []
        for k, rec in enumerate(self.recordings):
            offsets = layout.offsets(theta[p:], k) if layout is not None else None
            for f, y in simulate(rec, rig, segment_s, restart_offsets=offsets).items():
                r = (y - rec.measured[f]) * self.weights[f]
                if kept is not None:  # segments that start in a creep are left out (`replay.creeping`)
                    r = r * kept[k]
                parts.append(np.where(np.isfinite(r), r, 1e6))
        return np.concatenate(parts)


_PROBLEM: _Problem | None = None
_COUNTED = None  # the fitting process's evaluation counter (None in a worker)


def _use(problem: _Problem, counter=None) -> None:
    global _PROBLEM, _COUNTED
    _PROBLEM, _COUNTED = problem, counter


@dataclass
class _Residuals:
    """scipy's ``fun`` for one pass: the residuals of `_PROBLEM` on these segments."""

    segment_s: float | None
    layout: object = None
    kept: list | None = None  # per log: 1 for a sample the fit uses, 0 for one left out
    plant: np.ndarray | None = None  # the plant's values held: theta is the restart offsets alone

    def __call__(self, theta) -> np.ndarray:
        if _COUNTED is not None:
            _COUNTED()
        if self.plant is not None:
            theta = np.concatenate([self.plant, theta])
        return _PROBLEM.residuals(theta, self.segment_s, self.layout, self.kept)


def _pool(problem: _Problem, workers: int, n_samples: int):
    """Worker processes for the finite-difference simulations (scipy's ``workers``), or None
    (one worker, or logs too short to pay for a worker's start)."""
    import os

    workers = min(workers, len(os.sched_getaffinity(0)))  # (the cores this process may use, as study/ counts them)
    if workers < 2 or n_samples < PARALLEL_MIN_SAMPLES:
        return None
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("forkserver"),
                               initializer=_use, initargs=(problem,))


def _covariance(result, layout: _Layout, kept, p: int, recordings, channels: int, segment_s):
    """The plant values' covariance at the optimum (the sandwich on the Jacobian with the restart
    offsets partialled out), their sigmas (scaled units) and the residuals' degrees of freedom."""
    r = result.fun
    jac_p = layout.profile_out(result.jac, p)
    left_out = int(sum(channels * np.sum(k == 0.0) for k in kept))  # residual rows
    unused = sum(int(np.sum(k[s] == 0.0)) * q for k, s, (_, q) in zip(kept, layout.restarts, layout.columns))
    dof = max(len(r) - left_out - (len(result.x) - unused), 1)  # (a left-out segment's offsets fit nothing)
    blocks = [(len(rec.t_s), channels) for rec in recordings]
    bandwidth = int(round(segment_s * recordings[0].control_rate_hz)) if segment_s else 1000
    try:  # residuals are correlated within a segment (the restart breaks them): the bandwidth is one segment
        cov = sandwich_covariance(jac_p, r, blocks, bandwidth) * (len(r) - left_out) / dof
    except np.linalg.LinAlgError:
        cov = np.full((p, p), np.nan)
    sigma = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    # a value whose effect the restart offsets alone reproduce (a position offset on a held rod)
    # has nothing left to be determined by: an unbounded interval, not pinv's zero
    raw = np.linalg.norm(np.asarray(result.jac[:, :p].todense() if hasattr(result.jac, "todense") else result.jac[:, :p]),
                         axis=0)
    sigma[np.linalg.norm(jac_p, axis=0) <= UNSEPARATED * raw] = np.inf
    return cov, sigma, dof


def _normal_matrix(jac):
    """J^T J of the fit's sparse Jacobian (values and restart offsets), with a ridge of 1e-12 of
    its largest diagonal so that a left-out segment's offsets (columns of zeros) do not make it
    singular: the valleys and the Gauss-Newton step are direct sparse solves on it (LSQR on J took
    45 s on the benchmark's 20 s log)."""
    from scipy.sparse import csr_matrix, identity

    jac = csr_matrix(jac)
    normal = (jac.T @ jac).tocsr()
    return (normal + 1e-12 * normal.diagonal().max() * identity(normal.shape[0], format="csr")).tocsr()


def valley_directions(jac, p: int, sigma: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """For each plant value with an interval, the direction in the fit's whole vector (values and
    restart offsets) along which the cost rises least when that value moves by one: the others and
    every offset follow it to their best (least squares on the Jacobian, d_i = 1). Its cost rises
    by t^2 / 2 at t sigma along it, if the intervals are right."""
    from scipy.sparse import csc_matrix
    from scipy.sparse.linalg import spsolve

    normal = _normal_matrix(jac)
    out = []
    for i in range(p):
        if not (np.isfinite(sigma[i]) and sigma[i] > 0.0):
            continue
        rest = np.r_[0:i, i + 1:normal.shape[0]]
        d = np.zeros(normal.shape[0])
        d[i] = 1.0
        d[rest] = spsolve(csc_matrix(normal[rest][:, rest]), -normal[rest][:, [i]].toarray().ravel())
        out.append((i, d))
    return out


def _rough_segments(x: np.ndarray, sigma: np.ndarray, directions, layout: _Layout, kept, evaluate) -> list[np.ndarray]:
    """Per log, a sample mask (1: keep) that leaves out the segments whose cost is not smooth
    within the intervals: along each direction (`valley_directions`: value i and what follows it),
    steps of ROUGH_STEPS_SIGMA times sigma_i, a parabola fitted through each segment's cost at the
    steps and at the optimum. A segment that strays from it (a stick-slip decided by a restart
    state, a foot chattering on the ground: the replay there jumps, not bends) makes the optimum a
    matter of which side of a jump it lands on; the intervals assume a cost that bends. A step the
    recipe refuses (every residual at its 1e6) leaves its direction out."""
    segment_of = np.full(sum(n * c for _, n, c in layout.rows), -1)
    owner = []  # segment index -> (log, restart)
    for k in range(len(layout.rows)):
        for j in range(len(layout.restarts[k])):
            segment_of[layout.segment_rows(k, j)] = len(owner)
            owner.append((k, j))
    used = segment_of >= 0
    steps = np.array(ROUGH_STEPS_SIGMA)
    design = np.vstack([np.r_[0.0, steps] ** 2, np.r_[0.0, steps], np.ones(len(steps) + 1)]).T
    points = [x + g * sigma[i] * d for i, d in directions for g in steps]
    masks = [np.ones_like(k) for k in kept]
    if not points:
        return masks
    evaluated = evaluate([x, *points])
    refused = [bool(np.all(np.abs(r) >= 1e6)) for r in evaluated[1:]]
    costs = [np.bincount(segment_of[used], weights=0.5 * r[used] ** 2, minlength=len(owner)) for r in evaluated]
    at_optimum = costs[0]
    rough = np.zeros(len(owner))
    for n in range(len(directions)):
        if any(refused[n * len(steps):(n + 1) * len(steps)]):
            continue
        c = np.vstack([at_optimum, *costs[1 + n * len(steps):1 + (n + 1) * len(steps)]])  # (1 + steps) x segments
        coef = np.linalg.lstsq(design, c, rcond=None)[0]
        rough = np.maximum(rough, np.sqrt(np.mean((c - design @ coef) ** 2, axis=0)))
    for s_index in np.nonzero(rough > ROUGH_COST)[0]:
        k, j = owner[s_index]
        starts = layout.restarts[k]
        a, b = starts[j], (starts[j + 1] if j + 1 < len(starts) else len(masks[k]))
        masks[k][a:b] = 0.0
    return masks


def _gauss_newton_step(result, kept, layout: _Layout, lower, upper, evaluate):
    """The optimum with some segments left out, from the last pass's: one Gauss-Newton step on its
    Jacobian, those segments' rows zeroed (the screen has just found the cost there a parabola).
    A full last pass from there cost 650 more simulations on the benchmark's 20 s log (44 -> 154 s).
    None, the result untouched, where the segments kept determine no step (every one left out: the
    normal matrix is zero, and its ridge with it; a NaN step crashed a hopper fit)."""
    import warnings

    from scipy.sparse import csc_matrix, csr_matrix, diags
    from scipy.sparse.linalg import MatrixRankWarning, spsolve

    rows = np.concatenate([np.tile(k, c) for k, (_, _, c) in zip(kept, layout.rows)])  # (channels one after another)
    jac = (diags(rows) @ csr_matrix(result.jac)).tocsr()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MatrixRankWarning)
        step = spsolve(csc_matrix(_normal_matrix(jac)), -(jac.T @ (result.fun * rows)))
    if not np.all(np.isfinite(step)):
        return None
    result.x = np.clip(result.x + step, lower, upper)
    result.fun = evaluate([result.x])[0]
    result.jac = jac
    return result


def identify(rig_name, recordings, groups, *, base_overrides=(), segment_s: float = SEGMENT_S,
             progress=None, max_evaluations: int = 200, workers: int | None = None, bootstrap: int = 0,
             bootstrap_seed: int = 0, bootstrap_mode: str = "both") -> Identified:
    """Fit the groups' parameters of rig ``rig_name`` (a name or path, with ``base_overrides``,
    e.g. an earlier overlay) to the recordings (`replay.load_recording`). ``bootstrap`` > 0:
    refits whose spread widens each interval where it is wider. With ``bootstrap_mode="replay"``
    that many refits to the fitted model's own replays, read through the sensors
    (`identify.bootstrap`); with ``"closed"`` to the logs' runs made again on the fitted model, their
    controllers closing the loop through fresh sensor noise (`identify.bootstrap.closed_loop_replicate`);
    ``"both"`` (the default): N refits of each kind, each value's larger spread.

    Passes: the plant's values alone on the CONTINUATION_SEGMENTS_S segments, shortest first
    (short segments keep the cost nearly quadratic far from the optimum, where longer ones have
    local minima), then on
    ``segment_s`` segments with each segment's restart state fitted too: a
    restart from the measured state carries that sample's sensor noise through its segment, an
    error in the inputs that biases the plant's values by more than their intervals."""
    from scipy.optimize import least_squares

    from ..rig.recipe import load_rig
    from .replay import compare, creeping, restart_fields, restart_samples, simulate

    rig0 = load_rig(rig_name, list(base_overrides))
    groups = check_groups(rig0, groups)
    moving = [g for g in groups if g in MOTION_GROUPS]
    if moving and all(np.ptp(rec.measured.get("x_m", np.zeros(1))) < MIN_TRAVEL_M for rec in recordings):
        raise UsageError(f"--fit {moving[0]}: the logs hold no motion (the rod moved less than "
                         f"{MIN_TRAVEL_M * 1e3:g} mm); it cannot be identified from them")
    spec = parameter_spec(rig0, groups, recordings)
    notes = []
    if "volume" in groups:  # x + dx in a chamber's volume is a dead volume's change: the two are one
        for n in [e[0] for e in spec if e[0] in POSITION_OFFSETS]:
            notes.append(f"simulated_plant.{n} left out: with the dead volumes fitted it is not separable from them "
                         "(a position offset moves volume from one chamber to the other); fit it without volume")
        spec = [e for e in spec if e[0] not in POSITION_OFFSETS]
    if not spec:
        raise UsageError(f"--fit {','.join(groups)}: nothing of these groups is on rig {rig0.name} or in these logs")
    ties = {a: b for a, b in TIES.get(rig0.plant, {}).items() if b in [e[0] for e in spec]}
    names = [e[0] for e in spec]
    p = len(names)
    start_all = start_values(rig0)
    start = np.array([start_all[n] for n in names])
    scale = np.array([max(abs(start_all[n]), e[1]) for n, e in zip(names, spec)])
    lower, upper = np.array([e[2] for e in spec]) / scale, np.array([e[3] for e in spec]) / scale
    fixed = fixed_overrides(rig0, groups)
    weights = {f: 1.0 / sensor_noise_si(rig0, measures) for f, measures in MEASURES.items()}
    before = [compare(rec, simulate(rec, rig0, None)) for rec in recordings]
    channels = len(before[0])
    n_samples = sum(len(rec.t_s) for rec in recordings)
    problem = _Problem(rig_name, list(base_overrides), fixed, names, scale, ties, list(recordings), weights,
                       channels * n_samples)
    count = {"n": 0}

    def counted() -> None:
        count["n"] += 1
        if progress is not None:
            progress(count["n"], max_evaluations)

    def layout_for(seg):
        rows, restarts, columns, scales = [], [], [], []
        first_row = first_col = 0
        for rec in recordings:
            fields = restart_fields(rec, rig0)
            rows.append((first_row, len(rec.t_s), channels))
            restarts.append(restart_samples(rec, seg))
            columns.append((first_col, len(fields)))
            scales.append(np.array([_restart_scale(rig0, rec, f) for f in fields]))
            first_row += len(rec.t_s) * channels
            first_col += len(restarts[-1]) * len(fields)
        return _Layout(rows, restarts, columns, scales), first_col

    def kept_for(seg):
        out = []
        for rec in recordings:
            starts = restart_samples(rec, seg)
            creep = creeping(rec, rig0)
            keep = np.ones(len(rec.t_s))
            for a, b in zip(starts, [*starts[1:], len(rec.t_s)]):
                if creep[a]:
                    keep[a:b] = 0.0
            out.append(keep)
        return out

    _use(problem, counted)
    theta0 = np.clip(start / scale, lower, upper)
    r0 = _Residuals(segment_s)(theta0)
    pool = _pool(problem, PARALLEL_WORKERS if workers is None else workers, n_samples)
    parallel = {}
    if pool is not None:
        def counted_map(fun, points):  # the workers' simulations, counted here (a worker has no counter)
            points = list(points)
            for _ in points:
                counted()
            return pool.map(fun, points)

        parallel = {"workers": counted_map}
    try:
        theta_p = theta0
        for seg in CONTINUATION_SEGMENTS_S:
            theta_p = least_squares(_Residuals(seg, None, kept_for(seg)), theta_p, bounds=(lower, upper), x_scale=1.0,
                                    diff_step=DIFF_STEP, max_nfev=max_evaluations, method="trf", **parallel).x
        layout, n_states = layout_for(segment_s)
        kept = kept_for(segment_s)
        offsets0 = np.zeros(n_states)  # (with restart offsets a restart is the measured state plus them)
        if OFFSETS_FIRST:  # each segment's own few values, nearly linear: cheap, and the joint pass starts near
            offsets0 = least_squares(_Residuals(segment_s, layout, kept, plant=theta_p), offsets0, x_scale=1.0,
                                     diff_step=DIFF_STEP, max_nfev=max_evaluations, method="trf",
                                     jac_sparsity=layout.sparsity(0, problem.n_rows), **parallel).x
        theta_full0 = np.concatenate([theta_p, offsets0])
        lo = np.concatenate([lower, np.full(n_states, -np.inf)])
        hi = np.concatenate([upper, np.full(n_states, np.inf)])
        result = least_squares(_Residuals(segment_s, layout, kept), theta_full0, bounds=(lo, hi), x_scale=1.0,
                               diff_step=DIFF_STEP, max_nfev=max_evaluations, method="trf",
                               jac_sparsity=layout.sparsity(p, problem.n_rows), tr_options=TIGHT_LSMR,
                               **TIGHT, **parallel)

        def evaluate(points):  # (the residuals with the segments kept so far: `kept` as it is at the call)
            fun = _Residuals(segment_s, layout, kept)
            return list(parallel["workers"](fun, points)) if parallel else [fun(x) for x in points]

        cov, sigma, dof = _covariance(result, layout, kept, p, recordings, channels, segment_s)
        segments_rough = 0
        for _ in range(ROUGH_ROUNDS):  # leave out the segments that are not smooth in the values, then step
            masks = _rough_segments(result.x, sigma, valley_directions(result.jac, p, sigma), layout, kept, evaluate)
            rough = sum(int(np.sum((m[s] == 0.0) & (k[s] != 0.0))) for m, k, s in zip(masks, kept, layout.restarts))
            if not rough:
                break
            previous, kept = kept, [k * m for k, m in zip(kept, masks)]  # (`evaluate` reads `kept`)
            stepped = _gauss_newton_step(result, kept, layout, lo, hi, evaluate)
            if stepped is None:  # nothing left without them: keep them and say so
                kept = previous
                notes.append(f"{rough} segments are not smooth in the plant's values (the replay jumps there), and "
                             "without them nothing is left to fit: they were kept, and the intervals, which assume "
                             "a cost that bends, may be too narrow; excite the rig more")
                break
            segments_rough += rough
            result = stepped
            cov, sigma, dof = _covariance(result, layout, kept, p, recordings, channels, segment_s)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
        _use(None)
    theta, r = result.x[:p], result.fun
    sd_jacobian = sigma * scale
    sd_boot, by_mode = None, {}
    if bootstrap > 0:
        sd_boot = _bootstrap(problem, result, layout, segment_s, rig_name, recordings, groups, base_overrides,
                             bootstrap, bootstrap_seed, progress, max_evaluations, workers, bootstrap_mode, by_mode)
        sigma = np.fmax(sigma, sd_boot / scale)  # (NaN where the refits could not say: the Jacobian's alone)
    segments_left_out = sum(int(np.sum(k[s] == 0.0)) for k, s in zip(kept, layout.restarts)) - segments_rough
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sigma, sigma)
    value = theta * scale
    half = 1.96 * sigma * scale
    rig_fit = problem.rig_at(theta)
    after = [compare(rec, simulate(rec, rig_fit, None)) for rec in recordings]
    tied = [f"simulated_plant.{a}={float(value[names.index(b)])!r}" for a, b in ties.items()]
    floor = 0.5 * dof  # the cost of white residuals of unit variance: what a right model leaves (the weights)
    out = Identified(names, start, value, half, corr, before, after, float(r0 @ r0) / 2, float(r @ r) / 2,
                     count["n"], warnings=notes, fixed=[*fixed, *tied], noise_floor_cost=floor,
                     segments=sum(len(s) for s in layout.restarts), segments_left_out=segments_left_out,
                     segments_rough=segments_rough, sd_jacobian=sd_jacobian, sd_bootstrap=sd_boot,
                     bootstrap_replicates=bootstrap, bootstrap_mode=bootstrap_mode, sd_bootstrap_by_mode=by_mode)
    for i, n in enumerate(names):
        if not out.determined(i):
            out.warnings.append(f"simulated_plant.{n}: not determined by these logs (95 % interval "
                                f"{value[i] - half[i]:.4g} ... {value[i] + half[i]:.4g}); excite it or leave it out of --fit")
        if abs(theta[i] - lower[i]) < 1e-9 or abs(theta[i] - upper[i]) < 1e-9:
            out.warnings.append(f"simulated_plant.{n}: at its bound {value[i]:.4g}")
    for pair in out.correlated_pairs():
        a, b = pair["pair"]
        out.warnings.append(f"{a} and {b} are badly separated (correlation {pair['correlation']:+.2f})")
    if out.cost_after > NOISE_FLOOR_FACTOR * floor:
        out.warnings.append(f"the fitted model leaves {out.cost_after / floor:.3g} x the cost of the sensors' noise "
                            f"({out.cost_after:.4g} against {floor:.4g}): it does not reproduce these logs to the "
                            "noise, and the intervals, which assume it does, are too narrow")
    return out


# the replicates `identify --bootstrap N` refits to: the fitted model's replays of the logged commands
# (`replay`), the logs' runs made again on it, closing the loop through fresh sensor noise (`closed`), or
# N of each with each value's larger spread (`both`, the default: the one rule that held 90 % on both
# sets of coverage seeds, 1-3 and 7-9; docs/identify.md measures the three)
BOOTSTRAP_MODES = ("replay", "closed", "both")


def _bootstrap(problem: _Problem, result, layout: _Layout, segment_s, rig_name, recordings, groups, base_overrides,
               replicates: int, seed: int, progress, max_evaluations: int, workers, mode: str = "replay",
               by_mode: dict | None = None) -> np.ndarray:
    """Each fitted value's standard deviation over ``replicates`` refits to the fitted model's
    replay of the logs (every segment from its fitted restart state) read through the sensors, or
    (``mode="closed"``) to the logs' runs made again on the fitted model with fresh sensor noise.
    ``by_mode`` receives each kind's spread (both kinds with ``mode="both"``)."""
    import tempfile
    from pathlib import Path

    from ..rig.recipe import load_rig
    from .bootstrap import closed_loop_replicate, replicate, spread
    from .replay import simulate

    if mode not in BOOTSTRAP_MODES:
        raise UsageError(f"bootstrap mode {mode!r}: {', '.join(BOOTSTRAP_MODES)}")
    if mode == "both":  # each value's larger spread of the two: what either kind of replicate shows it can do
        args = (problem, result, layout, segment_s, rig_name, recordings, groups, base_overrides, replicates, seed,
                progress, max_evaluations, workers)
        return np.fmax(_bootstrap(*args, "replay", by_mode), _bootstrap(*args, "closed", by_mode))
    p = len(problem.names)
    rig_fit = problem.rig_at(result.x[:p])
    sensors = load_rig(rig_name, list(base_overrides))
    predicted = [simulate(rec, rig_fit, segment_s, restart_offsets=layout.offsets(result.x[p:], k))
                 for k, rec in enumerate(recordings)]
    rng = np.random.default_rng(seed)
    values = []
    with tempfile.TemporaryDirectory(prefix="pneumactl-bootstrap-") as folder:  # (the closed-loop replicates' logs)
        for b in range(replicates):
            if mode == "closed":
                logs = [closed_loop_replicate(rec, rig_fit, Path(folder) / f"replicate-{b}-{k}.mcap", rng)
                        or replicate(rec, sensors, y, rng) for k, (rec, y) in enumerate(zip(recordings, predicted))]
            else:
                logs = [replicate(rec, sensors, y, rng) for rec, y in zip(recordings, predicted)]
            step = None if progress is None else (lambda k, n, b=b: progress(k, n, f"bootstrap refit {b + 1}/{replicates}"))
            refit = identify(rig_name, logs, groups, base_overrides=base_overrides, segment_s=segment_s, progress=step,
                             max_evaluations=max_evaluations, workers=workers)
            values.append(refit.value)
    sd = spread(values)
    if by_mode is not None:
        by_mode[mode] = sd
    return sd


def overlay_text(ident: Identified, rig_name: str, logs: list[str], date: str) -> str:
    """A recipe overlay: only the identified [simulated_plant] values, each with its source."""
    from pathlib import Path

    names = ", ".join(Path(p).name for p in logs)
    lines = [f"# pneumactl identify: rig {rig_name}, from {names}, {date}",
             "# Use it with --overlay on any command that takes --rig.", "", "[simulated_plant]"]
    for o in ident.fixed:
        key, value = o.split(".", 1)[1].split("=", 1)
        lines.append(f"{key} = {value}  # held or tied: the friction model the fit is in")
    for i, (n, v, h) in enumerate(zip(ident.names, ident.value, ident.half_width_95)):
        note = "" if ident.determined(i) else "; NOT determined by these logs"
        kind = {"closed": " closed-loop", "both": " replay and closed-loop"}.get(ident.bootstrap_mode, "")
        how = f"95 %, widened to {ident.bootstrap_replicates}{kind} bootstrap refits" if ident.bootstrap_replicates else "95 %"
        lines.append(f"{n} = {float(v):.6g}  # identified +-{float(h):.3g} ({how}) from {names} on {date}{note}")
    return "\n".join(lines) + "\n"

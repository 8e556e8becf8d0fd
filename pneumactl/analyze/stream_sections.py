"""The streamed report sections (`stream.py`): chapter II's steps, tracking, estimates and payload
changes, and chapter IV's hops, each the in-memory section's numbers from passes over the log.
Each method names the in-memory code it follows; keep the two in step (tests/test_analyze_stream.py)."""

from __future__ import annotations

import math
from array import array

import numpy as np

from ..log import schemas
from . import metrics
from .contact import (
    APART_S,
    CONTACT_N,
    DECAY_FRACTION,
    DECAY_WINDOW_S,
    passivity_figures,
    storage,
    trace_stride,
    two_port_figures,
)
from .hopping import (
    HOP_STEADY_KEYS,
    LIFT_M,
    MIN_FLIGHT_S,
    MIN_STANCE_S,
    PINNED_SAMPLES,
    STEADY_AFTER,
    air_exergy_j_per_kg,
    cycle,
    steady_cycle_values,
    steady_hop_values,
    upward_crossings,
)
from .log_report import (
    NO_HOP,
    _air,
    _controller,
    _controller_name,
    _rig_plant,
    _run_parameters,
    payload_change_times,
    plant_truth,
    spool_offset_source,
)
from .report import ESTIMATES, MIN_SAMPLES
from .stream import MAX_EVENTS, Block, NotStreamable, TimeStats, _Crossings, _Gather, _LastOutside, _Section
from .valves import valve_roles

ST, REF, EST, CMD, TRUTH = (schemas.STATE_TOPIC, schemas.REFERENCE_TOPIC, schemas.ESTIMATE_TOPIC,
                            schemas.COMMAND_TOPIC, schemas.TRUTH_TOPIC)
MIN_JUMP = 1e-4  # metrics.step_metrics's min_jump
STEADY_FRACTION = 0.2  # and its steady_fraction
FINAL_WINDOW_S, BAND_PCT, FLOOR = 0.5, 5.0, 0.05  # metrics.estimate_convergence's defaults


class _FirstCrossing:
    """metrics._first_crossing over a window fed in pieces (window time `tw` from the step)."""

    def __init__(self, level: float, rising: bool):
        self.level, self.rising = level, rising
        self.value: float | None = None
        self.carry = None

    def feed(self, tw: np.ndarray, y: np.ndarray, at_start: bool) -> None:
        if self.value is not None or not len(tw):
            return
        hit = np.flatnonzero(y >= self.level) if self.rising else np.flatnonzero(y <= self.level)
        if hit.size:
            i = int(hit[0])
            if i == 0 and at_start:
                self.value = float(tw[0])
                return
            t0, y0 = (tw[i - 1], y[i - 1]) if i > 0 else self.carry
            y1 = y[i]
            frac = 0.0 if y1 == y0 else (self.level - y0) / (y1 - y0)
            self.value = float(t0 + frac * (tw[i] - t0))
            return
        self.carry = (tw[-1], y[-1])

    def result(self) -> float:
        return math.nan if self.value is None else self.value


class _StepWindow:
    """One step of metrics.step_metrics: the response from the step to the next one."""

    def __init__(self, start: int, end: int, t_start: float, a: float, b: float):
        self.start, self.end, self.t_start, self.a, self.b = start, end, t_start, a, b
        size = b - a
        self.size, self.rising = size, size > 0
        self.t10 = _FirstCrossing(a + 0.1 * size, self.rising)
        self.t90 = _FirstCrossing(a + 0.9 * size, self.rising)
        self.beyond = -math.inf
        self.outside = _LastOutside()
        self.n_ss = max(1, int(round(STEADY_FRACTION * (end - start))))
        self.steady = _Gather()

    def feed(self, lo: int, t: np.ndarray, y: np.ndarray) -> None:
        """Samples lo .. lo + len(t) of the log, inside this window."""
        tw = t - self.t_start
        at_start = lo == self.start
        self.t10.feed(tw, y, at_start)
        self.t90.feed(tw, y, at_start)
        beyond = (y - self.b) if self.rising else (self.b - y)
        self.beyond = max(self.beyond, float(np.max(beyond)))
        self.outside.feed(lo - self.start, np.abs(y - self.b) > 0.02 * abs(self.size), tw)
        first_ss = self.end - self.n_ss
        if lo + len(y) > first_ss:
            self.steady.add(y[max(first_ss - lo, 0):])

    def result(self) -> metrics.StepMetrics:
        o = self.outside
        settling = (o.t_after if o.t_after is not None else math.nan) if o.last >= 0 else 0.0
        err = self.b - self.steady.values()
        overshoot = max(self.beyond, 0.0) / abs(self.size) * 100.0
        return metrics.StepMetrics(self.t_start, self.a, self.b, "upper" if self.rising else "lower",
                                   self.t90.result() - self.t10.result(), overshoot, settling,
                                   float(np.mean(err)), float(np.max(np.abs(err))))


class _FrequencyFit:
    """metrics.frequency_response, streamed: the least-squares sinusoid (plus offset) of the reference
    and the response over whole periods after ``after``, by normal equations summed block by block
    (lstsq on one array solves the same problem; its result differs in the last bits)."""

    def __init__(self, after: float, frequency: float, t_last: float):
        self.after, self.f, self.t_last = after, frequency, t_last
        self.keep_n: int | None = None
        self.held: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # until the first two samples are seen
        self.used = 0
        self.gram, self.ref, self.resp = np.zeros((3, 3)), np.zeros(3), np.zeros(3)

    def feed(self, t: np.ndarray, r: np.ndarray, y: np.ndarray) -> None:
        keep = t >= self.after
        if not keep.any():
            return
        t, r, y = t[keep], r[keep], y[keep]
        if self.keep_n is None:
            self.held.append((t, r, y))
            if sum(len(h[0]) for h in self.held) < 2:
                return
            t, r, y = (np.concatenate(c) for c in zip(*self.held))
            self.held = []
            periods = math.floor((self.t_last - t[0]) * self.f)
            if periods < 1:
                raise ValueError("need at least one whole period of data")
            self.keep_n = int(round(periods / self.f / (t[1] - t[0])))
        take = max(0, min(len(t), self.keep_n - self.used))
        if take:
            tt = t[:take]
            w = 2.0 * math.pi * self.f
            basis = np.column_stack([np.sin(w * tt), np.cos(w * tt), np.ones_like(tt)])
            self.gram += basis.T @ basis
            self.ref += basis.T @ r[:take]
            self.resp += basis.T @ y[:take]
            self.used += take

    def result(self) -> metrics.FrequencyResponse:
        def phasor(h):
            a, b, _ = np.linalg.solve(self.gram, h)
            return complex(a, b)

        r, y = phasor(self.ref), phasor(self.resp)
        ratio = abs(y) / abs(r)
        lag = math.degrees(math.atan2(r.imag, r.real) - math.atan2(y.imag, y.real))
        lag = (lag + 180.0) % 360.0 - 180.0
        return metrics.FrequencyResponse(self.f, ratio, lag)


class Chapter2Stream(_Section):
    """report.chapter2_report, streamed: pass 1 the reference's range and jumps and the time
    columns, pass 2 the steps' windows, the mid-level crossings and the estimates' final windows,
    pass 3 the tracking error after the first period and the estimates' convergence."""

    def __init__(self, fields, max_listed: int | None = None):
        super().__init__(fields)
        self.max_listed = max_listed  # steps listed at most (log_report.limit_listed); all are measured
        self.step_count = 0
        self.worst: dict[str, float] = {}  # the largest |steady-state error| per plateau
        self.position = self.has(REF, "x_d_m") and self.has(ST, "x_m")
        self.force = self.has(REF, "f_d_n") and self.has(ST, "f_a_n") and not self.has(REF, "x_d_m")
        self.estimates = all(self.has(EST, e) for e in ESTIMATES)
        self.est_t = (EST, "t_s") if self.has(EST, "t_s") else (REF, "t_s")
        self.ref_t = TimeStats()
        self.est_times = TimeStats()
        self.xd_min, self.xd_max, self.xd_jump = math.inf, -math.inf, 0.0
        self.f_min, self.f_max = math.inf, -math.inf
        self.xd_last: float | None = None
        self.jumps: list[tuple[int, float, float, float]] = []  # (index, t, before, after) of |jump| > MIN_JUMP
        self.jumps_overflow = False
        self.kind = None
        self.windows: list[tuple[int, int, float, float, float]] = []  # (start, end, t at start, from, to) of each step
        self.next_window = 0
        self.window: _StepWindow | None = None  # the one being measured
        self.steps: list[dict] = []  # the steps listed (to_json)
        self.crossings: _Crossings | None = None
        self.period = math.nan
        self.tail: dict[str, _Gather] = {}
        self.payload: list = []
        self.track = None  # (after_s, max |e|, sum e^2, count)
        self.conv: dict[str, dict] = {}
        self.notes: list[str] = []

    # -- pass 1 --
    def _pass1(self, blk: Block) -> None:
        if self.position or self.has(REF, "x_d_m"):
            t = blk.col(REF, "t_s")
            x_d = blk.col(REF, "x_d_m")
            self.ref_t.feed(t)
            self.xd_min, self.xd_max = min(self.xd_min, float(x_d.min())), max(self.xd_max, float(x_d.max()))
            d = np.abs(np.diff(x_d) if self.xd_last is None else np.diff(x_d, prepend=self.xd_last))
            offset = blk.start + (1 if self.xd_last is None else 0)  # the index of the sample after each difference
            if len(d):
                self.xd_jump = max(self.xd_jump, float(d.max()))
                k = np.flatnonzero(d > MIN_JUMP)
                room = MAX_EVENTS - len(self.jumps)
                if len(k) > room:  # (a sine's every sample may move more: only a steps reference needs them)
                    self.jumps_overflow, k = True, k[:room]
                i = k + (offset - blk.start)  # in the block
                before = np.concatenate(([self.xd_last], x_d))[i] if self.xd_last is not None else x_d[i - 1]
                self.jumps += zip((i + blk.start).tolist(), t[i].tolist(), before.tolist(), x_d[i].tolist())
            self.xd_last = float(x_d[-1])
        if self.force:
            if not self.has(REF, "x_d_m"):
                self.ref_t.feed(blk.col(REF, "t_s"))
            f_d = blk.col(REF, "f_d_n")
            self.f_min, self.f_max = min(self.f_min, float(f_d.min())), max(self.f_max, float(f_d.max()))
        if self.estimates:
            self.est_times.feed(blk.col(*self.est_t))

    def plan(self, log) -> None:
        self.truth = plant_truth(log)
        self.payload_times = payload_change_times(log)
        self.position = self.position and _controller(log).get("controller") != "playback"
        self.force = self.force and self.f_max - self.f_min > 0  # (a constant F_d is a set-point: the contact report's)
        self.force_crossings = _Crossings(0.5 * (self.f_max + self.f_min)) if self.force and self.ref_t.n >= MIN_SAMPLES else None
        self.force_fit: _FrequencyFit | None = None
        if self.position:
            n = self.ref_t.n
            if n < MIN_SAMPLES:
                self.kind = "too short"
                self.notes.append(f"position: {n} sample(s) logged, too few for a step or tracking report")
            else:
                ptp = self.xd_max - self.xd_min
                self.kind = "constant" if ptp == 0 else ("steps" if self.xd_jump > 0.25 * ptp else "periodic")
            if self.kind == "steps":
                self._plan_steps()
        if self.has(REF, "x_d_m") and (self.kind == "periodic" or self.estimates):
            self.crossings = _Crossings(0.5 * (self.xd_max + self.xd_min))
        if self.estimates:
            if self.est_times.n < MIN_SAMPLES:
                self.notes.append(f"estimates: {self.est_times.n} sample(s) logged, too few for a convergence report")
                self.estimates = False
            else:
                self.tail = {e: _Gather() for e in ESTIMATES}
                t0, t1 = self.est_times.first, self.est_times.last
                for tc in self.payload_times:
                    window = min(1.0, max(tc - t0, 0.0))
                    if window <= 0 or tc >= t1:
                        continue
                    self.payload.append((tc, window, {e: (_Gather(), _Gather()) for e in ESTIMATES}))

    def _plan_steps(self) -> None:
        """metrics.step_metrics's choice of steps (a last plateau cut short is left out)."""
        if self.jumps_overflow:
            raise NotStreamable("too many reference jumps")
        n, t = self.ref_t.n, self.ref_t
        steps = [j[0] for j in self.jumps]
        bounds = steps + [n]
        kept = list(self.jumps)
        if len(steps) >= 1 and n > 1:
            dt = t.steps.median()
            edges = np.array([t.first, *[j[1] for j in self.jumps], t.last + dt])
            durations = np.diff(edges)
            if durations[-1] < durations[:-1].min() - 2.0 * dt:
                kept = kept[:-1]
        for j, (start, t_start, a, b) in enumerate(kept):
            end = bounds[j + 1]
            if end - start < 10:
                continue
            self.windows.append((start, end, t_start, a, b))
        if not self.windows:
            self.notes.append("steps: no complete step in the log")

    # -- pass 2 --
    def _pass2(self, blk: Block) -> None:
        g0, g1 = blk.start, blk.start + blk.n
        if self.windows:
            t, y = blk.col(REF, "t_s"), blk.col(ST, "x_m")
            while self.next_window < len(self.windows) and self.windows[self.next_window][0] < g1:
                if self.window is None:  # (made when reached: a day's run has some fifty thousand steps)
                    self.window = _StepWindow(*self.windows[self.next_window])
                w = self.window
                lo, hi = max(w.start, g0), min(w.end, g1)
                if hi > lo:
                    w.feed(lo, t[lo - g0:hi - g0], y[lo - g0:hi - g0])
                if w.end > g1:
                    break
                self._measured(w.result())  # (and its samples are let go)
                self.window = None
                self.next_window += 1
        if self.crossings is not None:
            self.crossings.feed(blk.col(REF, "t_s"), blk.col(REF, "x_d_m"))
        if self.force_crossings is not None:
            self.force_crossings.feed(blk.col(REF, "t_s"), blk.col(REF, "f_d_n"))
        if self.estimates:
            t = blk.col(*self.est_t)
            last = self.est_times.last
            tail = t >= last - FINAL_WINDOW_S
            for e in ESTIMATES:
                self.tail[e].add(blk.col(EST, e)[tail])
            for tc, window, gathers in self.payload:
                before, after = (t >= tc - window) & (t < tc), t >= last - window
                for e, (gb, ga) in gathers.items():
                    v = blk.col(EST, e)
                    gb.add(v[before])
                    ga.add(v[after])

    def _measured(self, step: metrics.StepMetrics) -> None:
        self.step_count += 1
        err = abs(step.steady_state_error_m)
        self.worst[step.plateau] = max(self.worst.get(step.plateau, err), err)
        if self.max_listed is None or len(self.steps) < self.max_listed:
            self.steps.append(step.to_json())

    def _plan_pass3(self) -> None:
        self.period = self.crossings.period() if self.crossings is not None else math.nan
        if self.force:
            period = self.force_crossings.period() if self.force_crossings is not None else math.nan
            after = self.ref_t.first + min(period, 0.2) if math.isfinite(period) else math.nan
            if math.isfinite(period) and period > 0 and self.ref_t.last - after >= period:
                self.force_fit = _FrequencyFit(after, 1.0 / period, self.ref_t.last)
            else:
                self.notes.append(f"force tracking: {self.ref_t.n} sample(s) hold less than one whole period of the "
                                  "reference (or the reference is not periodic)")
        if self.kind == "periodic":
            r = self.ref_t
            if math.isfinite(self.period) and r.last - r.first > self.period:
                self.track = [r.first + self.period, -math.inf, 0.0, 0]
            else:
                self.notes.append("tracking: the log holds less than one period of the reference after the first")
        if self.estimates:
            period = self.period if self.has(REF, "x_d_m") else None
            window = period if period is not None and math.isfinite(period) and period > 0 else FINAL_WINDOW_S
            s = self.est_times
            for e in ESTIMATES:
                final = float(np.mean(self.tail[e].values()))
                self.conv[e] = {"final": final, "window": window, "compare": s.last - s.first >= 2 * window - 1e-9,
                                "last": _Gather(), "prev": _Gather(), "outside": _LastOutside()}

    # -- pass 3 --
    def _pass3(self, blk: Block) -> None:
        if self.force_fit is not None:
            self.force_fit.feed(blk.col(REF, "t_s"), blk.col(REF, "f_d_n"), blk.col(ST, "f_a_n"))
        if self.track is not None:
            t = blk.col(REF, "t_s")
            keep = t >= self.track[0]
            if keep.any():
                e = blk.col(REF, "x_d_m")[keep] - blk.col(ST, "x_m")[keep]
                self.track[1] = max(self.track[1], float(np.max(np.abs(e))))
                self.track[2] += float(np.sum(e ** 2))
                self.track[3] += len(e)
        if self.conv:
            t = blk.col(*self.est_t)
            last_t = self.est_times.last
            for e, c in self.conv.items():
                v = blk.col(EST, e)
                if c["compare"]:
                    last = t > last_t - c["window"]
                    prev = (t > last_t - 2 * c["window"]) & ~last
                    c["last"].add(v[last])
                    c["prev"].add(v[prev])
                c["outside"].feed(blk.start, np.abs(v - c["final"]) > abs(c["final"]) * BAND_PCT / 100.0, t)

    def block(self, blk: Block) -> None:
        (self._pass1, self._pass2, self._pass3)[self.pass_no - 1](blk)

    def end_pass(self) -> bool:
        self.pass_no += 1
        if self.pass_no == 2:
            return bool(self.windows or self.crossings is not None or self.estimates or self.force)
        if self.pass_no == 3:
            self._plan_pass3()
            return bool(self.track is not None or self.conv or self.force_fit is not None)
        return False

    def result(self, log) -> dict | None:
        out: dict = {}
        if self.kind == "steps":
            out["steps"] = self.steps
            for plateau in ("upper", "lower"):
                if plateau in self.worst:
                    out[f"max_steady_state_error_{plateau}_m"] = self.worst[plateau]
            if self.step_count > len(self.steps):
                out["steps_count"] = self.step_count  # (as log_report.limit_listed says it)
        elif self.track is not None:
            after, worst, sq, count = self.track
            out["tracking"] = metrics.TrackingMetrics(after, worst, float(np.sqrt(sq / count))).to_json()
            out["tracking"]["period_s"] = self.period
        if self.force_fit is not None:
            fr = self.force_fit.result()
            out["force_tracking"] = fr.to_json()
            out["force_tracking"]["amplitude_error_pct"] = abs(fr.amplitude_ratio - 1.0) * 100.0
        if self.conv:
            s = self.est_times
            out["estimates"] = {}
            for e, c in self.conv.items():
                converged, drift = None, math.nan
                if c["compare"]:
                    change = float(np.mean(c["last"].values()) - np.mean(c["prev"].values()))
                    drift = change / c["window"]
                    converged = abs(change) <= max(abs(c["final"]), FLOOR) * BAND_PCT / 100.0
                o = c["outside"]
                if converged is False:
                    when = math.nan
                elif o.last < 0:
                    when = s.first
                else:
                    when = o.t_after if o.t_after is not None else math.nan
                out["estimates"][e] = metrics.Convergence(e, c["final"], when, BAND_PCT, converged, drift,
                                                          c["window"]).to_json()
            for e, truth in (self.truth or {}).items():
                if e in out["estimates"]:
                    out["estimates"][e]["plant_value"] = truth
                    out["estimates"][e]["error_against_plant"] = out["estimates"][e]["final_value"] - truth
            for tc, _, gathers in self.payload:
                shifts = {}
                for e, (gb, ga) in gathers.items():
                    before, after = float(np.mean(gb.values())), float(np.mean(ga.values()))
                    shifts[e] = {"before": before, "after": after, "shift": after - before}
                out.setdefault("payload_changes", []).append({"t_s": tc, "estimates": shifts})
        if self.notes:
            out["notes"] = self.notes
        return out or None


class _TruthAt:
    """np.interp of the plant truth's supply mass at increasing times (hopping._drawn), streamed:
    each time interpolated on the two samples around it, which is what np.interp does on all of them."""

    def __init__(self, times):
        self.queries = np.asarray(times, dtype=float)  # (lift-offs or crossings: increasing)
        self.values = np.empty(len(self.queries))
        self.next, self.carry, self.n = 0, None, 0

    def feed(self, xp: np.ndarray, fp: np.ndarray) -> None:
        if not len(xp):
            return
        self.n += len(xp)
        if self.carry is not None:
            xp, fp = np.concatenate(([self.carry[0]], xp)), np.concatenate(([self.carry[1]], fp))
        q = self.queries
        while self.next < len(q):
            v = float(q[self.next])
            if v < xp[0] and self.carry is None:
                self.values[self.next] = fp[0]
            elif v < xp[-1]:
                j = int(np.searchsorted(xp, v, side="right")) - 1
                self.values[self.next] = np.interp(v, xp[j:j + 2], fp[j:j + 2])
            else:
                break
            self.next += 1
        self.carry = (float(xp[-1]), float(fp[-1]))

    def finish(self) -> None:
        if self.carry is not None:
            self.values[self.next:] = self.carry[1]  # at or after the last sample: its value
            self.next = len(self.queries)

    def drawn_g(self) -> np.ndarray | None:
        """hopping._drawn in grams from each time to the next (None with fewer than two truth samples)."""
        return (self.values[1:] - self.values[:-1]) * 1e3 if self.n >= 2 else None


def _truth_rows(names: tuple[str, ...], rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return rows[:, names.index("t_s")], rows[:, names.index("m_supply_kg")]


def _max_and_count(best: float, n_best: int, v: np.ndarray) -> tuple[float, int]:
    """A running maximum of a flight's housing readings and how many samples hold it, with block v added."""
    m = float(v.max())
    if m > best:
        return m, int(np.count_nonzero(v == m))
    return best, n_best + (int(np.count_nonzero(v == m)) if m == best else 0)


class HoppingStream(_Section):
    """hopping.hopping_report, streamed: pass 1 the foot's flights (hopping.flights), each hop's
    housing apex, foot clearance and the valve switch counts at its lift-off, kept as columns (a day
    of hops is some 200 000); pass 2 the supply mass at the lift-offs (the plant truth, its own
    stream). ``max_listed``: the hops listed (log_report.limit_listed); all are measured."""

    def __init__(self, fields, max_listed: int | None = None):
        super().__init__(fields)
        self.active = self.has(ST, "y_m") and self.has(ST, "x_m") and self.has(ST, "t_s")
        self.switch_fields = [f for f in fields.get(CMD, ()) if f != "t_s"]
        self.changes = dict.fromkeys(self.switch_fields, 0)
        self.switch_last: dict[str, float] = {}
        self.n, self.nonzero = 0, False
        self.prev_up: bool | None = None
        # an excursion still up at the end of a block: [start, t_start, max x, max y, counts, samples at max x]
        self.open = None
        # the hop being built: [t_lift, t_land, t_last_land, bounces, apex, clearance, counts, samples at the apex]
        self.hop: list | None = None
        self.columns = {k: array("d") for k in ("t_lift", "t_land", "apex", "clearance")}  # of the hops found
        self.apex_samples = array("q")
        self.bounce_counts = array("q")
        self.switch_counts = {f: array("q") for f in self.switch_fields}  # at each hop's lift-off
        self.max_listed = max_listed

    def block(self, blk: Block) -> None:
        if self.pass_no != 1:
            return
        if not self.active:
            return
        t, x, y = blk.col(ST, "t_s"), blk.col(ST, "x_m"), blk.col(ST, "y_m")
        self.n += len(y)
        self.nonzero = self.nonzero or bool(np.any(y != 0.0))
        cum = {}
        for f in self.switch_fields:  # changes up to each sample (since the first)
            v = blk.col(CMD, f)
            moved = v != (np.concatenate(([self.switch_last[f]], v[:-1])) if f in self.switch_last else
                          np.concatenate((v[:1], v[:-1])))
            cum[f] = self.changes[f] + np.cumsum(moved)
            self.changes[f] = int(cum[f][-1])
            self.switch_last[f] = float(v[-1])
        up = y > LIFT_M
        if self.prev_up is None:
            edges = np.flatnonzero(up[1:] != up[:-1]) + 1
        else:
            edges = np.flatnonzero(up != np.concatenate(([self.prev_up], up[:-1])))
        self.prev_up = bool(up[-1])
        rising, falling = edges[up[edges]], edges[~up[edges]]
        g0 = blk.start
        if self.open is not None:
            if not len(falling):
                self.open[2], self.open[5] = _max_and_count(self.open[2], self.open[5], x)
                self.open[3] = max(self.open[3], float(y.max()))
                return
            f = int(falling[0])
            s, t_s, mx, my, counts, n_mx = self.open
            self.open = None
            if float(t[f]) - t_s >= MIN_FLIGHT_S:
                mx, n_mx = _max_and_count(mx, n_mx, x[:f + 1])
                self._excursion(t_s, float(t[f]), mx, max(my, float(y[:f + 1].max())), counts, n_mx)
        following = np.searchsorted(falling, rising, side="right")
        closed = following < len(falling)
        r_closed, f_closed = rising[closed], falling[following[closed]]
        for r, f in zip(r_closed[t[f_closed] - t[r_closed] >= MIN_FLIGHT_S].tolist(),
                        f_closed[t[f_closed] - t[r_closed] >= MIN_FLIGHT_S].tolist()):
            mx, n_mx = _max_and_count(-math.inf, 0, x[r:f + 1])
            self._excursion(float(t[r]), float(t[f]), mx, float(y[r:f + 1].max()),
                            {k: int(c[r]) for k, c in cum.items()}, n_mx)
        if len(rising) and not closed[-1]:
            r = int(rising[-1])
            mx, n_mx = _max_and_count(-math.inf, 0, x[r:])
            self.open = [g0 + r, float(t[r]), mx, float(y[r:].max()), {k: int(c[r]) for k, c in cum.items()}, n_mx]

    def _excursion(self, t_s: float, t_e: float, apex: float, clearance: float, counts: dict, at_apex: int) -> None:
        """A flight (hopping.flights): a bounce of the hop before it, or the next hop."""
        if self.hop is not None and t_s - self.hop[2] < MIN_STANCE_S:
            self.hop[3] += 1  # the foot sprang off the ground on landing
            self.hop[2] = t_e
            return
        self._close_hop()
        self.hop = [t_s, t_e, t_e, 0, apex, clearance, counts, at_apex]

    def _close_hop(self) -> None:
        if self.hop is None:
            return
        t_lift, t_land, _, bounces, apex, clearance, counts, at_apex = self.hop
        for key, v in (("t_lift", t_lift), ("t_land", t_land), ("apex", apex), ("clearance", clearance)):
            self.columns[key].append(v)
        self.apex_samples.append(at_apex)
        self.bounce_counts.append(bounces)
        for f, c in self.switch_counts.items():
            c.append(counts[f])
        self.hop = None

    def plan(self, log) -> None:

        self._close_hop()
        self.solenoids = [v.field for v in valve_roles(log) if v.solenoid and v.field in self.switch_fields]
        self.truth = None  # the supply mass at the lift-offs: the air per hop (from one lift-off to the next)
        if self.has(TRUTH, "m_supply_kg") and self.has(TRUTH, "t_s") and len(self.columns["t_lift"]) > 1:
            self.truth = _TruthAt(self.columns["t_lift"])

    def free(self, topic: str, names: tuple[str, ...], rows: np.ndarray) -> None:
        if self.pass_no == 2 and topic == TRUTH and self.truth is not None:
            self.truth.feed(*_truth_rows(names, rows))

    def end_pass(self) -> bool:
        self.pass_no += 1
        if self.pass_no == 3 and self.truth is not None:
            self.truth.finish()
        return self.pass_no == 2 and self.truth is not None

    def result(self, log) -> dict | None:

        if not self.active or self.n < 3 or not self.nonzero:
            return None
        n = len(self.columns["t_lift"])
        if not n:
            return dict(NO_HOP, hops=[]) if _controller_name(log).startswith("hop-") else None  # (as log_report._hopping)
        t_lift, t_land = np.frombuffer(self.columns["t_lift"]), np.frombuffer(self.columns["t_land"])
        apex, clearance = np.frombuffer(self.columns["apex"]), np.frombuffer(self.columns["clearance"])
        bounces = np.frombuffer(self.bounce_counts, dtype=np.int64)
        pinned = np.frombuffer(self.apex_samples, dtype=np.int64) >= PINNED_SAMPLES
        t_hop, t_air = t_lift[1:] - t_lift[:-1], t_land - t_lift
        air_g = self.truth.drawn_g() if self.truth is not None else None
        switchings = None
        if self.solenoids:
            at_lift = sum(np.frombuffer(self.switch_counts[f], dtype=np.int64) for f in self.solenoids)
            switchings = at_lift[1:] - at_lift[:-1]
        listed = n if self.max_listed is None else min(n, self.max_listed)
        hops = []
        for k in range(listed):
            last = k == n - 1
            hops.append({"t_liftoff_s": float(t_lift[k]), "t_touchdown_s": float(t_land[k]), "t_air_s": float(t_air[k]),
                         "t_hop_s": None if last else float(t_hop[k]), "apex_m": float(apex[k]),
                         "apex_at_sensor_end": bool(pinned[k]), "foot_clearance_m": float(clearance[k]), "bounces": int(bounces[k]),
                         "air_g": None if last or air_g is None else float(air_g[k]),
                         "valve_switchings": None if last or switchings is None else int(switchings[k])})
        out: dict = {"hops": hops, "count": n, "bounces": int(bounces.sum())}
        steady = slice(STEADY_AFTER, n - 1)  # (the last hop has no period)
        if n - 1 > STEADY_AFTER:
            columns = dict(zip(HOP_STEADY_KEYS, (t_hop[steady], t_air[steady], apex[steady], clearance[steady])))
            columns["apex_at_sensor_end"] = pinned[steady]
            columns["air_g"] = air_g[steady] if air_g is not None else []
            columns["valve_switchings"] = switchings[steady] if switchings is not None else []
            out.update(steady_hop_values(columns, air_exergy_j_per_kg(_air(log))))
        return out


class OscillationStream(_Section):
    """hopping.oscillation_report, streamed: pass 1 the position's range, pass 2 its upward
    crossings of the mid-position band and each cycle's extremes (as columns), pass 3 the supply
    mass at the crossings (the plant truth). ``max_listed``: the cycles listed."""

    def __init__(self, fields, max_listed: int | None = None):
        super().__init__(fields)
        self.max_listed = max_listed
        self.active = self.has(ST, "x_m") and self.has(ST, "t_s")
        self.n, self.x_min, self.x_max = 0, math.inf, -math.inf
        self.last_state = 0
        self.ups = array("d")  # the crossings' times
        self.highs, self.lows = array("d"), array("d")  # the extremes of x from each crossing to the next
        self.running: tuple[float, float] | None = None  # since the last crossing
        self.truth: _TruthAt | None = None

    def plan(self, log) -> None:

        self.active = self.active and _rig_plant(log) == "oscillator" and self.n >= 3 and self.x_max - self.x_min > 0
        if self.active:
            self.mid = 0.5 * (self.x_max + self.x_min)
            self.band = 0.05 * (self.x_max - self.x_min)

    def block(self, blk: Block) -> None:
        if not self.active:
            return
        x = blk.col(ST, "x_m")
        if self.pass_no == 1:
            self.n += len(x)
            self.x_min, self.x_max = min(self.x_min, float(x.min())), max(self.x_max, float(x.max()))
            return
        if self.pass_no != 2:
            return

        t = blk.col(ST, "t_s")
        state = np.where(x > self.mid + self.band, 1, np.where(x < self.mid - self.band, -1, 0))
        ups = upward_crossings(state, self.last_state).tolist()
        nz = np.flatnonzero(state)
        if len(nz):
            self.last_state = int(state[nz[-1]])
        lo = 0
        for u in ups:  # each crossing closes the cycle before it (its sample belongs to both)
            if self.running is not None:
                seg = x[lo:u + 1]
                self.highs.append(max(self.running[0], float(seg.max())))
                self.lows.append(min(self.running[1], float(seg.min())))
            self.ups.append(float(t[u]))
            self.running, lo = (float(x[u]), float(x[u])), u
        if self.running is not None:
            seg = x[lo:]
            self.running = (max(self.running[0], float(seg.max())), min(self.running[1], float(seg.min())))

    def free(self, topic: str, names: tuple[str, ...], rows: np.ndarray) -> None:
        if self.pass_no == 3 and topic == TRUTH and self.truth is not None:
            self.truth.feed(*_truth_rows(names, rows))

    def end_pass(self) -> bool:
        self.pass_no += 1
        if self.pass_no == 2:
            return self.active
        if self.pass_no == 3 and len(self.ups) >= 3 and self.has(TRUTH, "m_supply_kg") and self.has(TRUTH, "t_s"):
            self.truth = _TruthAt(self.ups)
            return True
        if self.pass_no == 4 and self.truth is not None:
            self.truth.finish()
        return False

    def result(self, log) -> dict | None:

        if not self.active or len(self.ups) < 3:
            return None
        ups, highs, lows = np.frombuffer(self.ups), np.frombuffer(self.highs), np.frombuffer(self.lows)
        air_g = self.truth.drawn_g() if self.truth is not None else None
        n = len(ups) - 1
        listed = n if self.max_listed is None else min(n, self.max_listed)
        cycles = [cycle(float(ups[k]), float(ups[k + 1]), float(highs[k]), float(lows[k]),
                        float(air_g[k]) if air_g is not None else None) for k in range(listed)]
        out: dict = {"cycles": cycles, "count": n}
        if n > STEADY_AFTER:
            steady = slice(STEADY_AFTER, n)
            columns = {"period_s": (ups[1:] - ups[:-1])[steady], "amplitude_m": (0.5 * (highs - lows))[steady],
                       "air_g": air_g[steady] if air_g is not None else []}
            out.update(steady_cycle_values(columns, air_exergy_j_per_kg(_air(log))))
        return out


class PressureTrackingStream(_Section):
    """contact.pressure_tracking_report, streamed: pass 1 each chamber's rms error after the settling
    time and its set-point's range, pass 2 the set-point's mid-level crossings, pass 3 its
    frequency fit."""

    SETTLE_S = 0.2  # pressure_tracking_report's settle_s

    def __init__(self, fields):
        super().__init__(fields)
        self.chambers = [c for c in "ab" if self.has(REF, f"p_{c}d_pa") and self.has(ST, f"p_{c}_pa")]
        self.active = bool(self.chambers) and self.has(REF, "t_s") and self.has(REF, "p_bd_pa")
        self.t_first: float | None = None
        self.t_last = math.nan
        self.n = 0
        self.sq = dict.fromkeys(self.chambers, 0.0)
        self.late = 0
        self.lo, self.hi = dict.fromkeys(self.chambers, math.inf), dict.fromkeys(self.chambers, -math.inf)
        self.crossings: dict[str, _Crossings] = {}
        self.fits: dict[str, _FrequencyFit] = {}

    def plan(self, log) -> None:

        controller = _run_parameters(log).get("controller", {})
        self.periodic = isinstance(controller, dict) and controller.get("controller") == "pressure-smc"
        if self.active and self.periodic:
            self.crossings = {c: _Crossings(0.5 * (self.hi[c] + self.lo[c])) for c in self.chambers
                              if self.hi[c] - self.lo[c] > 0}

    def block(self, blk: Block) -> None:
        if not self.active:
            return
        t = blk.col(REF, "t_s")
        if self.pass_no == 1:
            if self.t_first is None:
                self.t_first = float(t[0])
            self.t_last = float(t[-1])
            self.n += len(t)
            late = t >= self.t_first + self.SETTLE_S
            self.late += int(np.count_nonzero(late))
            for c in self.chambers:
                p_d, p = blk.col(REF, f"p_{c}d_pa"), blk.col(ST, f"p_{c}_pa")
                self.sq[c] += float(np.sum((p[late] - p_d[late]) ** 2))
                self.lo[c], self.hi[c] = min(self.lo[c], float(p_d.min())), max(self.hi[c], float(p_d.max()))
        elif self.pass_no == 2:
            for c, cr in self.crossings.items():
                cr.feed(t, blk.col(REF, f"p_{c}d_pa"))
        elif self.pass_no == 3:
            for c, fit in self.fits.items():
                fit.feed(t, blk.col(REF, f"p_{c}d_pa"), blk.col(ST, f"p_{c}_pa"))

    def end_pass(self) -> bool:
        self.pass_no += 1
        if self.pass_no == 2:
            return bool(self.crossings)
        if self.pass_no == 3:
            for c, cr in self.crossings.items():
                period = cr.period()
                after = self.t_first + self.SETTLE_S
                if math.isfinite(period) and period > 0 and self.t_last - after >= period:
                    self.fits[c] = _FrequencyFit(after, 1.0 / period, self.t_last)
            return bool(self.fits)
        return False

    def result(self, log) -> dict | None:
        if not self.active:
            return None
        out = {}
        for c in self.chambers:
            row: dict = {"rms_error_pa": float(np.sqrt(self.sq[c] / self.late)) if self.late else None}
            if c in self.fits:
                fr = self.fits[c].result()
                row.update({"frequency_hz": fr.frequency_hz, "amplitude_ratio": fr.amplitude_ratio,
                            "phase_lag_deg": fr.phase_lag_deg})
            out[c] = row
        return out


class PlaybackStream(_Section):
    """playback.playback_report, streamed: its sums of squares and extremes in pass 2 (the Z slide's
    weight, a setting of the run's controller, is known by then)."""

    COLUMNS = ((ST, "x_m"), (REF, "t_s"), (REF, "x_d_m"), (REF, "f_dz_n"), (REF, "f_push_taught_n"), (EST, "f_az_n"))

    def __init__(self, fields):
        super().__init__(fields)
        self.active = all(self.has(*c) for c in self.COLUMNS)
        self.n, self.t_first, self.t_last = 0, math.nan, math.nan
        self.sums = dict.fromkeys(("x", "z", "taught", "setpoint"), 0.0)
        self.worst_x = self.worst_z = -math.inf
        self.xd_min, self.xd_max = math.inf, -math.inf

    def plan(self, log) -> None:

        self.controller = _controller(log)
        self.active = self.active and self.controller.get("controller") == "playback"
        self.weight = float(self.controller.get("z_weight_n", 0.0))

    def block(self, blk: Block) -> None:
        if self.pass_no != 2 or not self.active:
            return
        t = blk.col(REF, "t_s")
        if not self.n:
            self.t_first = float(t[0])
        self.t_last = float(t[-1])
        self.n += len(t)
        x_d, f_az, f_push = blk.col(REF, "x_d_m"), blk.col(EST, "f_az_n"), blk.col(REF, "f_push_taught_n")
        e_x, e_z = blk.col(ST, "x_m") - x_d, f_az - f_push
        for key, v in (("x", e_x), ("z", e_z), ("taught", f_push - self.weight), ("setpoint", f_az - blk.col(REF, "f_dz_n"))):
            self.sums[key] += float(np.sum(np.square(v)))
        self.worst_x = max(self.worst_x, float(np.max(np.abs(e_x))))
        self.worst_z = max(self.worst_z, float(np.max(np.abs(e_z))))
        self.xd_min, self.xd_max = min(self.xd_min, float(x_d.min())), max(self.xd_max, float(x_d.max()))

    def end_pass(self) -> bool:
        self.pass_no += 1
        return self.pass_no == 2 and self.active

    def result(self, log) -> dict | None:
        if not self.active or self.n < 3:
            return None
        rms = {k: float(np.sqrt(v / self.n)) for k, v in self.sums.items()}
        c = self.controller
        return {
            "duration_s": self.t_last - self.t_first, "x_rms_error_m": rms["x"], "x_max_error_m": self.worst_x,
            "x_taught_range_m": self.xd_max - self.xd_min, "z_force_rms_error_n": rms["z"],
            "z_force_max_error_n": self.worst_z, "z_force_taught_rms_n": rms["taught"],
            "z_force_rms_error_ratio": rms["z"] / rms["taught"] if rms["taught"] > 0 else None,
            "z_setpoint_rms_error_n": rms["setpoint"], "z_weight_n": self.weight,
            "recording": c.get("recording"), "recording_complete": c.get("recording_complete"), "law": c.get("law"),
            "z_force": c.get("z_force")}


class _Integral:
    """contact.passivity_report's trapezoid integral of a rate, streamed: the same sequential sum
    (np.cumsum from the carried total), its first minimum, and its trace every `stride` samples."""

    def __init__(self, stride: int):
        self.stride = stride
        self.total = 0.0
        self.last: tuple[float, float] | None = None  # (t, rate) of the sample before the block
        self.minimum, self.t_min = math.inf, math.nan
        self.trace: list[np.ndarray] = []

    def feed(self, start: int, t: np.ndarray, rate: np.ndarray) -> None:
        if self.last is None:
            s = np.concatenate(([0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))))
        else:
            tt, rr = np.concatenate(([self.last[0]], t)), np.concatenate(([self.last[1]], rate))
            s = np.cumsum(np.concatenate(([self.total], 0.5 * (rr[1:] + rr[:-1]) * np.diff(tt))))[1:]
        self.total, self.last = float(s[-1]), (float(t[-1]), float(rate[-1]))
        i = int(np.argmin(s))
        if s[i] < self.minimum:
            self.minimum, self.t_min = float(s[i]), float(t[i])
        self.trace.append(s[(-start) % self.stride::self.stride])

    def traced(self) -> np.ndarray:
        return np.concatenate(self.trace) if self.trace else np.zeros(0)


class PassivityStream(_Section):
    """contact.passivity_report of a passive-force or open-loop run, streamed: pass 1 counts the
    samples (the trace's stride), pass 2 integrates the supply rates."""

    def __init__(self, fields):
        super().__init__(fields)
        self.n = 0
        self.active = self.has(ST, "f_a_n") and self.has(ST, "t_s")

    def plan(self, log) -> None:

        params = _run_parameters(log)
        controller = params.get("controller", {}) if isinstance(params.get("controller"), dict) else {}
        self.name = controller.get("controller")
        self.spool = spool_offset_source(self.fields, log)  # (command field, closed voltage or None), or None
        self.active = (self.active and self.name in ("passive-force", "open-loop") and self.spool is not None
                       and self.n >= 3)
        if not self.active:
            return
        self.k0 = self.k1 = None
        if self.name == "passive-force":
            self.k0, self.k1 = float(controller["k0"]), float(controller["k1_n_s_v"])
            self.f_d = float(controller.get("f_d_n", 0.0)) + float(controller.get("coulomb_compensation_n", 0.0))
        self.bounded = self.k0 is not None and self.k1 is not None and self.k0 > 0 and self.k1 > 0
        self.s, self.s2 = _Integral(trace_stride(self.n)), _Integral(trace_stride(self.n))
        self.t_trace: list[np.ndarray] = []
        self.v0: float | None = None

    def block(self, blk: Block) -> None:
        if self.pass_no == 1:
            self.n += blk.n
            return
        if self.pass_no != 2 or not self.active:
            return
        t, f_a = blk.col(ST, "t_s"), blk.col(ST, "f_a_n")
        field, closed = self.spool
        x_v = blk.col(CMD, field) if closed is None else blk.col(CMD, field) - closed
        s_rate = -x_v * f_a  # the supply rate of Lemma 1, ch. III
        self.s.feed(blk.start, t, s_rate)
        self.t_trace.append(t[(-blk.start) % self.s.stride::self.s.stride])
        if self.bounded:
            if self.v0 is None:
                alpha, delta, self.v0 = storage(self.k0, self.k1, float(f_a[0]), float(x_v[0]))
                self.alpha, self.delta = alpha, delta
            self.s2.feed(blk.start, t, self.delta * s_rate + self.alpha * self.k0 * self.f_d * x_v)  # Eq. (41)

    def end_pass(self) -> bool:
        self.pass_no += 1
        return self.pass_no == 2 and self.active

    def result(self, log) -> dict | None:

        if not self.active:
            return None
        s = self.s
        out = passivity_figures(s.total, s.minimum, s.t_min, np.concatenate(self.t_trace), s.traced())
        if not self.bounded:
            return out
        return two_port_figures(out, self.k0, self.k1, self.f_d, self.v0, s.minimum, self.s2.minimum, self.s2.traced())


class _Contact:
    """One contact of contact.contact_report: its touches grouped (pass 1), then measured."""

    def __init__(self, start: int, t_start: float):
        self.start, self.end, self.t_start, self.t_end, self.touches = start, start, t_start, t_start, 1
        self.peak, self.peak_abs = 0.0, -1.0
        self.final_part: _Gather | None = _Gather()
        self.final = math.nan
        self.outside = _LastOutside()
        self.j: tuple[int, float, float] | None = None  # (index, t, x): the first sample at or after 5 ms before it
        self.before: tuple[float, float] | None = None  # (t, x) of the sample before it

    def as_json(self) -> dict:
        approach = None
        if self.j is not None and self.before is not None and self.j[0] < self.start - 1:
            approach = float((self.before[1] - self.j[2]) / (self.before[0] - self.j[1]))
        o = self.outside
        settle = (float(o.t_after - self.t_start) if o.t_after is not None else None) if o.last >= 0 else 0.0
        return {"t_contact_s": self.t_start, "t_end_s": self.t_end, "approach_velocity_m_s": approach,
                "peak_force_n": self.peak, "final_force_n": self.final, "settling_time_s": settle,
                "bounces": self.touches - 1}


class ContactStream(_Section):
    """contact.contact_report, streamed: pass 1 the touches (the load cell above CONTACT_N) grouped
    into contacts; pass 2 each contact's peak, the samples of its final force and its approach, and
    the command's samples after the first contact counted; pass 3 each contact's settling, the
    samples of the command's final value and of its last 0.25 s; pass 4 the command's decay windows."""

    def __init__(self, fields):
        super().__init__(fields)
        self.active = self.has(ST, "f_ext_n") and self.has(ST, "t_s")
        self.with_x = self.has(ST, "x_m")
        self.t_cmd = (CMD, "t_s") if self.has(CMD, "t_s") else (ST, "t_s")
        self.touching = False
        self.t_prev = math.nan
        self.contacts: list[_Contact] = []
        self.t_last_touch = -math.inf  # the last touching sample of the last touch
        self.n, self.t_cmd_last = 0, math.nan
        self.u_count = 0  # command samples at or after the first contact
        self.decay = False

    # -- pass 1: the touches and contacts --
    def _touches(self, blk: Block) -> None:
        t, f = blk.col(ST, "t_s"), blk.col(ST, "f_ext_n")
        self.n += blk.n
        self.t_cmd_last = float(blk.col(*self.t_cmd)[-1])
        touching = np.abs(f) > CONTACT_N
        changed = np.flatnonzero(touching != np.concatenate(([self.touching], touching[:-1])))
        for k in changed.tolist():
            if touching[k]:  # a touch begins: a bounce of the last contact, or a new one
                if self.contacts and float(t[k]) - self.t_last_touch <= APART_S:
                    self.contacts[-1].touches += 1
                else:
                    self.contacts.append(_Contact(blk.start + k, float(t[k])))
                    if len(self.contacts) > MAX_EVENTS:
                        raise NotStreamable("too many contacts")
            else:  # it ends: its last touching sample is the one before
                c = self.contacts[-1]
                c.end, c.t_end = blk.start + k, float(t[k - 1]) if k > 0 else self.t_prev
                self.t_last_touch = c.t_end
        self.touching, self.t_prev = bool(touching[-1]), float(t[-1])
        if self.touching:  # (still touching: so far)
            c = self.contacts[-1]
            c.end, c.t_end = blk.start + blk.n, float(t[-1])
            self.t_last_touch = c.t_end

    def plan(self, log) -> None:

        self.active = self.active and bool(self.contacts)
        if not self.active:
            return
        self.spool = spool_offset_source(self.fields, log)  # (field, closed voltage or None), or None
        for c in self.contacts:
            c.final_from = max(c.end - max(20, int(0.1 * (c.end - c.start))), c.start)  # contact._final's window
        self.next_j = self.next_before = self.next_window = 0

    def _u(self, blk: Block) -> np.ndarray:
        field, closed = self.spool
        return blk.col(CMD, field) if closed is None else blk.col(CMD, field) - closed

    # -- pass 2 and 3: each contact's window --
    def _approach(self, blk: Block, t: np.ndarray) -> None:
        x, g0, g1 = blk.col(ST, "x_m"), blk.start, blk.start + blk.n
        cs = self.contacts
        while self.next_j < len(cs) and cs[self.next_j].t_start - 0.005 <= t[-1]:  # contact.APPROACH_WINDOW_S
            k = int(np.searchsorted(t, cs[self.next_j].t_start - 0.005, side="left"))
            cs[self.next_j].j = (g0 + k, float(t[k]), float(x[k]))
            self.next_j += 1
        while self.next_before < len(cs) and cs[self.next_before].start - 1 < g1:
            i = cs[self.next_before].start - 1
            if i >= g0:
                cs[self.next_before].before = (float(t[i - g0]), float(x[i - g0]))
            self.next_before += 1

    def _windows(self, blk: Block) -> None:
        g0, g1 = blk.start, blk.start + blk.n
        t, f = blk.col(ST, "t_s"), blk.col(ST, "f_ext_n")
        if self.pass_no == 2 and self.with_x:
            self._approach(blk, t)
        k = self.next_window
        while k < len(self.contacts) and self.contacts[k].start < g1:
            c = self.contacts[k]
            lo, hi = max(c.start, g0), min(c.end, g1)
            if hi > lo:
                seg = f[lo - g0:hi - g0]
                if self.pass_no == 2:
                    i = int(np.argmax(np.abs(seg)))
                    if abs(seg[i]) > c.peak_abs:
                        c.peak, c.peak_abs = float(seg[i]), float(abs(seg[i]))
                    a = max(c.final_from, lo)
                    if hi > a:
                        c.final_part.add(f[a - g0:hi - g0])
                else:
                    band = np.abs(seg - c.final) > 0.05 * abs(c.final) if c.final != 0 else np.ones(len(seg), bool)
                    c.outside.feed(lo - c.start, band, t[lo - g0:hi - g0])
            if c.end <= g1:
                self.next_window += 1 if k == self.next_window else 0
            k += 1

    def block(self, blk: Block) -> None:
        if not self.active:
            return
        if self.pass_no == 1:
            self._touches(blk)
            return
        if self.pass_no in (2, 3):
            self._windows(blk)
        if self.spool is None:
            return
        tc = blk.col(*self.t_cmd)
        after = tc >= self.contacts[0].t_start
        if self.pass_no == 2:
            self.u_count += int(np.count_nonzero(after))
        elif self.pass_no == 3 and self.decay:
            u = self._u(blk)[after]
            k0, self.u_seen = self.u_seen, self.u_seen + len(u)
            if self.u_seen > self.u_final_from:
                self.u_final.add(u[max(self.u_final_from - k0, 0):])
            self.u_last.add(u[tc[after] >= self.t_cmd_last - 0.25])
        elif self.pass_no == 4 and self.decay:
            self.windows.feed(tc[after], self._u(blk)[after] - self.final_u)

    def end_pass(self) -> bool:
        self.pass_no += 1
        if not self.active:
            return False
        if self.pass_no == 2:
            return True
        if self.pass_no == 3:
            for c in self.contacts:
                c.final = float(np.median(c.final_part.values()))
                c.final_part = None
            self.next_window = 0
            self.decay = self.spool is not None and self.u_count >= 40  # (contact._decay_time's)
            if self.decay:
                self.u_final_from = self.u_count - max(20, int(0.1 * self.u_count))  # among the samples after t0
                self.u_seen, self.u_final, self.u_last = 0, _Gather(), _Gather()
            return True
        if self.pass_no == 4 and self.decay:
            self.final_u = float(np.median(self.u_final.values()))
            self.u_final = None
            self.windows = _DecayWindows(self.contacts[0].t_start, self.t_cmd_last)
            return True
        if self.pass_no == 5 and self.decay:
            self.windows.finish()
        return False

    def result(self, log) -> dict | None:
        if not self.active:
            return None
        out: dict = {"contacts": [c.as_json() for c in self.contacts], "count": len(self.contacts),
                     "contact_threshold_n": CONTACT_N}
        if self.spool is not None:
            out["command_decay_time_s"] = self.windows.decayed if self.decay else None
            out["command_swing_left"] = self._swing_left()
        return out

    def _swing_left(self) -> float | None:
        """contact._swing_left from the first 50 ms's deviation and the last 0.25 s's samples."""
        if not self.decay or self.u_count < 300:
            return None
        first = self.windows.head_rms()
        uu = self.u_last.values()
        last = np.sqrt(np.mean((uu - np.mean(uu)) ** 2))
        return float(last / first) if first > 0 else None


class _DecayWindows:
    """contact.first_decayed over the command's deviation fed in blocks: the 50 ms windows every
    10 ms (np.arange's starts: start + i ((start + step) - start)), each the mean over its samples,
    those a later window needs kept across a block's end; and the first 50 ms's deviation
    (contact._swing_left's reference)."""

    def __init__(self, t0: float, t_end: float):

        self.t0, self.t_end, self.window, self.fraction = t0, t_end, DECAY_WINDOW_S, DECAY_FRACTION
        self.tt = self.dev = None
        self.s0: float | None = None
        self.i, self.first = 0, None
        self.decayed: float | None = None
        self.head: list[np.ndarray] = []

    def feed(self, tt: np.ndarray, dev: np.ndarray) -> None:
        if not len(tt):
            return
        if self.s0 is None:
            self.s0 = float(tt[0])
            self.step = (self.s0 + 0.01) - self.s0
            self.n_windows = max(0, math.ceil((self.t_end - self.window - self.s0) / 0.01))
        self.head.append(dev[tt < self.s0 + self.window])
        self.tt = tt if self.tt is None else np.concatenate((self.tt, tt))
        self.dev = dev if self.dev is None else np.concatenate((self.dev, dev))
        self._measure(float(self.tt[-1]))

    def _start(self, i: int) -> float:
        return self.s0 + i * self.step if i else self.s0

    def _measure(self, seen_until: float) -> None:
        """Every window not measured yet whose samples have all been seen."""
        if self.n_windows < 2:
            return
        while self.decayed is None and self.i < self.n_windows:
            a = self._start(self.i)
            if a + self.window > seen_until:
                break
            lo, hi = np.searchsorted(self.tt, [a, a + self.window], side="left")
            rms = np.sqrt(np.mean(self.dev[lo:hi] ** 2))
            if self.first is None:
                self.first = rms
            if rms <= self.fraction * self.first:
                self.decayed = float(a - self.t0)
            self.i += 1
        keep = int(np.searchsorted(self.tt, self._start(self.i), side="left"))  # (what a later window reads)
        self.tt, self.dev = self.tt[keep:], self.dev[keep:]

    def finish(self) -> None:
        if self.s0 is not None:
            self._measure(math.inf)

    def head_rms(self) -> float:
        head = np.concatenate(self.head) if self.head else np.zeros(0)
        return float(np.sqrt(np.mean(head ** 2)))

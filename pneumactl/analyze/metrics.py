"""The metrics the dissertation reports for its chapter II runs (§5, Figs. 2-3, 2-5 ... 2-10).

Pure functions of time series: step responses (10-90 % rise time, overshoot,
2 % settling time, steady-state error per plateau), tracking error of periodic
references, amplitude ratio and phase lag at a test frequency, and the
convergence of adaptive estimates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# (each metric's to_json is dict(vars(self)): its fields are numbers and text, and dataclasses.asdict's
# deep copy of every field was a sixth of a sweep evaluation's metrics time under cProfile: 11 of 61 ms for 50)


@dataclass(frozen=True)
class StepMetrics:
    t_step_s: float
    from_m: float
    to_m: float
    plateau: str  # "upper" or "lower"
    rise_time_s: float  # 10 % -> 90 % of the step
    overshoot_pct: float
    settling_time_s: float  # last exit from the 2 % band, from the step
    steady_state_error_m: float  # mean (reference - response) over the plateau's last 20 %
    steady_state_error_max_m: float  # largest |error| over the same window

    def to_json(self) -> dict:
        return dict(vars(self))


def find_steps(t: np.ndarray, reference: np.ndarray, min_jump: float) -> list[int]:
    """Indices where the reference jumps by more than ``min_jump``."""
    jumps = np.flatnonzero(np.abs(np.diff(reference)) > min_jump) + 1
    return [int(i) for i in jumps]


def _first_crossing(t, y, level, rising) -> float:
    hit = np.flatnonzero(y >= level) if rising else np.flatnonzero(y <= level)
    if hit.size == 0:
        return math.nan
    i = hit[0]
    if i == 0:
        return float(t[0])
    # linear interpolation between the samples around the crossing
    y0, y1 = y[i - 1], y[i]
    frac = 0.0 if y1 == y0 else (level - y0) / (y1 - y0)
    return float(t[i - 1] + frac * (t[i] - t[i - 1]))


def step_metrics(t: np.ndarray, reference: np.ndarray, response: np.ndarray, min_jump: float = 1e-4,
                 steady_fraction: float = 0.2) -> list[StepMetrics]:
    """Metrics of every complete step of a piecewise-constant reference.

    A last plateau cut short by the end of the data (shorter than every plateau before it,
    the first included) is left out: its "steady-state" error would be mid-transient."""
    steps = find_steps(t, reference, min_jump)
    out = []
    bounds = steps + [len(t)]
    if len(steps) >= 1 and len(t) > 1:
        dt = float(np.median(np.diff(t)))
        edges = np.array([t[0], *t[steps], t[-1] + dt])  # in time: a live log may miss samples
        durations = np.diff(edges)  # of every plateau, the one before the first step included
        if durations[-1] < durations[:-1].min() - 2.0 * dt:
            steps = steps[:-1]
    for j, start in enumerate(steps):
        end = bounds[j + 1]
        if end - start < 10:
            continue
        a, b = float(reference[start - 1]), float(reference[start])
        size = b - a
        rising = size > 0
        tw, yw = t[start:end] - t[start], response[start:end]
        t10 = _first_crossing(tw, yw, a + 0.1 * size, rising)
        t90 = _first_crossing(tw, yw, a + 0.9 * size, rising)
        beyond = (yw - b) if rising else (b - yw)
        overshoot = max(float(np.max(beyond)), 0.0) / abs(size) * 100.0
        outside = np.flatnonzero(np.abs(yw - b) > 0.02 * abs(size))
        settling = float(tw[outside[-1] + 1]) if outside.size and outside[-1] + 1 < len(tw) else (
            math.nan if outside.size else 0.0)
        n_ss = max(1, int(round(steady_fraction * len(yw))))
        err = b - yw[-n_ss:]
        out.append(StepMetrics(float(t[start]), a, b, "upper" if rising else "lower", t90 - t10, overshoot,
                               settling, float(np.mean(err)), float(np.max(np.abs(err)))))
    return out


@dataclass(frozen=True)
class TrackingMetrics:
    after_s: float
    max_error_m: float
    rms_error_m: float

    def to_json(self) -> dict:
        return dict(vars(self))


def tracking_error(t: np.ndarray, reference: np.ndarray, response: np.ndarray, after_s: float) -> TrackingMetrics:
    """Maximum and RMS of reference - response from ``after_s`` on (e.g. after the first period)."""
    keep = t >= after_s
    e = reference[keep] - response[keep]
    return TrackingMetrics(after_s, float(np.max(np.abs(e))), float(np.sqrt(np.mean(e**2))))


@dataclass(frozen=True)
class FrequencyResponse:
    frequency_hz: float
    amplitude_ratio: float  # |response| / |reference| at the test frequency
    phase_lag_deg: float  # positive when the response lags

    def to_json(self) -> dict:
        return dict(vars(self))


def frequency_response(t: np.ndarray, reference: np.ndarray, response: np.ndarray, frequency_hz: float,
                       after_s: float = 0.0) -> FrequencyResponse:
    """Amplitude ratio and phase lag by least-squares fits of a sinusoid (plus offset)
    at the test frequency, over whole periods after ``after_s``."""
    keep = t >= after_s
    tt = t[keep]
    periods = math.floor((tt[-1] - tt[0]) * frequency_hz)
    if periods < 1:
        raise ValueError("need at least one whole period of data")
    keep_n = int(round(periods / frequency_hz / (tt[1] - tt[0])))
    tt = tt[:keep_n]
    w = 2.0 * math.pi * frequency_hz
    basis = np.column_stack([np.sin(w * tt), np.cos(w * tt), np.ones_like(tt)])

    def phasor(y):
        (a, b, _), *_ = np.linalg.lstsq(basis, y[keep][:keep_n], rcond=None)
        return complex(a, b)  # a sin + b cos = Im-free phasor: amplitude |.|, phase atan2(b, a)

    r, y = phasor(reference), phasor(response)
    ratio = abs(y) / abs(r)
    lag = math.degrees(math.atan2(r.imag, r.real) - math.atan2(y.imag, y.real))
    lag = (lag + 180.0) % 360.0 - 180.0
    return FrequencyResponse(frequency_hz, ratio, lag)


@dataclass(frozen=True)
class Convergence:
    name: str
    final_value: float  # mean over the last final_window_s
    time_to_band_s: float  # first time after which the estimate stays within +-band of its final value (NaN: not converged)
    band_pct: float
    converged: bool | None = None  # None: the log is too short to tell
    drift_per_s: float = math.nan  # change between the last two windows' means, per second
    window_s: float = math.nan  # the window compared: the reference's period, or final_window_s

    def to_json(self) -> dict:
        return dict(vars(self))


def estimate_convergence(t: np.ndarray, estimate: np.ndarray, name: str, band_pct: float = 5.0,
                         final_window_s: float = 0.5, period_s: float | None = None,
                         floor: float = 0.05) -> Convergence:
    """Final value (mean over the last ``final_window_s``), whether the estimate has stopped
    moving, and the time to enter and stay within +-band % of its final value.

    An adaptive estimate moves while the reference does, so "stopped" compares like with like:
    its mean over the last period of a periodic reference against the period before (or the
    last two ``final_window_s`` for a constant one). It has converged when those differ by no
    more than the band (of the final value, at least ``floor`` in its unit); a drifting estimate
    gets no time to band. Fewer than two windows of data: ``converged`` is None."""
    tail = t >= t[-1] - final_window_s
    final = float(np.mean(estimate[tail]))
    window = period_s if period_s is not None and math.isfinite(period_s) and period_s > 0 else final_window_s
    converged, drift = None, math.nan
    if t[-1] - t[0] >= 2 * window - 1e-9:
        last = t > t[-1] - window
        prev = (t > t[-1] - 2 * window) & ~last
        change = float(np.mean(estimate[last]) - np.mean(estimate[prev]))
        drift = change / window
        converged = abs(change) <= max(abs(final), floor) * band_pct / 100.0
    outside = np.flatnonzero(np.abs(estimate - final) > abs(final) * band_pct / 100.0)
    if converged is False:
        when = math.nan
    elif outside.size == 0:
        when = float(t[0])
    elif outside[-1] + 1 < len(t):
        when = float(t[outside[-1] + 1])
    else:
        when = math.nan
    return Convergence(name, final, when, band_pct, converged, drift, window)


def value_before_after(t: np.ndarray, signal: np.ndarray, t_change_s: float, window_s: float) -> tuple[float, float]:
    """Mean of a signal over ``window_s`` just before a change and over the last ``window_s`` of the run."""
    before = (t >= t_change_s - window_s) & (t < t_change_s)
    after = t >= t[-1] - window_s
    return float(np.mean(signal[before])), float(np.mean(signal[after]))

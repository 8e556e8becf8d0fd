"""Reference trajectories as data: (kind, offset, amplitude, frequency) -> r, r', r''.

Evaluated from the controller's own elapsed time (the sum of the dt it was
given), never from a clock. A "table" is a recorded trajectory (playback of a
teach run, ch. II A3): r, r', r'' on a uniform grid, linear between its points.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit

KINDS = {"constant": 0, "square": 1, "sine": 2, "ramp": 3, "table": 4, "excitation": 5}
# "excitation" (`pneumactl identify`'s data): one 20 s cycle, repeated, inside offset +- amplitude A:
EXCITE_PERIOD_S = 20.0
EXCITE_STEPS = (0.5, -0.5, 1.0, -1.0)  # 0-4 s: steps of two sizes both ways, 1 s each (breakaways, rests)
EXCITE_SWEEP_END_S = 8.0  # 4-8 s: a slow sweep -A -> +A -> -A at A per second (friction at low speed)
EXCITE_CHIRP_END_S = 16.0  # 8-16 s: a chirp of A / 2, f0 -> the reference's frequency (valve, volumes, spool)
EXCITE_CHIRP_F0_HZ = 0.25
EXCITE_PRBS_SLOT_S = 0.125  # 16-20 s: a pseudo-random binary sequence of +-A / 2, 32 slots (7-bit LFSR)
(KIND, OFFSET, AMPLITUDE, FREQUENCY, RATE, N_REF) = range(6)
(T0, DT, N_POINTS, TABLE) = range(N_REF, N_REF + 4)  # a table's grid, then r[n], r'[n], r''[n]


def reference_params(kind: str, offset: float, amplitude: float, frequency_hz: float, rate: float = 0.0) -> np.ndarray:
    """A ramp goes from `offset` at `rate` (per second) until it has moved by `amplitude`, then holds."""
    p = np.zeros(N_REF)
    p[KIND], p[OFFSET], p[AMPLITUDE], p[FREQUENCY], p[RATE] = KINDS[kind], offset, amplitude, frequency_hz, rate
    return p


def table_params(t_s: np.ndarray, values: np.ndarray, cutoff_hz: float) -> np.ndarray:
    """A recorded series as a reference: resampled onto a uniform grid at its median sample
    period, low-passed without phase lag (a 2nd-order Butterworth run forth and back) so that
    its derivatives are not the sensor's noise, then differentiated twice. Before the first
    sample it is the first value at rest; after the last, the last value at rest."""
    from scipy.signal import butter, sosfiltfilt

    t_s, values = np.asarray(t_s, dtype=float), np.asarray(values, dtype=float)
    dt = float(np.median(np.diff(t_s)))
    n = int(round((t_s[-1] - t_s[0]) / dt)) + 1
    grid = t_s[0] + dt * np.arange(n)
    r = np.interp(grid, t_s, values)
    nyquist = 0.5 / dt
    if 0.0 < cutoff_hz < nyquist and n > 12:
        # padded by three of the filter's time constants (odd extension), not scipy's default 9
        # samples, so that a recording which ends (or starts) moving has no edge transient
        r = sosfiltfilt(butter(2, cutoff_hz / nyquist, output="sos"), r, padlen=min(n - 1, int(3.0 / (cutoff_hz * dt))))
    rd = np.gradient(r, dt)
    rdd = np.gradient(rd, dt)
    p = reference_params("table", float(r[0]), 0.0, 0.0)
    return np.concatenate([p, [t_s[0], dt, float(n)], r, rd, rdd])


@njit(cache=True)
def evaluate(p, t, out):
    """out = (r, dr/dt, d2r/dt2) at time t."""
    kind = int(p[KIND])
    if kind == 1:
        # square wave starting on its low level: offset - amplitude, then + amplitude after half a period
        phase = (t * p[FREQUENCY]) % 1.0
        out[0] = p[OFFSET] + (p[AMPLITUDE] if phase >= 0.5 else -p[AMPLITUDE])
        out[1] = 0.0
        out[2] = 0.0
    elif kind == 2:
        w = 2.0 * math.pi * p[FREQUENCY]
        out[0] = p[OFFSET] + p[AMPLITUDE] * math.sin(w * t)
        out[1] = p[AMPLITUDE] * w * math.cos(w * t)
        out[2] = -p[AMPLITUDE] * w * w * math.sin(w * t)
    elif kind == 4:
        n = int(p[N_POINTS])
        u = (t - p[T0]) / p[DT]
        if u <= 0.0 or u >= n - 1:  # before the recording, or after it: at rest on its end
            i = 0 if u <= 0.0 else n - 1
            out[0] = p[TABLE + i]
            out[1] = 0.0
            out[2] = 0.0
        else:
            i = int(u)
            w = u - i
            for k in range(3):
                a = p[TABLE + k * n + i]
                out[k] = a + w * (p[TABLE + k * n + i + 1] - a)
    elif kind == 5:
        excitation(p[OFFSET], p[AMPLITUDE], p[FREQUENCY], t, out)
    elif kind == 3:
        rate = abs(p[RATE]) * (1.0 if p[AMPLITUDE] >= 0.0 else -1.0)
        t_end = abs(p[AMPLITUDE]) / abs(p[RATE]) if p[RATE] != 0.0 else 0.0
        out[0] = p[OFFSET] + rate * min(t, t_end)
        out[1] = rate if t < t_end else 0.0
        out[2] = 0.0
    else:
        out[0] = p[OFFSET]
        out[1] = 0.0
        out[2] = 0.0


@njit(cache=True)
def prbs_bit(i):
    """Bit i of the maximal-length sequence of x^7 + x^6 + 1 from the state 1 (period 127)."""
    state = 1
    for _ in range(i % 127):
        state = ((state << 1) | (((state >> 6) ^ (state >> 5)) & 1)) & 0x7F
    return state & 1


@njit(cache=True)
def excitation(offset, a, f1, t, out):
    """The identification cycle (EXCITE_*): steps, a slow sweep, a chirp, a PRBS; r, r', r''."""
    tau = t % EXCITE_PERIOD_S
    if tau < 4.0:
        out[0], out[1], out[2] = offset + a * EXCITE_STEPS[int(tau)], 0.0, 0.0
    elif tau < EXCITE_SWEEP_END_S:
        s = tau - 4.0  # -A at 4 s, +A at 6 s, -A at 8 s
        up = s < 2.0
        out[0] = offset + (a * (s - 1.0) if up else a * (3.0 - s))
        out[1] = a if up else -a
        out[2] = 0.0
    elif tau < EXCITE_CHIRP_END_S:
        s, span = tau - EXCITE_SWEEP_END_S, EXCITE_CHIRP_END_S - EXCITE_SWEEP_END_S
        k = (f1 - EXCITE_CHIRP_F0_HZ) / span  # the frequency's rate [Hz/s]: f(s) = f0 + k s
        phase = 2.0 * math.pi * (EXCITE_CHIRP_F0_HZ * s + 0.5 * k * s * s)
        w = 2.0 * math.pi * (EXCITE_CHIRP_F0_HZ + k * s)
        half = 0.5 * a
        out[0] = offset + half * math.sin(phase)
        out[1] = half * w * math.cos(phase)
        out[2] = half * (2.0 * math.pi * k * math.cos(phase) - w * w * math.sin(phase))
    else:
        bit = prbs_bit(int((tau - EXCITE_CHIRP_END_S) / EXCITE_PRBS_SLOT_S))
        out[0], out[1], out[2] = offset + 0.5 * a * (1.0 if bit else -1.0), 0.0, 0.0

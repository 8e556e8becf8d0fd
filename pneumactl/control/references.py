"""Reference trajectories as data: (kind, offset, amplitude, frequency) -> r, r', r''.

Evaluated from the controller's own elapsed time (the sum of the dt it was
given), never from a clock.
"""

from __future__ import annotations

import math

import numpy as np
from .._jit import njit

KINDS = {"constant": 0, "square": 1, "sine": 2, "ramp": 3}
(KIND, OFFSET, AMPLITUDE, FREQUENCY, RATE, N_REF) = range(6)


def reference_params(kind: str, offset: float, amplitude: float, frequency_hz: float, rate: float = 0.0) -> np.ndarray:
    """A ramp goes from `offset` at `rate` (per second) until it has moved by `amplitude`, then holds."""
    p = np.zeros(N_REF)
    p[KIND], p[OFFSET], p[AMPLITUDE], p[FREQUENCY], p[RATE] = KINDS[kind], offset, amplitude, frequency_hz, rate
    return p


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

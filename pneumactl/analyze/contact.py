"""The `contact` and `passivity` reports of a run log (ch. III).

`contact`: from the load cell (`/rig/state` f_ext_n: it measures, it does not control, ch. III
§4), each contact with the environment -- when it began, how fast the rod came in, the peak and
final force, how long the force took to settle within 5 % of its final value, and how often the
rod left the wall again (bounces) -- and how long the valve command kept oscillating after the
impact.

`passivity`: the supply-rate integral of Lemma 3, S(t) = int_0^t -x_v F_a dt (ch. III Eq. 30-33)
with x_v the command's offset from the valve's null and F_a from the pressures (Eq. 11); its
minimum against the bound -V(0)/delta of Eq. (33), with V(0) = 1/2 F_a(0)^2 + 1/2 x_v(0)^2 (Eq. 12,
24) and delta = k0 - k1 (Eq. 29) as the run's controller reports them. A run whose delta is not
positive has no bound (Lemma 3's k0 > k1 is not met in the units x_v is measured in).
"""

from __future__ import annotations

import numpy as np

CONTACT_N = 2.0  # the load cell above 2 N (some 20x its noise) is in contact
APART_S = 0.2  # contacts separated by more than this are separate contacts (a bounce is shorter)
APPROACH_WINDOW_S = 0.005  # the approach velocity: the position's rate over the last 5 ms before contact
SETTLE_BAND = 0.05  # settling: within +-5 % of the final force
FINAL_WINDOW = 0.1  # the final force: the median over the last 10 % of the contact (at least 20 samples)
DECAY_FRACTION = 0.1  # the command's oscillation has decayed when its rms is 10 % of the first 50 ms's
DECAY_WINDOW_S = 0.05


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, one past last) index of each run of True."""
    d = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _final(v: np.ndarray) -> float:
    n = max(20, int(FINAL_WINDOW * len(v)))
    return float(np.median(v[-n:]))


def _decay_time(t: np.ndarray, u: np.ndarray, t0: float) -> float | None:
    """Time after t0 until the command's rms swing about its final value, over 50 ms windows,
    has fallen to DECAY_FRACTION of the first window's; None if it never does in the log."""
    k = t >= t0
    tt, dev = t[k], u[k] - _final(u[k]) if k.sum() >= 40 else None
    if dev is None:
        return None
    return first_decayed(tt, dev, t0)


def first_decayed(tt: np.ndarray, dev: np.ndarray, t0: float) -> float | None:
    """`_decay_time` on the command's deviation from its final value after t0: the first 50 ms window
    (every 10 ms) whose rms is DECAY_FRACTION of the first's. Each window is the slice of its
    samples (tt is sorted): linear in the log, where a mask per window went quadratic."""
    window = DECAY_WINDOW_S
    starts = np.arange(tt[0], tt[-1] - window, 0.01)
    if len(starts) < 2:
        return None
    lo, hi = np.searchsorted(tt, starts, side="left"), np.searchsorted(tt, starts + window, side="left")
    first = None
    for a, i, j in zip(starts.tolist(), lo.tolist(), hi.tolist()):
        rms = np.sqrt(np.mean(dev[i:j] ** 2))
        if first is None:
            first = rms
        if rms <= DECAY_FRACTION * first:
            return float(a - t0)
    return None


def _swing_left(t: np.ndarray, u: np.ndarray, t0: float) -> float | None:
    """The command's rms swing about its final value over the log's last 0.25 s, as a fraction
    of that over the first 50 ms after t0 (what is left of the oscillation when the log ends)."""
    k = t >= t0
    if k.sum() < 300:
        return None
    tt, uu = t[k], u[k]
    dev = uu - _final(uu)
    first = np.sqrt(np.mean(dev[tt < tt[0] + DECAY_WINDOW_S] ** 2))
    last = np.sqrt(np.mean((uu[tt >= tt[-1] - 0.25] - np.mean(uu[tt >= tt[-1] - 0.25])) ** 2))
    return float(last / first) if first > 0 else None


def contact_report(t: np.ndarray, f_ext: np.ndarray, x: np.ndarray | None = None,
                   t_cmd: np.ndarray | None = None, u_cmd: np.ndarray | None = None) -> dict | None:
    """Per contact and the command's decay after the first impact; None without a contact."""
    touching = np.abs(f_ext) > CONTACT_N
    pieces = _runs(touching)
    if not pieces:
        return None
    # touches closer than APART_S belong to one contact: the gaps between them are its bounces
    groups: list[list[tuple[int, int]]] = [[pieces[0]]]
    for a, b in pieces[1:]:
        if t[a] - t[groups[-1][-1][1] - 1] <= APART_S:
            groups[-1].append((a, b))
        else:
            groups.append([(a, b)])
    contacts = []
    for g in groups:
        start, end = g[0][0], g[-1][1]
        f = f_ext[start:end]
        final = _final(f)
        outside = np.flatnonzero(np.abs(f - final) > SETTLE_BAND * abs(final)) if final != 0 else np.arange(len(f))
        settle = float(t[start + outside[-1] + 1] - t[start]) if len(outside) and start + outside[-1] + 1 < end \
            else (0.0 if not len(outside) else None)
        approach = None
        if x is not None:  # from the position over the last 5 ms (the filtered velocity lags the impact)
            j = int(np.searchsorted(t, t[start] - APPROACH_WINDOW_S))
            if j < start - 1:
                approach = float((x[start - 1] - x[j]) / (t[start - 1] - t[j]))
        contacts.append({"t_contact_s": float(t[start]), "t_end_s": float(t[end - 1]),
                         "approach_velocity_m_s": approach, "peak_force_n": float(f[np.argmax(np.abs(f))]),
                         "final_force_n": final, "settling_time_s": settle, "bounces": len(g) - 1})
    out: dict = {"contacts": contacts, "count": len(contacts), "contact_threshold_n": CONTACT_N}
    if t_cmd is not None and u_cmd is not None and len(u_cmd):
        out["command_decay_time_s"] = _decay_time(t_cmd, u_cmd, contacts[0]["t_contact_s"])
        out["command_swing_left"] = _swing_left(t_cmd, u_cmd, contacts[0]["t_contact_s"])
    return out


def passivity_report(t: np.ndarray, x_v: np.ndarray, f_a: np.ndarray, *, k0: float | None = None,
                     k1: float | None = None, f_d: float = 0.0) -> dict:
    """S(t) = int -x_v F_a dt (Lemma 1's supply rate), and, for a passive-force run (k0, k1
    known), the bound of Eq. (33) and the two-port supply of Eq. (41).

    Eq. (26)'s storage V = V1 + V2 adds N^2 (Eq. 12) to the spool's unit squared (Eq. 24), so
    Lemma 3's k0 > k1 depends on the unit of x_v: with x_v in volts k1 is about 1.1e3 N/(s V) on
    the SLT-20 and no usable k0 exceeds it. The proof goes through for V = V1 + alpha V2 with any
    alpha > k1 / k0; we take alpha = 2 k1 / k0, so delta = alpha k0 - k1 = k1 (Eq. 29). Then, with
    F_d = 0, S(t) >= -V(0) / delta (Eq. 33); with F_d the two-port supply
    s2 = delta s + alpha k0 F_d x_v (Eq. 41) bounds the storage: int s2 >= V(t) - V(0) >= -V(0)
    while the actuator's work F_a x' is dissipated or stored (Lemma 3's two cases)."""
    s_rate = -x_v * f_a  # the supply rate of Lemma 1, ch. III

    def integral(rate):
        return np.concatenate(([0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))))

    s = integral(s_rate)
    i_min = int(np.argmin(s))
    stride = trace_stride(len(t))
    out = passivity_figures(float(s[-1]), float(s[i_min]), float(t[i_min]), t[::stride], s[::stride])
    if k0 is None or k1 is None or not (k0 > 0 and k1 > 0):
        return out
    alpha, delta, v0 = storage(k0, k1, float(f_a[0]), float(x_v[0]))
    s2 = integral(delta * s_rate + alpha * k0 * f_d * x_v)  # Eq. (41)
    return two_port_figures(out, k0, k1, f_d, v0, float(s.min()), float(s2.min()), s2[::stride])


# the integral's trace: every 10 samples (10 ms at 1 kHz), coarser beyond a million samples, so that
# it holds at most this many points (a day's run would otherwise list 8.6 M)
TRACE_POINTS = 100_000


def trace_stride(n: int) -> int:
    return 10 * max(1, -(-n // (10 * TRACE_POINTS)))


def passivity_figures(final: float, minimum: float, t_min: float, trace_t, trace_s) -> dict:
    """The supply integral's figures (the start of `passivity_report`'s output; a note until a bound is added)."""
    return {"supply_integral_final": final, "supply_integral_min": minimum, "t_min_s": t_min,
            # the integral over time, for a plot or a reader to see it
            "trace_t_s": [float(v) for v in trace_t], "trace_supply_integral": [float(v) for v in trace_s],
            "note": "no bound: not a passive-force run (an open-loop valve is not passive, Lemma 2)"}


def storage(k0: float, k1: float, f_a0: float, x_v0: float) -> tuple[float, float, float]:
    """(alpha, delta, V(0)) of the weighted storage (`passivity_report`'s docstring)."""
    alpha = 2.0 * k1 / k0
    delta = alpha * k0 - k1  # Eq. (29) with the weighted storage
    v0 = 0.5 * f_a0 ** 2 + alpha * 0.5 * x_v0 ** 2  # Eq. (12) + alpha Eq. (24), ch. III
    return alpha, delta, v0


def two_port_figures(out: dict, k0: float, k1: float, f_d: float, v0: float, s_min: float, s2_min: float,
                     trace_s2) -> dict:
    """A passive-force run's bound of Eq. (33) and two-port supply of Eq. (41), added to ``out``."""
    alpha, delta, _ = storage(k0, k1, 0.0, 0.0)
    out.pop("note")
    out.update({"k0": k0, "k1": k1, "paper_delta": k0 - k1, "alpha": alpha, "delta": delta, "storage_v0": float(v0),
                "bound": float(-v0 / delta), "two_port_integral_min": s2_min, "two_port_bound": float(-v0),
                "two_port_above_bound": bool(s2_min >= -v0),
                "trace_two_port_integral": [float(v) for v in trace_s2]})
    if f_d == 0.0:
        out["above_bound"] = bool(s_min >= -v0 / delta)
    return out


def pressure_tracking_report(t: np.ndarray, chambers: dict[str, tuple[np.ndarray, np.ndarray]],
                             settle_s: float = 0.2, periodic: bool = True) -> dict:
    """Per chamber (name -> (P_d, P)): rms error after `settle_s`, and for a periodic set-point
    (`periodic`: a scenario's sine, not the impedance law's set-points) its amplitude ratio and
    phase lag at the set-point's period (ch. III A3, Fig. 3-13)."""
    from . import metrics
    from .report import _period_s

    out = {}
    for name, (p_d, p) in chambers.items():
        n = min(len(t), len(p_d), len(p))
        tt, pd_, pp = t[:n], p_d[:n], p[:n]
        late = tt >= tt[0] + settle_s
        row: dict = {"rms_error_pa": float(np.sqrt(np.mean((pp[late] - pd_[late]) ** 2))) if late.any() else None}
        period = _period_s(tt, pd_) if periodic and np.ptp(pd_) > 0 else float("nan")
        if np.isfinite(period) and period > 0 and tt[-1] - (tt[0] + settle_s) >= period:
            fr = metrics.frequency_response(tt, pd_, pp, 1.0 / period, after_s=tt[0] + settle_s)
            row.update({"frequency_hz": 1.0 / period, "amplitude_ratio": fr.amplitude_ratio,
                        "phase_lag_deg": fr.phase_lag_deg})
        out[name] = row
    return out

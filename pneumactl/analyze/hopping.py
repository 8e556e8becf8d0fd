"""The `hopping` report of a run log (ch. IV): each hop's period, flight time, apex and foot
clearance, from the foot and housing sensors of `/rig/state` (a live log has no truth), and
their steady values.

A flight is the foot above `LIFT_M` for at least `MIN_FLIGHT_S`: the foot's chatter on the stiff
ground at touchdown (a few ms, a fraction of a mm) and sensor noise (0.01 mm) are not flights.
The hop period is the time from one lift-off to the next (T_hop of ch. IV §3), the flight time
the time between lift-off and touchdown (T_air).
"""

from __future__ import annotations

import numpy as np

LIFT_M = 0.2e-3  # the foot 0.2 mm off the ground (20x the LP-100F's noise) is in the air
MIN_FLIGHT_S = 0.02  # shorter "flights" are the foot bouncing at touchdown
STEADY_AFTER = 3  # the first hops build up the motion: the steady values are over the rest


def flights(t: np.ndarray, y: np.ndarray) -> list[tuple[int, int]]:
    """(lift-off index, touchdown index) of each flight."""
    up = y > LIFT_M
    edges = np.flatnonzero(np.diff(up.astype(np.int8)))
    out = []
    i = 0
    if up[0]:  # released in the air: the first touchdown ends a flight we did not see begin
        i = 1
    while i + 1 < len(edges):
        lift, land = edges[i] + 1, edges[i + 1] + 1
        if t[land] - t[lift] >= MIN_FLIGHT_S:
            out.append((lift, land))
        i += 2
    return out


def _spread(v: np.ndarray) -> float:
    return float((v.max() - v.min()) / abs(np.median(v))) if len(v) and np.median(v) != 0 else float("nan")


def hopping_report(t: np.ndarray, x: np.ndarray, y: np.ndarray) -> dict | None:
    """Per hop and steady values; None when the foot never left the ground."""
    found = flights(t, y)
    if not found:
        return None
    hops = []
    for k, (lift, land) in enumerate(found):
        nxt = found[k + 1][0] if k + 1 < len(found) else None
        hop = {"t_liftoff_s": float(t[lift]), "t_touchdown_s": float(t[land]),
               "t_air_s": float(t[land] - t[lift]),
               "t_hop_s": float(t[nxt] - t[lift]) if nxt is not None else None,
               "apex_m": float(np.max(x[lift:land + 1])), "foot_clearance_m": float(np.max(y[lift:land + 1]))}
        hops.append(hop)
    out: dict = {"hops": hops, "count": len(hops)}
    steady = [h for h in hops[STEADY_AFTER:] if h["t_hop_s"] is not None]
    if steady:
        for key in ("t_hop_s", "t_air_s", "apex_m", "foot_clearance_m"):
            v = np.array([h[key] for h in steady])
            out[f"steady_{key}"] = float(np.median(v))
            out[f"steady_{key[:-2]}_spread"] = _spread(v)
        out["steady_hops"] = len(steady)
    return out

"""The `hopping` and `oscillation` reports of a run log (ch. IV): each hop's period, flight time,
apex, foot clearance, bounces, air and valve switchings, from the foot and housing sensors of
`/rig/state` (a live log has no truth); and the horizontal oscillator's amplitude and period.

A flight is the foot above `LIFT_M` for at least `MIN_FLIGHT_S`: sensor noise (0.01 mm) is not a
flight. A lift-off less than `MIN_STANCE_S` after a touchdown is a bounce of that landing (the
foot springing off the stiff ground), counted as the hop's `bounces`, not a new hop: a hop is a
lift-off after a stance. The hop period is the time from one hop's lift-off to the next's (T_hop
of ch. IV §3), the flight time from lift-off to the first touchdown (T_air).

Air is the supply mass the plant drew (`/sim/truth` m_supply_kg): a simulated run's truth. A live
rig has no supply flow meter, so its hops carry no air figure. The available energy of that air
is its isothermal flow exergy at the supply, m R T ln(P_s / P_atm): the work the compressed air
could do at most, expanding to the atmosphere at room temperature.
"""

from __future__ import annotations

import math

import numpy as np

LIFT_M = 0.2e-3  # the foot 0.2 mm off the ground (20x the LP-100F's noise) is in the air
MIN_FLIGHT_S = 0.01  # shorter excursions above LIFT_M are noise
MIN_STANCE_S = 0.03  # a lift-off sooner after a touchdown is the foot bouncing (ground spring: a few ms)
STEADY_AFTER = 3  # the first hops (or cycles) build up the motion: the steady values are over the rest
# a flight whose highest housing reading repeats this often sat at the sensor's end: a moving housing's noisy
# (or, noise-free, 16-bit) reading repeats for a sample or two at its apex; one past the sensor's travel reads
# its end for as long as it is out of sight. Its apex is then a lower bound and its spread is not measured.
PINNED_SAMPLES = 5


def _excursions(t: np.ndarray, up: np.ndarray) -> list[tuple[int, int]]:
    """(first index up, first index down again) of each run of `up` lasting MIN_FLIGHT_S or more.
    Linear in the log: each lift-off's touchdown is the next edge, found by one sorted search
    (a scan of the later edges per lift-off went quadratic on a noisy foot channel)."""
    edges = np.flatnonzero(np.diff(up.astype(np.int8))) + 1
    if not len(edges):
        return []
    starts = edges[~up[edges - 1] & up[edges]]
    following = np.searchsorted(edges, starts, side="right")
    landed = following < len(edges)  # the last lift-off may still be in the air at the end of the log
    starts, ends = starts[landed], edges[following[landed]]
    long_enough = t[ends] - t[starts] >= MIN_FLIGHT_S
    return list(zip(starts[long_enough].tolist(), ends[long_enough].tolist()))


def flights(t: np.ndarray, y: np.ndarray) -> list[dict]:
    """Each hop: lift-off and first touchdown indices, and the bounces until the foot stays down
    (a log that starts in the air begins at its first touchdown: no lift-off was seen)."""
    up = y > LIFT_M
    hops: list[dict] = []
    for s, e in _excursions(t, up):
        if hops and t[s] - t[hops[-1]["last_land"]] < MIN_STANCE_S:
            hops[-1]["bounces"] += 1  # the foot sprang off the ground on landing
            hops[-1]["last_land"] = e
            continue
        hops.append({"lift": s, "land": e, "last_land": e, "bounces": 0})
    return hops


def _spread(v: np.ndarray) -> float:
    """Hop-to-hop spread: (max - min) / median."""
    return float((v.max() - v.min()) / abs(np.median(v))) if len(v) and np.median(v) != 0 else float("nan")


def _steady(columns: dict[str, np.ndarray], keys: tuple[str, ...]) -> dict:
    """steady_<key> (the median) and steady_<key less its unit>_spread of each key's values."""
    out = {}
    for key in keys:
        v = np.asarray(columns[key], dtype=float)
        out[f"steady_{key}"] = float(np.median(v))
        out[f"steady_{key[:-2]}_spread"] = _spread(v)
    return out


def _column(rows: list[dict], key: str) -> np.ndarray:
    return np.array([r[key] for r in rows])


def _drawn(t_truth: np.ndarray | None, m_supply: np.ndarray | None, t0: float, t1: float) -> float | None:
    """Supply mass drawn between t0 and t1 [kg] from the plant truth; None without one."""
    if t_truth is None or m_supply is None or len(t_truth) < 2:
        return None
    m0, m1 = np.interp([t0, t1], t_truth, m_supply)
    return float(m1 - m0)


def _max_over(v: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """The maximum of v[starts[k]:ends[k]] for each k (ascending, disjoint, non-empty slices)."""
    bounds = np.column_stack([starts, ends]).ravel()
    if bounds[-1] >= len(v):  # (reduceat's last slice runs to the end by itself)
        bounds = bounds[:-1]
    return np.maximum.reduceat(v, bounds)[0::2]


def apex_at_sensor_end_note(report: dict) -> str | None:
    """What a hop report says of steady apexes read at the housing sensor's end (None: none were)."""
    n = report.get("steady_apex_at_sensor_end")
    if not n:
        return None
    return (f"the housing was past its sensor's end at the apex of {n} of {report['steady_hops']} steady hops: "
            "the apex is a lower bound, its spread not measured")


def _count_at(v: np.ndarray, starts: np.ndarray, ends: np.ndarray, level: np.ndarray) -> np.ndarray:
    """How many samples of v[starts[k]:ends[k]] equal level[k], for each k (the slices as `_max_over`'s)."""
    lengths = ends - starts
    owner = np.repeat(np.arange(len(starts)), lengths)
    index = np.arange(int(lengths.sum())) + np.repeat(starts - np.cumsum(lengths) + lengths, lengths)
    return np.bincount(owner, weights=v[index] == level[owner], minlength=len(starts)).astype(np.int64)


def air_exergy_j_per_kg(air: dict | None) -> float | None:
    """R T ln(P_s / P_atm): the isothermal flow exergy of supply air [J/kg]."""
    if not air:
        return None
    try:
        r, temp, ps, patm = (float(air[k]) for k in ("gas_constant", "temperature", "supply_pressure", "atmosphere"))
    except (KeyError, TypeError, ValueError):
        return None
    return r * temp * math.log(ps / patm) if ps > patm > 0 else None


def hopping_report(t: np.ndarray, x: np.ndarray, y: np.ndarray, *, t_truth=None, m_supply=None,
                   switch_signals: dict[str, np.ndarray] | None = None, air: dict | None = None) -> dict | None:
    """Per hop and steady values; None when the foot never left the ground.

    ``switch_signals``: solenoid states (-1/0/+1) on the control grid of `t`, whose changes are
    counted per hop; ``air``: the rig's air constants (gas_constant, temperature,
    supply_pressure, atmosphere) for the available energy."""
    found = flights(t, y)
    if not found:
        return None
    exergy = air_exergy_j_per_kg(air)
    # every hop's figures at once (an hour's 9000 hops one by one took 0.2 s): lift-offs, first
    # touchdowns and the next hop's lift-off as index arrays
    lift = np.array([f["lift"] for f in found])
    land = np.array([f["land"] for f in found])
    nxt = np.append(lift[1:], -1)  # -1: the last hop has no next lift-off
    apex, clearance = (_max_over(v, lift, land + 1) for v in (x, y))
    pinned = _count_at(x, lift, land + 1, apex) >= PINNED_SAMPLES
    drawn = None
    if t_truth is not None and m_supply is not None and len(t_truth) >= 2:
        m = np.interp(t[lift], t_truth, m_supply)
        drawn = (np.append(m[1:], np.nan) - m) * 1e3  # supply mass drawn from lift-off to the next [g]
    switchings = None
    if switch_signals:  # changes of each signal, counted between lift-off and the next lift-off
        changed = sum(np.concatenate(([0], np.cumsum(np.diff(s) != 0))) for s in switch_signals.values())
        switchings = changed[np.maximum(nxt, 0)] - changed[lift]
    hops = []
    for k, f in enumerate(found):
        last = k + 1 == len(found)
        hop = {"t_liftoff_s": float(t[lift[k]]), "t_touchdown_s": float(t[land[k]]),
               "t_air_s": float(t[land[k]] - t[lift[k]]),
               "t_hop_s": None if last else float(t[nxt[k]] - t[lift[k]]),
               "apex_m": float(apex[k]), "apex_at_sensor_end": bool(pinned[k]), "foot_clearance_m": float(clearance[k]),
               "bounces": f["bounces"], "air_g": None, "valve_switchings": None}
        if not last:
            hop["air_g"] = float(drawn[k]) if drawn is not None else None
            hop["valve_switchings"] = int(switchings[k]) if switchings is not None else None
        hops.append(hop)
    return hop_summary(hops, exergy)


def hop_summary(hops: list[dict], exergy: float | None) -> dict:
    """The report of these hops: the list, and the steady values over the hops after the first
    STEADY_AFTER (``exergy``: of a kilogram of supply air, J/kg, or None)."""
    out: dict = {"hops": hops, "count": len(hops), "bounces": int(sum(h["bounces"] for h in hops))}
    steady = [h for h in hops[STEADY_AFTER:] if h["t_hop_s"] is not None]
    if steady:
        columns = {k: _column(steady, k) for k in HOP_STEADY_KEYS}
        columns["apex_at_sensor_end"] = [h["apex_at_sensor_end"] for h in steady]
        columns["air_g"] = [h["air_g"] for h in steady if h["air_g"] is not None]
        columns["valve_switchings"] = [h["valve_switchings"] for h in steady if h["valve_switchings"] is not None]
        out.update(steady_hop_values(columns, exergy))
    return out


HOP_STEADY_KEYS = ("t_hop_s", "t_air_s", "apex_m", "foot_clearance_m")


def steady_hop_values(columns: dict, exergy: float | None) -> dict:
    """`hop_summary`'s steady values from the steady hops' columns (air_g and valve_switchings: those
    known): shared with the streamed report, which keeps columns, not a dict per hop."""
    out = _steady(columns, HOP_STEADY_KEYS)
    out["steady_hops"] = len(columns["t_hop_s"])
    out["steady_apex_at_sensor_end"] = int(np.sum(columns["apex_at_sensor_end"]))
    if out["steady_apex_at_sensor_end"]:  # the housing flew past its sensor: a clipped reading has no spread
        out["steady_apex_spread"] = None
    air_g = columns["air_g"]
    out["air_per_hop_g"] = float(np.median(air_g)) if len(air_g) else None
    out["air_per_hop_spread"] = _spread(np.asarray(air_g, dtype=float)) if len(air_g) else None
    out["air_energy_per_hop_j"] = (out["air_per_hop_g"] * 1e-3 * exergy if len(air_g) and exergy is not None else None)
    sw = columns["valve_switchings"]
    out["valve_switchings_per_hop"] = float(np.median(sw)) if len(sw) else None
    return out


def oscillation_report(t: np.ndarray, x: np.ndarray, *, t_truth=None, m_supply=None,
                       air: dict | None = None) -> dict | None:
    """The horizontal oscillator (ch. IV A1): per cycle (upward crossings of the mid-position)
    the period and the amplitude (half the peak-to-peak), steady values after the first three
    cycles, air per cycle. None with fewer than two cycles."""
    if len(x) < 3 or np.ptp(x) <= 0.0:
        return None
    mid = 0.5 * (np.max(x) + np.min(x))
    # a crossing needs a swing of at least 5 % of the range on either side (noise at rest does not count)
    band = 0.05 * np.ptp(x)
    state = np.where(x > mid + band, 1, np.where(x < mid - band, -1, 0))
    ups = upward_crossings(state, 0).tolist()
    if len(ups) < 3:
        return None
    cycles = []
    for a, b in zip(ups[:-1], ups[1:]):
        seg = x[a:b + 1]
        drawn = _drawn(t_truth, m_supply, t[a], t[b])
        cycles.append(cycle(float(t[a]), float(t[b]), float(seg.max()), float(seg.min()),
                            drawn * 1e3 if drawn is not None else None))
    return oscillation_summary(cycles, air_exergy_j_per_kg(air))


def upward_crossings(state: np.ndarray, last: int) -> np.ndarray:
    """Indices where the state (+1 above the band, -1 below, 0 inside) turns +1 and the last
    non-zero state before it (``last`` before the first sample) was -1."""
    nz = np.flatnonzero(state)
    s = state[nz]
    before = np.concatenate(([last], s[:-1]))
    return nz[(s == 1) & (before == -1)]


def cycle(t_start: float, t_end: float, x_max: float, x_min: float, air_g: float | None) -> dict:
    """One oscillation cycle: from an upward crossing to the next; amplitude half its peak-to-peak."""
    return {"t_start_s": t_start, "period_s": t_end - t_start, "amplitude_m": 0.5 * (x_max - x_min),
            "x_max_m": x_max, "x_min_m": x_min, "air_g": air_g}


def oscillation_summary(cycles: list[dict], exergy: float | None) -> dict:
    """The report of these cycles: the list, and the steady values after the first STEADY_AFTER."""
    out: dict = {"cycles": cycles, "count": len(cycles)}
    steady = cycles[STEADY_AFTER:]
    if steady:
        columns = {k: _column(steady, k) for k in ("period_s", "amplitude_m")}
        columns["air_g"] = [c["air_g"] for c in steady if c["air_g"] is not None]
        out.update(steady_cycle_values(columns, exergy))
    return out


def steady_cycle_values(columns: dict, exergy: float | None) -> dict:
    """`oscillation_summary`'s steady values from the steady cycles' columns (air_g: those known)."""
    out = _steady(columns, ("period_s", "amplitude_m"))
    out["steady_cycles"] = len(columns["period_s"])
    air_g = columns["air_g"]
    out["air_per_cycle_g"] = float(np.median(air_g)) if len(air_g) else None
    out["air_energy_per_cycle_j"] = (out["air_per_cycle_g"] * 1e-3 * exergy if len(air_g) and exergy is not None else None)
    return out

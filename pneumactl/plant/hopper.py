"""The pneumatic hopping robot of ch. IV (§4-6): a cylinder housing (mass M, position x, up)
riding on the air springs of its two chambers above a piston, rod and foot (mass m, position
y, y = 0 on the ground), with seal friction b between them.

    M x'' =  P_a A_a - P_b A_b - P_atm A_r - M g - b (x' - y')            Eq. (60), ch. IV (Eq. 36 with b)
    m y'' = -P_a A_a + P_b A_b + P_atm A_r + F_ground - m g - b (y' - x')  Eq. (61), ch. IV
    F_ground = -k_ground y - b_ground y'   while y < 0                      Eq. (62), ch. IV
    P_a' = n R T / V_a (m_a' - P_a V_a' / (R T)),  P_b' likewise             Eq. (41)-(42), ch. IV

with n the plant's polytropic index (n = gamma: the adiabatic Eq. 41-42). The chamber volumes
follow the relative position r = x - y (V_a = V_mida + A_a r, V_b = V_midb - A_b r, Eq. 10-11
on r: in flight the housing moves against the foot, not against the ground), and the piston
meets the end caps at r = +-stroke/2 (stiff one-sided springs). The ground can push, never
pull: F_ground is cut at zero when the foot leaves it faster than it springs back.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel, njit
from .base import (
    ADVANCE_SIG,
    LEAK_IN,
    N_AIR,
    P_ATM,
    POLY,
    R_GAS,
    TEMP,
    TRUTH_SIG,
    V_MIN,
    Plant,
    air_block,
    chamber_flow,
    hold_leaks,
    range_fault_from,
    stop_force,
    supply_draw,
)
from .cylinder import END_STOP_PENETRATION_M, plant_polytropic_index

X, XDOT, Y, YDOT, P_A, P_B, M_SUPPLY = range(7)
N_STATE = 7
(M_HOUSING, M_FOOT, G, A_A, A_B, V_MID_A, V_MID_B, R_MIN, R_MAX, B_SEAL, K_GROUND, B_GROUND, STOP_K, STOP_B,
 F_EXTERNAL, F_C_SEAL, N_PARAM) = range(N_AIR, N_AIR + 17)

TRUTH_FIELDS = ("t_s", "x_m", "y_m", "xdot_m_s", "ydot_m_s", "p_a_pa", "p_b_pa", "f_ground_n", "m_supply_kg")
GROUND_PENETRATION_M = 5e-3  # deeper than this into the ground, the plant is outside what it models
# the seals' Coulomb friction is smoothed over this relative speed: two bodies sliding on each
# other never stick for long enough between hops for stiction to matter, and a smooth sign keeps RK4 steady
SEAL_COULOMB_VELOCITY_M_S = 2e-3


@njit(cache=True, fastmath=True)
def ground_force(y, ydot, k_ground, b_ground):
    """Eq. (62), ch. IV: a stiff spring-damper below y = 0 that can only push."""
    if y >= 0.0:
        return 0.0
    return max(-k_ground * y - b_ground * ydot, 0.0)


@njit(cache=True, fastmath=True)
def _rates(state, p, cin):
    """The state's time derivative (x, x', y, y', P_a, P_b, supply mass drawn)', Eq. (60)-(62)
    and (41)-(42), ch. IV. The state is a tuple, not an array: with nothing stored inside the
    sub-steps, the compiler keeps it in registers and the parameters' loads out of the loop
    (the hopper 30 % faster than through the arrays of `rk4_stage`)."""
    x, xdot, y, ydot, pa, pb, _ = state
    r, rdot = x - y, xdot - ydot
    va = max(p[V_MID_A] + p[A_A] * r, p[V_MIN])  # Eq. (10), ch. IV on the relative position
    vb = max(p[V_MID_B] - p[A_B] * r, p[V_MIN])  # Eq. (11), ch. IV
    f_p = pa * p[A_A] - pb * p[A_B] - p[P_ATM] * (p[A_A] - p[A_B])  # the air springs' push on the housing
    f_stop = stop_force(r, rdot, p[R_MIN], p[R_MAX], p[STOP_K], p[STOP_B])
    f_seal = p[B_SEAL] * rdot + p[F_C_SEAL] * rdot / (abs(rdot) + SEAL_COULOMB_VELOCITY_M_S)  # Eq. (60): b, + the plant's seals
    xddot = (f_p - p[M_HOUSING] * p[G] - f_seal + f_stop + p[F_EXTERNAL]) / p[M_HOUSING]  # Eq. (60), ch. IV
    yddot = (-f_p + ground_force(y, ydot, p[K_GROUND], p[B_GROUND]) - p[M_FOOT] * p[G] + f_seal - f_stop) / p[M_FOOT]  # Eq. (61)
    mdot_a = chamber_flow(cin, 0, pa, p)
    mdot_b = chamber_flow(cin, 1, pb, p)
    drawn = supply_draw(mdot_a, cin[0, 0]) + supply_draw(mdot_b, cin[1, 0])
    r_t = p[POLY] * p[R_GAS] * p[TEMP]
    pa_dot = r_t / va * (mdot_a + cin[0, LEAK_IN]) - p[POLY] * pa * p[A_A] * rdot / va  # Eq. (41), ch. IV (V_a' = A_a r')
    pb_dot = r_t / vb * (mdot_b + cin[1, LEAK_IN]) + p[POLY] * pb * p[A_B] * rdot / vb  # Eq. (42), ch. IV (V_b' = -A_b r')
    return xdot, xddot, ydot, yddot, pa_dot, pb_dot, drawn


@njit(cache=True, fastmath=True)
def _along(s, k, h):
    """s + h k, the state an RK4 stage evaluates its derivative at."""
    return (s[0] + h * k[0], s[1] + h * k[1], s[2] + h * k[2], s[3] + h * k[3], s[4] + h * k[4], s[5] + h * k[5],
            s[6] + h * k[6])


@njit(cache=True, fastmath=True)
def _rk4(s, k1, k2, k3, k4, h):
    """The classic fourth-order Runge-Kutta step from its four stage derivatives (as `rk4_update`)."""
    w = h / 6.0
    return (s[0] + w * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]), s[1] + w * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
            s[2] + w * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]), s[3] + w * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
            s[4] + w * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]), s[5] + w * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
            s[6] + w * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6]))


@kernel(ADVANCE_SIG, fastmath=True)
def advance(t, s, p, cin, dt, n_sub, scratch):
    """RK4 over dt in n_sub steps, valve openings held."""
    h = dt / n_sub
    hold_leaks(cin, 0, 1, s[P_A], s[P_B], p)
    state = (s[X], s[XDOT], s[Y], s[YDOT], s[P_A], s[P_B], s[M_SUPPLY])
    for _ in range(n_sub):
        k1 = _rates(state, p, cin)
        k2 = _rates(_along(state, k1, 0.5 * h), p, cin)
        k3 = _rates(_along(state, k2, 0.5 * h), p, cin)
        k4 = _rates(_along(state, k3, h), p, cin)
        x, xdot, y, ydot, pa, pb, m = _rk4(state, k1, k2, k3, k4, h)
        state = (x, xdot, y, ydot, max(pa, 1.0), max(pb, 1.0), m)  # (an absolute pressure cannot go below vacuum)
    s[X], s[XDOT], s[Y], s[YDOT], s[P_A], s[P_B], s[M_SUPPLY] = state


@kernel(TRUTH_SIG)
def truth(t, s, p, cin, out):
    out[0] = t
    out[1], out[2], out[3], out[4] = s[X], s[Y], s[XDOT], s[YDOT]
    out[5], out[6] = s[P_A], s[P_B]
    out[7] = ground_force(s[Y], s[YDOT], p[K_GROUND], p[B_GROUND])
    out[8] = s[M_SUPPLY]


def equilibrium_pressures(rig, p_a0_pa=None, p_b0_pa=None) -> tuple[float, float]:
    """P_a0, P_b0 that hold the housing still at x = 0 on its foot: Eq. (8), ch. IV,
    P_a0 A_a - P_b0 A_b - P_atm A_r - M g = 0, from whichever is given (neither: P_b0 = P_atm;
    both: as given)."""
    c, atm = rig.cylinder, rig.air.p_atm_pa
    mg = rig.load.total_mass_kg * rig.gravity_m_s2
    if p_a0_pa is not None and p_b0_pa is not None:  # both given: as charged (not in balance on the foot)
        return p_a0_pa, p_b0_pa
    if p_a0_pa is None:
        p_b0_pa = atm if p_b0_pa is None else p_b0_pa
        return (p_b0_pa * c.a_b_m2 + atm * c.a_r_m2 + mg) / c.a_a_m2, p_b0_pa  # Eq. (8), ch. IV
    return p_a0_pa, (p_a0_pa * c.a_a_m2 - atm * c.a_r_m2 - mg) / c.a_b_m2  # Eq. (8), ch. IV


def parameters(rig, polytropic_index: float, friction: bool = True) -> np.ndarray:
    from ..errors import UsageError

    if rig.ground is None or rig.load.foot_mass_kg is None:
        raise UsageError(f"rig {rig.name}: the hopper plant needs [ground] and load.foot_mass")
    c = rig.plant_cylinder
    p = np.zeros(N_PARAM)
    p[:N_AIR] = air_block(rig, polytropic_index)
    p[M_HOUSING], p[M_FOOT], p[G] = rig.plant_mass_kg, rig.load.foot_mass_kg, rig.gravity_m_s2
    p[A_A], p[A_B], p[V_MID_A], p[V_MID_B] = c.a_a_m2, c.a_b_m2, c.v_mid_a_m3, c.v_mid_b_m3
    p[R_MIN], p[R_MAX] = c.x_min_m, c.x_max_m
    fr, ground = rig.plant_friction, rig.plant_ground
    use = friction and fr.model != "none"
    p[B_SEAL] = fr.viscous_n_s_m if use else 0.0  # ch. IV §5: b (the plant's seals: [simulated_plant])
    p[F_C_SEAL] = max(fr.coulomb_pos_n, fr.coulomb_neg_n, fr.coulomb_n) + fr.stribeck_n if use else 0.0
    p[K_GROUND], p[B_GROUND] = ground.stiffness_n_m, ground.damping_n_s_m  # Eq. (62), ch. IV
    p[STOP_K], p[STOP_B] = rig.end_stops.stiffness_n_m, rig.end_stops.damping_n_s_m
    return p


def build(rig, substeps: int, options: dict) -> Plant:
    """At rest on its foot (housing at x = 0, foot pressed into the ground by the weight), or
    raised to the scenario's initial x and y (a drop: y > 0 is the foot's height)."""
    p = parameters(rig, plant_polytropic_index(rig, options), options.get("friction", True))
    p_a0, p_b0 = equilibrium_pressures(rig, options.get("p_a0_pa"), options.get("p_b0_pa"))
    settle = -(p[M_HOUSING] + p[M_FOOT]) * p[G] / p[K_GROUND]  # the ground spring under the whole weight
    y0 = float(options["y0_m"]) if "y0_m" in options else settle
    x0 = float(options["x0_m"]) if "x0_m" in options else max(y0, 0.0)  # raised: the housing over its foot
    # displaced from its equilibrium over the foot, the sealed chambers are compressed along
    # P V^n = const from (P_a0, V_mida), (P_b0, V_midb): Eq. (6)-(7), ch. IV
    r0 = x0 - max(y0, 0.0) if y0 > 0.0 else x0
    c, n = rig.plant_cylinder, p[POLY]
    p_a = p_a0 * (c.v_mid_a_m3 / (c.v_mid_a_m3 + c.a_a_m2 * r0)) ** n  # Eq. (6), ch. IV
    p_b = p_b0 * (c.v_mid_b_m3 / (c.v_mid_b_m3 - c.a_b_m2 * r0)) ** n  # Eq. (7), ch. IV
    s = np.zeros(N_STATE)
    s[X], s[XDOT], s[Y], s[P_A], s[P_B] = x0, float(options.get("xdot0_m_s", 0.0)), y0, p_a, p_b
    s[YDOT] = float(options.get("ydot0_m_s", 0.0))
    half = rig.cylinder.stroke_m / 2.0 + END_STOP_PENETRATION_M
    checks = [("p_a_pa", 0.0, math.inf, lambda v: f"a chamber pressure fell to {v:.3g} Pa (absolute)"),
              ("p_b_pa", 0.0, math.inf, lambda v: f"a chamber pressure fell to {v:.3g} Pa (absolute)"),
              ("y_m", -GROUND_PENETRATION_M, math.inf, lambda v: f"the foot is {-v * 1e3:.1f} mm into the ground")]
    plant = Plant("hopper", s, p, advance, truth, TRUTH_FIELDS, ("a", "b"), int(substeps),
                  params={"polytropic_index": p[POLY], "p_a0_pa": p_a0, "p_b0_pa": p_b0},
                  mass_index=M_HOUSING, force_index=F_EXTERNAL)
    base = range_fault_from(TRUTH_FIELDS, checks)
    xi, yi = TRUTH_FIELDS.index("x_m"), TRUTH_FIELDS.index("y_m")

    def check(rows):
        found = base(rows)
        r = rows[:, xi] - rows[:, yi]
        beyond = np.flatnonzero(np.abs(r) > half)
        if beyond.size and (found is None or beyond[0] < found[0]):
            i = int(beyond[0])
            return i, (f"the plant left its physical range at t = {rows[i, 0]:.3f} s: the piston is "
                       f"{r[i] * 1e3:.1f} mm from mid-stroke, beyond the stroke and its end stops")
        return found

    plant.range_check = check
    return plant

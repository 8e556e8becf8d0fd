"""A double-acting cylinder with payload, friction, gravity and end stops
(ch. II §3-5), integrated with fixed RK4 sub-steps -- optionally meeting a wall
(`plant.wall`) or driven by two 3-way valves (`plant.oscillator`).

State: x [m] from mid-stroke, xdot [m/s], P_a, P_b [Pa abs], and the air mass
drawn from the supply [kg].  The valves reach the chambers as rows of
``chamber_in`` (`plant.base`): a 4-way valve opens (A, -A), Eq. (6)-(8), ch. II,
two 3-way valves (A_1, A_2).  The voltage -> area map belongs to the valve, not
to the plant.

Friction while stuck follows Karnopp's model: below a small velocity band the
piston stays put until the other forces exceed the break-away level; outside
it Eq. (2), ch. II (or Eq. 1) acts.  Without this an explicit integrator
chatters around zero velocity and creeps.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel, njit
from ..physics import kernels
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

# state indices
X, XDOT, P_A, P_B, M_SUPPLY = range(5)
N_STATE = 5

# parameter indices, after the air block
(MASS, G_X, A_A, A_B, V_MID_A, V_MID_B, X_MIN, X_MAX, FRICTION_MODEL, F_V, F_CPOS, F_CNEG, F_STRIBECK, V_STRIBECK,
 V_STICK, STOP_K, STOP_B, FIXED_ROD, TAU_STICK, F_EXTERNAL, WALL_X, WALL_K, WALL_B, N_PARAM) = range(N_AIR, N_AIR + 24)

TRUTH_FIELDS = ("t_s", "x_m", "xdot_m_s", "p_a_pa", "p_b_pa", "f_friction_n", "mass_kg", "m_supply_kg")
STICK_VELOCITY_M_S = 1e-4  # Karnopp band: below 0.1 mm/s the piston is treated as stuck
NO_WALL_M = 1e9  # a wall this far away is never met
TINY_VELOCITY_M_S = 1e-250


@njit(cache=True, fastmath=True)
def wall_force(x, v, x_wall, k_wall, b_wall):
    """The force the environment puts on the rod [N]: free space before the wall at x_wall, a
    spring-damper beyond it that can only push back (ch. III: F_e = k_e (x - x_e))."""
    if k_wall <= 0.0 or x <= x_wall:
        return 0.0
    return min(-k_wall * (x - x_wall) - b_wall * v, 0.0)


@njit(cache=True, fastmath=True)
def _rates(state, p, cin):
    """The state's time derivative (x, x', P_a, P_b, supply mass drawn)'. The state is a tuple,
    not an array: with nothing stored inside the sub-steps, the compiler keeps it in registers
    and the parameters' loads out of the loop (`plant.hopper`: 30 % faster)."""
    x, v, pa, pb, _ = state
    va = max(p[V_MID_A] + p[A_A] * x, p[V_MIN])  # Eq. (10), ch. IV
    vb = max(p[V_MID_B] - p[A_B] * x, p[V_MIN])  # Eq. (11), ch. IV
    mdot_a = chamber_flow(cin, 0, pa, p)  # Eq. (6), ch. II
    mdot_b = chamber_flow(cin, 1, pb, p)  # Eq. (7), ch. II
    acc = 0.0
    if p[FIXED_ROD] > 0.5:
        v = 0.0
    else:
        f_a = pa * p[A_A] - pb * p[A_B] - p[P_ATM] * (p[A_A] - p[A_B])  # Eq. (3), ch. II
        f_other = f_a + p[MASS] * p[G_X] + p[F_EXTERNAL] + wall_force(x, v, p[WALL_X], p[WALL_K], p[WALL_B])
        f_other += stop_force(x, v, p[X_MIN], p[X_MAX], p[STOP_K], p[STOP_B])
        acc = slide_acceleration(v, f_other, p[MASS], p[FRICTION_MODEL], p[F_V], p[F_CPOS], p[F_CNEG], p[F_STRIBECK],
                                 p[V_STRIBECK], p[V_STICK], p[TAU_STICK])
    r_t = p[POLY] * p[R_GAS] * p[TEMP]
    drawn = supply_draw(mdot_a, cin[0, 0]) + supply_draw(mdot_b, cin[1, 0])
    pa_dot = r_t / va * (mdot_a + cin[0, LEAK_IN]) - p[POLY] * pa * p[A_A] * v / va  # Eq. (5), ch. II
    pb_dot = r_t / vb * (mdot_b + cin[1, LEAK_IN]) + p[POLY] * pb * p[A_B] * v / vb  # Eq. (5), ch. II (dV_b/dt = -A_b xdot)
    return v, acc, pa_dot, pb_dot, drawn


@njit(cache=True, fastmath=True)
def _derivatives(s, p, cin, out):
    """`_rates` of an array state into ``out`` (a right-hand side as scipy's solve_ivp takes one: bench.sim)."""
    out[X], out[XDOT], out[P_A], out[P_B], out[M_SUPPLY] = _rates((s[X], s[XDOT], s[P_A], s[P_B], s[M_SUPPLY]), p, cin)


@njit(cache=True, fastmath=True)
def _along(s, k, h):
    """s + h k, the state an RK4 stage evaluates its derivative at."""
    return s[0] + h * k[0], s[1] + h * k[1], s[2] + h * k[2], s[3] + h * k[3], s[4] + h * k[4]


@njit(cache=True, fastmath=True)
def _rk4(s, k1, k2, k3, k4, h):
    """The classic fourth-order Runge-Kutta step from its four stage derivatives (as `rk4_update`)."""
    w = h / 6.0
    return (s[0] + w * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]), s[1] + w * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
            s[2] + w * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]), s[3] + w * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
            s[4] + w * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]))


@njit(cache=True, fastmath=True)
def breakaway(model, f_cpos, f_cneg, f_stribeck):
    """The force that starts a stuck slide, per direction (Eq. 1/2, ch. II at v -> 0+)."""
    if model == 1.0:
        return f_cpos + f_stribeck, f_cpos + f_stribeck
    if model == 2.0:  # breakaway: Coulomb plus the Stribeck excess, per direction
        return f_cpos + f_stribeck, f_cneg + f_stribeck
    return f_cpos, f_cneg


@njit(cache=True, fastmath=True)
def slide_acceleration(v, f_other, mass, model, f_v, f_cpos, f_cneg, f_stribeck, v_stribeck, v_stick, tau_stick):
    """A slide's acceleration under the force f_other [N] and its friction: Karnopp's stick band
    (stuck unless f_other beats break-away), Eq. (1)/(2), ch. II outside it."""
    if abs(v) < v_stick:
        break_pos, break_neg = breakaway(model, f_cpos, f_cneg, f_stribeck)
        if f_other > break_pos:
            return (f_other - break_pos) / mass
        if f_other < -break_neg:
            return (f_other + break_neg) / mass
        return -v / tau_stick  # hold: bleed the residual velocity off (independent of the step)
    friction = kernels.sliding_friction(v, int(model), f_v, f_cpos, f_cneg, f_stribeck, v_stribeck)
    return (f_other - friction) / mass  # Eq. (17), ch. II with gravity and stops


@kernel(ADVANCE_SIG, fastmath=True)
def advance(t, s, p, cin, dt, n_sub, scratch):
    """Integrate the state over dt with n_sub RK4 steps, inputs held (zero-order hold)."""
    h = dt / n_sub
    hold_leaks(cin, 0, 1, s[P_A], s[P_B], p)
    state = (s[X], s[XDOT], s[P_A], s[P_B], s[M_SUPPLY])
    for _ in range(n_sub):
        k1 = _rates(state, p, cin)
        k2 = _rates(_along(state, k1, 0.5 * h), p, cin)
        k3 = _rates(_along(state, k2, 0.5 * h), p, cin)
        k4 = _rates(_along(state, k3, h), p, cin)
        x, v, pa, pb, m = _rk4(state, k1, k2, k3, k4, h)
        if abs(v) < TINY_VELOCITY_M_S:  # a stuck piston's bled-off velocity: zero before it turns
            v = 0.0  # denormal, which the CPU computes a hundred times slower
        if p[FIXED_ROD] > 0.5:
            x = v = 0.0
        state = (x, v, max(pa, 1.0), max(pb, 1.0), m)  # (an absolute pressure cannot go below vacuum)
    s[X], s[XDOT], s[P_A], s[P_B], s[M_SUPPLY] = state


@njit(cache=True, fastmath=True)
def friction_force(s, p):
    """The friction force [N] acting at state s."""
    v = s[XDOT]
    if p[FIXED_ROD] > 0.5:
        return 0.0
    f_a = s[P_A] * p[A_A] - s[P_B] * p[A_B] - p[P_ATM] * (p[A_A] - p[A_B])
    f_other = f_a + p[MASS] * p[G_X] + p[F_EXTERNAL]
    if abs(v) < p[V_STICK]:
        lim_pos, lim_neg = breakaway(p[FRICTION_MODEL], p[F_CPOS], p[F_CNEG], p[F_STRIBECK])
        return min(max(f_other, -lim_neg), lim_pos)
    return kernels.sliding_friction(v, int(p[FRICTION_MODEL]), p[F_V], p[F_CPOS], p[F_CNEG], p[F_STRIBECK],
                                    p[V_STRIBECK])


@kernel(TRUTH_SIG)
def truth(t, s, p, cin, out):
    out[0] = t  # (every truth kernel: the row starts with t_s)
    out[1], out[2], out[3], out[4] = s[X], s[XDOT], s[P_A], s[P_B]
    out[5] = friction_force(s, p)
    out[6] = p[MASS]
    out[7] = s[M_SUPPLY]


def parameters(rig, *, polytropic_index: float, fixed_rod: bool = False, friction: bool = True,
               gravity_along_x_m_s2: float | None = None) -> np.ndarray:
    """The parameter vector of a rig's cylinder (air block first), with the plant's own friction."""
    fr, c = rig.plant_friction, rig.plant_cylinder
    use = friction and fr.model != "none"
    model = {"stribeck": 1, "stribeck-asymmetric": 2}.get(fr.model, 0)
    p = np.zeros(N_PARAM)
    p[:N_AIR] = air_block(rig, polytropic_index)
    p[MASS] = rig.plant_mass_kg
    p[G_X] = rig.gravity_along_x_m_s2 if gravity_along_x_m_s2 is None else gravity_along_x_m_s2
    p[A_A], p[A_B], p[V_MID_A], p[V_MID_B] = c.a_a_m2, c.a_b_m2, c.v_mid_a_m3, c.v_mid_b_m3
    p[X_MIN], p[X_MAX] = c.x_min_m, c.x_max_m
    p[FRICTION_MODEL] = float(model)
    if use:
        p[F_V] = fr.viscous_n_s_m
        p[F_CPOS] = fr.coulomb_n if model == 1 else fr.coulomb_pos_n
        p[F_CNEG] = fr.coulomb_n if model == 1 else fr.coulomb_neg_n
        p[F_STRIBECK] = fr.stribeck_n
        p[V_STICK] = STICK_VELOCITY_M_S
    p[V_STRIBECK] = fr.stribeck_velocity_m_s if np.isfinite(fr.stribeck_velocity_m_s) else 1.0
    p[STOP_K], p[STOP_B] = rig.end_stops.stiffness_n_m, rig.end_stops.damping_n_s_m
    p[FIXED_ROD] = 1.0 if fixed_rod else 0.0
    p[TAU_STICK] = 1e-3  # time constant that holds a stuck piston still
    p[WALL_X] = NO_WALL_M
    return p


def holding_pressures(rig, mass_kg: float, gravity_along_x: float, x0: float) -> tuple[float, float]:
    """Chamber pressures that hold the piston still at x0 against gravity: P_b at the
    middle of supply and atmosphere, P_a from the force balance (Eq. 3, ch. II)."""
    c, air = rig.plant_cylinder, rig.air
    p_b = 0.5 * (air.p_supply_pa + air.p_atm_pa)
    f_needed = -mass_kg * gravity_along_x
    p_a = (f_needed + p_b * c.a_b_m2 + air.p_atm_pa * c.a_r_m2) / c.a_a_m2
    return min(max(p_a, air.p_atm_pa), air.p_supply_pa), p_b


def plant_polytropic_index(rig, options: dict) -> float:
    """The plant's own polytropic index: the scenario's, else [simulated_plant], else the rig's."""
    return options.get("polytropic_index") or rig.simulated_plant.polytropic_index or rig.air.polytropic_index


def cylinder_range_check(rig, truth_fields=("x_m", "p_a_pa", "p_b_pa"), x_field="x_m", stroke_m=None):
    half = (stroke_m or rig.cylinder.stroke_m) / 2.0 + END_STOP_PENETRATION_M
    checks = [(x_field, -half, half, lambda v: f"{x_field[0]} = {v * 1e3:.1f} mm, beyond the stroke of "
                                              f"+-{(half - END_STOP_PENETRATION_M) * 1e3:g} mm and its end stops")]
    checks += [(f, 0.0, math.inf, lambda v: f"a chamber pressure fell to {v:.3g} Pa (absolute)")
               for f in truth_fields if f.startswith("p_")]
    return checks


# how far past its end stops a piston may be pushed (the stops are springs) before the
# simulated plant is outside what it models
END_STOP_PENETRATION_M = 2e-3


def build(rig, substeps: int, options: dict, *, truth_kernel=truth, truth_fields=TRUTH_FIELDS,
          wall: tuple[float, float, float] | None = None, name: str = "cylinder") -> Plant:
    """The cylinder at rest at options["x0_m"], holding itself against gravity (or at the
    scenario's initial pressures)."""
    fixed = bool(options.get("fixed_rod", False))
    p = parameters(rig, polytropic_index=plant_polytropic_index(rig, options), fixed_rod=fixed,
                   friction=options.get("friction", True))
    if wall is not None:
        p[WALL_X], p[WALL_K], p[WALL_B] = wall
    x0 = 0.0 if fixed else float(options.get("x0_m", 0.0))
    p_a0, p_b0 = holding_pressures(rig, p[MASS], p[G_X], x0)
    p_a0 = options.get("p_a0_pa") or p_a0
    p_b0 = options.get("p_b0_pa") or p_b0
    s = np.zeros(N_STATE)
    s[X], s[XDOT], s[P_A], s[P_B] = x0, float(options.get("xdot0_m_s", 0.0)), p_a0, p_b0
    checks = cylinder_range_check(rig)
    return Plant(name, s, p, advance, truth_kernel, truth_fields, ("a", "b"), int(substeps),
                 params={"polytropic_index": p[POLY], "mass_kg": p[MASS], "wall": wall},
                 mass_index=MASS, force_index=F_EXTERNAL, range_check=range_fault_from(truth_fields, checks))

"""A double-acting cylinder with payload, friction, gravity and end stops
(ch. II §3-5), integrated with fixed RK4 sub-steps.

State: x [m] from mid-stroke, xdot [m/s], P_a, P_b [Pa abs], and the air mass
drawn from the supply [kg].  Inputs are the signed orifice areas seen by each
chamber (Eq. 6-8, ch. II): a 4-way valve gives (A, -A), two 3-way valves give
(A_1, A_2).  The voltage -> area map belongs to the valve, not to the plant.

Friction while stuck follows Karnopp's model: below a small velocity band the
piston stays put until the other forces exceed the break-away level; outside
it Eq. (2), ch. II (or Eq. 1) acts.  Without this an explicit integrator
chatters around zero velocity and creeps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from .._jit import njit

from ..physics import kernels
from ..physics.orifice import flow_constants

# state indices
X, XDOT, P_A, P_B, M_SUPPLY = range(5)
N_STATE = 5

# parameter indices
(MASS, G_X, A_A, A_B, V_MID_A, V_MID_B, X_MIN, X_MAX, P_S, P_ATM, TEMP, R_GAS, POLY, CF, K_HEAT, C1, C2, CR,
 FRICTION_MODEL, F_V, F_CPOS, F_CNEG, F_STRIBECK, V_STRIBECK, V_STICK, STOP_K, STOP_B, FIXED_ROD, V_MIN,
 TAU_STICK, F_EXTERNAL, N_PARAM) = range(32)


@njit(cache=True, fastmath=True)
def _derivatives(s, p, area_a, area_b, h, out):
    x, v, pa, pb = s[X], s[XDOT], s[P_A], s[P_B]
    va = max(p[V_MID_A] + p[A_A] * x, p[V_MIN])  # Eq. (10), ch. IV
    vb = max(p[V_MID_B] - p[A_B] * x, p[V_MIN])  # Eq. (11), ch. IV
    mdot_a = kernels.plant_mass_flow(area_a, pa, p[P_S], p[P_ATM], p[CF], p[TEMP], p[K_HEAT], p[C1], p[C2], p[CR])  # Eq. (6), ch. II
    mdot_b = kernels.plant_mass_flow(area_b, pb, p[P_S], p[P_ATM], p[CF], p[TEMP], p[K_HEAT], p[C1], p[C2], p[CR])  # Eq. (7), ch. II
    acc = 0.0
    if p[FIXED_ROD] > 0.5:
        v = 0.0
    else:
        f_a = pa * p[A_A] - pb * p[A_B] - p[P_ATM] * (p[A_A] - p[A_B])  # Eq. (3), ch. II
        f_other = f_a + p[MASS] * p[G_X] + p[F_EXTERNAL]
        # end stops: a stiff one-sided spring-damper
        if x > p[X_MAX]:
            f_other += min(-p[STOP_K] * (x - p[X_MAX]) - p[STOP_B] * v, 0.0)
        elif x < p[X_MIN]:
            f_other += max(-p[STOP_K] * (x - p[X_MIN]) - p[STOP_B] * v, 0.0)
        if abs(v) < p[V_STICK]:
            # Karnopp: stuck unless the applied force beats break-away (Eq. 1/2 at v -> 0+)
            if p[FRICTION_MODEL] == 1.0:
                break_pos = p[F_CPOS] + p[F_STRIBECK]
                break_neg = p[F_CPOS] + p[F_STRIBECK]
            elif p[FRICTION_MODEL] == 2.0:
                break_pos = p[F_CPOS] + p[F_STRIBECK]
                break_neg = p[F_CNEG] + p[F_STRIBECK]
            else:
                break_pos = p[F_CPOS]
                break_neg = p[F_CNEG]
            if f_other > break_pos:
                acc = (f_other - break_pos) / p[MASS]
            elif f_other < -break_neg:
                acc = (f_other + break_neg) / p[MASS]
            else:
                acc = -v / p[TAU_STICK]  # hold: bleed the residual velocity off (independent of the step)
        else:
            friction = kernels.sliding_friction(v, int(p[FRICTION_MODEL]), p[F_V], p[F_CPOS], p[F_CNEG],
                                                p[F_STRIBECK], p[V_STRIBECK])
            acc = (f_other - friction) / p[MASS]  # Eq. (17), ch. II with gravity and stops
    out[X] = v
    out[XDOT] = acc
    r_t = p[POLY] * p[R_GAS] * p[TEMP]
    out[P_A] = r_t / va * mdot_a - p[POLY] * pa * p[A_A] * v / va  # Eq. (5), ch. II
    out[P_B] = r_t / vb * mdot_b + p[POLY] * pb * p[A_B] * v / vb  # Eq. (5), ch. II (dV_b/dt = -A_b xdot)
    out[M_SUPPLY] = max(mdot_a, 0.0) * (area_a > 0.0) + max(mdot_b, 0.0) * (area_b > 0.0)


@njit(cache=True, fastmath=True)
def advance(s, p, area_a, area_b, dt, n_sub, k1, k2, k3, k4, tmp):
    """Integrate the state over dt with n_sub RK4 steps, inputs held (zero-order hold)."""
    h = dt / n_sub
    n = s.shape[0]
    for _ in range(n_sub):
        _derivatives(s, p, area_a, area_b, h, k1)
        for i in range(n):
            tmp[i] = s[i] + 0.5 * h * k1[i]
        _derivatives(tmp, p, area_a, area_b, h, k2)
        for i in range(n):
            tmp[i] = s[i] + 0.5 * h * k2[i]
        _derivatives(tmp, p, area_a, area_b, h, k3)
        for i in range(n):
            tmp[i] = s[i] + h * k3[i]
        _derivatives(tmp, p, area_a, area_b, h, k4)
        for i in range(n):
            s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        s[P_A] = max(s[P_A], 1.0)  # an absolute pressure cannot go below vacuum
        s[P_B] = max(s[P_B], 1.0)
        if p[FIXED_ROD] > 0.5:
            s[X] = 0.0
            s[XDOT] = 0.0


@njit(cache=True, fastmath=True)
def friction_force(s, p, area_a, area_b, h):
    """The friction force [N] acting at state s (for /sim/truth)."""
    x, v = s[X], s[XDOT]
    if p[FIXED_ROD] > 0.5:
        return 0.0
    f_a = s[P_A] * p[A_A] - s[P_B] * p[A_B] - p[P_ATM] * (p[A_A] - p[A_B])
    f_other = f_a + p[MASS] * p[G_X] + p[F_EXTERNAL]
    if abs(v) < p[V_STICK]:
        if p[FRICTION_MODEL] == 1.0:
            lim_pos = p[F_CPOS] + p[F_STRIBECK]
            lim_neg = lim_pos
        elif p[FRICTION_MODEL] == 2.0:  # breakaway: Coulomb plus the Stribeck excess, per direction
            lim_pos = p[F_CPOS] + p[F_STRIBECK]
            lim_neg = p[F_CNEG] + p[F_STRIBECK]
        else:
            lim_pos = p[F_CPOS]
            lim_neg = p[F_CNEG]
        return min(max(f_other, -lim_neg), lim_pos)
    return kernels.sliding_friction(v, int(p[FRICTION_MODEL]), p[F_V], p[F_CPOS], p[F_CNEG], p[F_STRIBECK],
                                    p[V_STRIBECK])


@dataclass(frozen=True)
class CylinderPlantParams:
    mass_kg: float
    gravity_along_x_m_s2: float
    a_a_m2: float
    a_b_m2: float
    v_mid_a_m3: float
    v_mid_b_m3: float
    x_min_m: float
    x_max_m: float
    p_supply_pa: float
    p_atm_pa: float
    temperature_k: float
    gas_constant_j_kg_k: float
    polytropic_index: float
    discharge_coefficient: float
    heat_capacity_ratio: float
    friction_model: int  # 0: Eq. (2), 1: Eq. (1), ch. II
    viscous_n_s_m: float
    coulomb_pos_n: float
    coulomb_neg_n: float
    stribeck_n: float
    stribeck_velocity_m_s: float
    stick_velocity_m_s: float
    stop_stiffness_n_m: float
    stop_damping_n_s_m: float
    fixed_rod: bool

    def to_array(self) -> np.ndarray:
        c1, c2, cr = flow_constants(self.heat_capacity_ratio, self.gas_constant_j_kg_k)
        p = np.zeros(N_PARAM)
        p[MASS], p[G_X] = self.mass_kg, self.gravity_along_x_m_s2
        p[A_A], p[A_B], p[V_MID_A], p[V_MID_B] = self.a_a_m2, self.a_b_m2, self.v_mid_a_m3, self.v_mid_b_m3
        p[X_MIN], p[X_MAX] = self.x_min_m, self.x_max_m
        p[P_S], p[P_ATM], p[TEMP], p[R_GAS] = self.p_supply_pa, self.p_atm_pa, self.temperature_k, self.gas_constant_j_kg_k
        p[POLY], p[CF], p[K_HEAT], p[C1], p[C2], p[CR] = (self.polytropic_index, self.discharge_coefficient,
                                                           self.heat_capacity_ratio, c1, c2, cr)
        p[FRICTION_MODEL] = float(self.friction_model)
        p[F_V], p[F_CPOS], p[F_CNEG] = self.viscous_n_s_m, self.coulomb_pos_n, self.coulomb_neg_n
        p[F_STRIBECK] = self.stribeck_n
        p[V_STRIBECK] = self.stribeck_velocity_m_s if np.isfinite(self.stribeck_velocity_m_s) else 1.0
        p[V_STICK], p[STOP_K], p[STOP_B] = self.stick_velocity_m_s, self.stop_stiffness_n_m, self.stop_damping_n_s_m
        p[FIXED_ROD] = 1.0 if self.fixed_rod else 0.0
        p[V_MIN] = 1e-9  # keeps a chamber volume positive at a stop
        p[TAU_STICK] = 1e-3  # time constant that holds a stuck piston still
        return p


class CylinderPlant:
    """The plant as an object: state, parameters and RK4 scratch space."""

    def __init__(self, params: CylinderPlantParams, x0_m: float, p_a0_pa: float, p_b0_pa: float,
                 substeps: int):
        self.params = params
        self.p = params.to_array()
        self.substeps = int(substeps)
        self.s = np.zeros(N_STATE)
        self.s[X], self.s[P_A], self.s[P_B] = (0.0 if params.fixed_rod else x0_m), p_a0_pa, p_b0_pa
        self._scratch = [np.zeros(N_STATE) for _ in range(5)]

    def set_external_force(self, force_n: float) -> None:
        """A push on the rod from outside (a hand, a collision): the sim driver's fault injection."""
        self.p[F_EXTERNAL] = force_n

    def set_mass(self, mass_kg: float) -> None:
        """A payload change (ch. II §5: 1.05 kg -> 1.78 kg)."""
        self.p[MASS] = mass_kg

    def advance(self, area_a_m2: float, area_b_m2: float, dt_s: float) -> None:
        advance(self.s, self.p, area_a_m2, area_b_m2, dt_s, self.substeps, *self._scratch)

    def advance_for(self, area_a_m2: float, area_b_m2: float, dt_s: float, substeps: int) -> None:
        """Integrate over an arbitrary interval (the sim driver follows the wall clock)."""
        advance(self.s, self.p, area_a_m2, area_b_m2, dt_s, substeps, *self._scratch)

    def friction_n(self, area_a_m2: float, area_b_m2: float, dt_s: float) -> float:
        return friction_force(self.s, self.p, area_a_m2, area_b_m2, dt_s / self.substeps)

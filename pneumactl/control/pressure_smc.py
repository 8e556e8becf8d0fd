"""Pressure sliding-mode control of each chamber through its own 3-way valve (ch. III A1,
Eq. 43-50).

Per chamber, with e = P - P_d:
    s = e + 2 lambda int e + lambda^2 iint e                              Eq. (45)
    u = [P_d' - f - 2 lambda e - lambda^2 int e] / b - K sat(s / phi)      Eq. (49), f = -r P V'/V, b = r R T / V
    A = u / Psi(P_s, P) (u >= 0), u / Psi(P, P_atm) (u < 0)                Eq. (50), ch. II Eq. 6-10
and the area becomes volts through the valve's lookup (ch. II A1). The paper's sgn(s) is
`law = "paper"`; ours is its boundary layer sat(s / phi), which stops the valve chattering on
the sensor noise (as ch. II's force loop does, Eq. 16).

`pressure-smc` tracks a pressure reference in chamber a and holds chamber b at `p_b_d`;
`control.impedance` drives both chambers with it.
"""

from __future__ import annotations

import numpy as np

from .._jit import kernel, njit
from ..physics import kernels
from ..physics.orifice import flow_constants
from .base import CONTROL_SIG, KernelController, check_drives, pack, part

# the parameter block area_for_flow reads (hop_energetic's layout: only these slots are used)
from .hop_energetic import C1, C2, CR, K_HEAT, P_ATM, P_S, TEMP, area_for_flow
from .hop_energetic import N_PRM as N_FLOW
from .measurement import P_A, P_B, X_M, XDOT
from .references import evaluate, reference_params
from .smc_force import area_lookup

(LAMBDA, K_ROBUST, PHI, SIGN_LAW, POLY, R_GAS, A_A, A_B, V_MID_A, V_MID_B, CF_A, CF_B, VALVE_A, N_SMC) = range(
    N_FLOW, N_FLOW + 14)
# state per chamber: int e, iint e; then the previous P_d (for P_d')
S_IE_A, S_IIE_A, S_IE_B, S_IIE_B, S_PD_A, S_PD_B, S_SEEN, N_STATE = range(8)


@njit(cache=True)
def sat(z):
    return min(max(z, -1.0), 1.0)


@njit(cache=True)
def chamber_flow(p, p_d, pd_dot, v, vdot, ie, iie, prm):
    """(u [kg/s], s): Eq. (45)-(49), ch. III for one chamber."""
    lam, r = prm[LAMBDA], prm[POLY]
    e = p - p_d
    s = e + 2.0 * lam * ie + lam * lam * iie  # Eq. (45), ch. III
    f = -r * p * vdot / v  # Eq. (44)
    b = r * prm[R_GAS] * prm[TEMP] / v  # Eq. (44)
    switch = (1.0 if s > 0.0 else -1.0 if s < 0.0 else 0.0) if prm[SIGN_LAW] > 0.5 else sat(s / prm[PHI])
    u = (pd_dot - f - 2.0 * lam * e - lam * lam * ie) / b - prm[K_ROBUST] * switch  # Eq. (49), ch. III
    return u, s


@njit(cache=True)
def track_pressures(dt, x, xdot, pa, pb, pa_d, pb_d, prm, lut_ua, lut_aa, lut_ub, lut_ab, state, command, terms):
    """Both chambers on their set-points (Eq. 43-50); the integrals advance by dt."""
    v_a = prm[V_MID_A] + prm[A_A] * x
    v_b = prm[V_MID_B] - prm[A_B] * x
    if state[S_SEEN] > 0.5 and dt > 0.0:
        pa_dot, pb_dot = (pa_d - state[S_PD_A]) / dt, (pb_d - state[S_PD_B]) / dt
    else:
        pa_dot = pb_dot = 0.0
    state[S_PD_A], state[S_PD_B], state[S_SEEN] = pa_d, pb_d, 1.0
    u_a, s_a = chamber_flow(pa, pa_d, pa_dot, v_a, prm[A_A] * xdot, state[S_IE_A], state[S_IIE_A], prm)
    u_b, s_b = chamber_flow(pb, pb_d, pb_dot, v_b, -prm[A_B] * xdot, state[S_IE_B], state[S_IIE_B], prm)
    state[S_IIE_A] += dt * state[S_IE_A]
    state[S_IE_A] += dt * (pa - pa_d)
    state[S_IIE_B] += dt * state[S_IE_B]
    state[S_IE_B] += dt * (pb - pb_d)
    area_a = area_for_flow(u_a, pa, prm[CF_A], prm)  # Eq. (50), ch. III
    area_b = area_for_flow(u_b, pb, prm[CF_B], prm)
    area_a = min(max(area_a, lut_aa[0]), lut_aa[-1])
    area_b = min(max(area_b, lut_ab[0]), lut_ab[-1])
    i_a = int(prm[VALVE_A])
    command[i_a] = kernels.interp(area_a, lut_aa, lut_ua)
    command[1 - i_a] = kernels.interp(area_b, lut_ab, lut_ub)
    terms[0], terms[1], terms[2], terms[3] = pa_d, pb_d, s_a, s_b
    terms[4], terms[5], terms[6], terms[7] = u_a, u_b, command[i_a], command[1 - i_a]


PRESSURE_TERMS = ("p_ad_pa", "p_bd_pa", "s_a_pa", "s_b_pa", "mdot_a_kg_s", "mdot_b_kg_s")


@kernel(CONTROL_SIG)
def pressure_smc_kernel(t, dt, meas, prm, state, terms, command):
    p, ref = part(prm, 0), part(prm, 5)
    r = np.zeros(3)
    evaluate(ref, t, r)
    track_pressures(dt, meas[X_M], meas[XDOT], meas[P_A], meas[P_B], r[0], part(prm, 6)[0], p, part(prm, 1),
                    part(prm, 2), part(prm, 3), part(prm, 4), state, command, terms)


def smc_params(rig, *, lambda_: float, k_robust: float, phi_pa: float, law: str) -> np.ndarray:
    """The pressure loops' model of the rig: geometry, air, each 3-way valve's Cf, the gains."""
    from ..errors import UsageError

    if {vb.connection for vb in rig.valves} != {"3-way-a", "3-way-b"}:
        raise UsageError(f"rig {rig.name} has no 3-way valve per chamber (3-way-a and 3-way-b): the pressure loops of "
                         "ch. III A1 drive each chamber alone")
    c, air = rig.cylinder, rig.air
    valves = {vb.connection: vb.valve for vb in rig.valves}
    c1, c2, cr = flow_constants(air.heat_capacity_ratio, air.gas_constant_j_kg_k)
    p = np.zeros(N_SMC)
    p[K_HEAT], p[C1], p[C2], p[CR] = air.heat_capacity_ratio, c1, c2, cr
    p[P_S], p[P_ATM], p[TEMP] = air.p_supply_pa, air.p_atm_pa, air.temperature_k
    p[LAMBDA], p[K_ROBUST], p[PHI], p[SIGN_LAW] = lambda_, k_robust, phi_pa, 1.0 if law == "paper" else 0.0
    p[POLY], p[R_GAS] = air.polytropic_index, air.gas_constant_j_kg_k  # r of Eq. (43)
    p[A_A], p[A_B], p[V_MID_A], p[V_MID_B] = c.a_a_m2, c.a_b_m2, c.v_mid_a_m3, c.v_mid_b_m3
    p[CF_A], p[CF_B] = valves["3-way-a"].discharge_coefficient, valves["3-way-b"].discharge_coefficient
    p[VALVE_A] = [vb.connection for vb in rig.valves].index("3-way-a")
    return p


def lookups(rig) -> tuple[np.ndarray, ...]:
    valves = {vb.connection: vb.valve for vb in rig.valves}
    return (*area_lookup(valves["3-way-a"]), *area_lookup(valves["3-way-b"]))


class PressureSMC(KernelController):
    """Chamber a on a pressure reference, chamber b held, each through its 3-way valve."""

    name = "pressure-smc"

    def __init__(self, rig, *, lambda_: float, k_robust: float, phi_pa: float, p_b_d_pa: float, ref: dict,
                 law: str = "pneumactl"):
        check_drives(self.name, rig, valves=2, proportional=True)
        p = smc_params(rig, lambda_=lambda_, k_robust=k_robust, phi_pa=phi_pa, law=law)
        self._prm = pack(p, *lookups(rig), reference_params(ref["kind"], ref["offset"], ref["amplitude"],
                                                            ref["frequency"], ref.get("rate") or 0.0),
                         np.array([p_b_d_pa]))
        by_conn = {vb.connection: vb.command_field for vb in rig.valves}
        self.term_names = PRESSURE_TERMS + (by_conn["3-way-a"], by_conn["3-way-b"])
        self.log_channels = {
            "/controller/reference": ("p_ad_pa", "p_bd_pa"),
            "/controller/command": (*(vb.command_field for vb in rig.valves), "mdot_a_kg_s", "mdot_b_kg_s"),
            "/controller/estimate": ("s_a_pa", "s_b_pa"),
        }
        self.terms = np.zeros(len(PRESSURE_TERMS) + 2)
        self._state = np.zeros(N_STATE)
        self._command = np.zeros(2)
        self._kernel = pressure_smc_kernel
        self.settings = dict(lambda_=lambda_, k_robust=k_robust, phi_pa=phi_pa, p_b_d_pa=p_b_d_pa, law=law)
        self.t_s = 0.0

    def reset(self) -> None:
        super().reset()
        self._state[:] = 0.0


# --- the law's declaration (control/spec.py) ----------------------------------------------------
from ..rig.schema import N, Section, non_negative, positive  # noqa: E402
from .spec import LAW_SETTING, ControllerSpec  # noqa: E402

# ch. III A1's pressure loops: lambda of Eq. (45) [1/s], K of Eq. (49) [kg/s], the boundary layer phi of sat(s/phi)
PRESSURE_LOOP_SETTINGS = (N("lambda", check=lambda v: v > 0, check_text="a positive"),
                          non_negative("k_robust", "mass_flow"), positive("phi", "pressure"))


def _build(rig, s, ref: dict, scenario=None):
    return PressureSMC(rig, lambda_=s.lambda_, k_robust=s.k_robust, phi_pa=s.phi, p_b_d_pa=s.p_b_d,
                       ref=ref, law=s.law or "pneumactl")


SPEC = ControllerSpec(
    "pressure-smc", "sliding-mode pressure tracking of each chamber through its own 3-way valve: chamber a on the "
    "reference, b held (ch. III A1, Eq. 43-50)", "pressure",
    Section((*PRESSURE_LOOP_SETTINGS, positive("p_b_d", "pressure"), LAW_SETTING)), _build,
    default_scenario="pressure-10hz")

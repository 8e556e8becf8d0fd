"""Passivity-based impact and force control (ch. III §3-4, Eq. 23, 39, 42).

The valve spool is driven by the actuation force the chamber pressures make (Eq. 11, no load
cell), so that the actuator and valve together are passive with respect to the supply rate
s(x_v, F_a) = -x_v F_a (Lemma 3) and meet any passive environment -- an unknown stiff wall --
stably:

    x_v' = -k0 (F_a - F_d) - k_d x_v        Eq. (42), ch. III (k_d = 0: Eq. 39, the Fig. 3-8 law)

x_v is the spool's displacement from the null, taken as the control voltage's offset from the
valve's null ("a five volt input to the valve corresponds to zero mass flow rate", ch. III §4),
so the command is u = u_null + x_v. F_d carries a constant Coulomb friction compensation, as in
§4 ("driven by an input of F_d plus a constant coulomb friction compensation").
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel
from ..physics import kernels
from ..physics.orifice import flow_constants
from .base import CONTROL_SIG, KernelController, check_drives
from .measurement import F_A

K0, KD, F_D, F_COULOMB, U_NULL, XV_MIN, XV_MAX, N_PRM = range(8)
X_V, N_STATE = 0, 1
PASSIVE_TERMS = ("f_d_n", "x_v_v", "supply_rate_v_n", "u_v")


@kernel(CONTROL_SIG)
def passive_force_kernel(t, dt, meas, prm, state, terms, command):
    f_a = meas[F_A]  # Eq. (11), ch. III: from the chamber pressures
    x_v = state[X_V]
    xv_rate = -prm[K0] * (f_a - (prm[F_D] + prm[F_COULOMB])) - prm[KD] * x_v  # Eq. (42), ch. III
    # the spool stops at its ends: x_v is held inside them (no wind-up beyond what the valve can open)
    x_v = min(max(x_v + dt * xv_rate, prm[XV_MIN]), prm[XV_MAX])
    state[X_V] = x_v
    command[0] = prm[U_NULL] + x_v
    terms[0], terms[1], terms[2], terms[3] = prm[F_D], x_v, -x_v * f_a, command[0]  # s = -x_v F_a, Lemma 1


def valve_flow_gain(rig) -> float:
    """C1 of Eq. (17), ch. III [kg/(s V)]: the choked mass flow per volt of spool offset, into a
    chamber at 1.5 bar from the supply, from the valve's area map and Cf (ch. II Eq. 6-9)."""
    valve, air = rig.valves[0].valve, rig.air
    c1, c2, cr = flow_constants(air.heat_capacity_ratio, air.gas_constant_j_kg_k)
    psi = kernels.psi(air.p_supply_pa, 1.5e5, valve.discharge_coefficient, air.temperature_k,
                      air.heat_capacity_ratio, c1, c2, cr)
    null = valve.null_voltage_v
    span = min(1.0, valve.max_voltage_v - null)
    return float(psi * (float(valve.area(null + span)) - float(valve.area(null + 0.5 * span))) / (0.5 * span))


def pseudo_stiffness_k1(rig) -> float:
    """k1 of Eq. (22), ch. III at mid-stroke [N/(s V)]: (R T A_a / V_a + R T A_b / V_b) r C1."""
    c, air = rig.cylinder, rig.air
    rt = air.gas_constant_j_kg_k * air.temperature_k
    return (rt * c.a_a_m2 / c.v_mid_a_m3 + rt * c.a_b_m2 / c.v_mid_b_m3) * air.polytropic_index * valve_flow_gain(rig)


class PassiveForce(KernelController):
    """F_d at the wall with a passive valve-actuator loop, one 4-way proportional valve."""

    name = "passive-force"

    def __init__(self, rig, *, k0: float, k_d: float, f_d_n: float, coulomb_compensation_n: float):
        check_drives(self.name, rig, valves=1, connection="4-way", proportional=True)
        v = rig.valves[0].valve
        p = np.zeros(N_PRM)
        p[K0], p[KD], p[F_D], p[F_COULOMB] = k0, k_d, f_d_n, coulomb_compensation_n
        p[U_NULL], p[XV_MIN], p[XV_MAX] = v.null_voltage_v, v.min_voltage_v - v.null_voltage_v, v.max_voltage_v - v.null_voltage_v
        self._prm = p
        self.term_names = PASSIVE_TERMS[:3] + (rig.valves[0].command_field,)
        self.log_channels = {
            "/controller/reference": ("f_d_n",),
            "/controller/command": (rig.valves[0].command_field, "x_v_v"),
            "/controller/estimate": ("supply_rate_v_n",),
        }
        self.terms = np.zeros(len(PASSIVE_TERMS))
        self._state = np.zeros(N_STATE)
        self._command = np.zeros(1)
        self._kernel = passive_force_kernel
        # Lemma 3's k1 (Eq. 22), for the passivity report (analyze/contact.py); with x_v in volts
        self.settings = dict(k0=k0, k_d=k_d, f_d_n=f_d_n, coulomb_compensation_n=coulomb_compensation_n,
                             k1_n_s_v=pseudo_stiffness_k1(rig))

    def reset(self) -> None:
        super().reset()
        self._state[:] = 0.0  # the spool at its null


# --- the law's declaration (control/spec.py) ----------------------------------------------------
from ..rig.schema import N, Q, Section  # noqa: E402
from .spec import ControllerSpec, refuse  # noqa: E402


def _build(rig, s, ref: dict, scenario=None):
    # the most the cylinder can push: supply on a, atmosphere on b (Eq. 23's F_a), and the rig's force limit
    c = rig.cylinder
    reach = min(rig.air.p_supply_pa * c.a_a_m2 - rig.air.p_atm_pa * (c.a_b_m2 + c.a_r_m2),
                rig.limits.f_max_n if rig.limits.f_max_n is not None else math.inf)
    if abs(s.f_d) > reach:
        refuse(f"controller.f_d = {s.f_d:g} N: beyond what rig {rig.name} can press with "
               f"({reach:.0f} N: the supply on chamber a, or the force limit)")
    return PassiveForce(rig, k0=s.k0, k_d=s.k_d, f_d_n=s.f_d, coulomb_compensation_n=s.coulomb_compensation)


SPEC = ControllerSpec(
    "passive-force", "passivity-based impact and force control: x_v' = -k0 (F_a - F_d) - k_d x_v, F_a from the "
    "pressures (ch. III, Eq. 23, 39, 42)", None,
    Section((
        N("k0", check=lambda v: v > 0, check_text="a positive"),  # [V/(N s)], Eq. (39)
        N("k_d", check=lambda v: v >= 0, check_text="a non-negative"),  # [1/s], Eq. (42); 0: the Fig. 3-8 law
        Q("f_d", "force"),  # the desired contact force
        Q("coulomb_compensation", "force"),  # ch. III §4: "a constant coulomb friction compensation"
    )), _build, default_scenario="impact-40n-damped", presses_on_a_wall=True)

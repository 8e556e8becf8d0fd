"""Impedance control without a load cell (ch. III A2, Eq. 51-57), over the chamber pressure
loops of ch. III A1 (`control.pressure_smc`).

The desired actuation force makes the cylinder's equation of motion (Eq. 51) the target
impedance m (x'' - x_d'') + b (x' - x_d') + k (x - x_d) = F_e (Eq. 52):

    F_d = (M~ - m) x'' + (B~ - b) x' - k (x - x_d) + m x_d'' + b x_d' + F_f~      Eq. (53)

with x'' the rig's low-bandwidth (filtered) acceleration, M~, B~ the rig's mass and viscous
friction, F_f~ its Coulomb friction in the direction of x_d' (of x' when x_d is at rest and the
slide moves faster than 5 mm/s; none at rest: the paper does not say which way F_f~ acts). At a
constant pressure sum P_sum (Eq. 55, the actuator's open-loop compliance), the chamber set-points
are
    P_ad = (F_d + P_sum A_b + P_atm A_r) / (A_a + A_b),  P_bd = P_sum - P_ad       Eq. (57)

On a vertical axis F_d carries the weight M~ g too (Eq. 51 with gravity; ch. III's rig is
horizontal, where it is zero). For identification data (`identify-excitation-hopper`) P_sum may
step through a staircase (`p_sum_swing_kpa`, `p_sum_slot_s`; off by default, where Eq. 55's sum is
constant): both chambers charge and discharge together and rest at several pressures while the
force, and so the motion, stays what F_d asks.
"""

from __future__ import annotations

import numpy as np

from .._jit import kernel
from .base import CONTROL_SIG, KernelController, check_drives, pack, part
from .measurement import P_A, P_B, X_M, XDDOT, XDOT
from .pressure_smc import N_STATE, PRESSURE_TERMS, lookups, smc_params, track_pressures
from .references import evaluate, reference_params

(M_T, B_T, K_T, M_EST, B_EST, FC_EST, P_SUM, A_AA, A_BB, A_R, P_ATM_, W_EST, P_SUM_SWING, P_SUM_SLOT,
 N_IMP) = range(15)
# the P_sum staircase's levels, in units of the swing, one per slot: every level is met from above and below
P_SUM_LEVELS = (-1.0, 1.0 / 3.0, -1.0 / 3.0, 1.0)
# ... reached on a ramp over this part of a slot: both chambers' loops follow it together, where a step
# had one chamber lead the other and the force on the hopper's foot nearly lift it (0.8 N left of 5.8)
P_SUM_RAMP_FRACTION = 0.1
IMPEDANCE_TERMS = ("x_d_m", "xdot_d_m_s", "f_d_n") + PRESSURE_TERMS
REST_SPEED_M_S = 0.005


@kernel(CONTROL_SIG)
def impedance_kernel(t, dt, meas, prm, state, terms, command):
    imp, ref = part(prm, 5), part(prm, 6)
    r = np.zeros(3)
    evaluate(ref, t, r)
    x, xdot, xddot = meas[X_M], meas[XDOT], meas[XDDOT]
    # F_f~ in the direction of x_d'; with x_d at rest, of x' beyond 5 mm/s (at rest the measured x' is noise, and
    # a Coulomb term flipping on it makes the force chatter against the wall)
    direction = r[1] if r[1] != 0.0 else (xdot if abs(xdot) > REST_SPEED_M_S else 0.0)
    f_f = imp[FC_EST] * (1.0 if direction > 0.0 else -1.0 if direction < 0.0 else 0.0)
    f_d = ((imp[M_EST] - imp[M_T]) * xddot + (imp[B_EST] - imp[B_T]) * xdot - imp[K_T] * (x - r[0])
           + imp[M_T] * r[2] + imp[B_T] * r[1] + f_f + imp[W_EST])  # Eq. (53), ch. III; + M~ g on a vertical axis
    p_sum = imp[P_SUM]
    if imp[P_SUM_SLOT] > 0.0:  # (identification data: the sum's staircase; Eq. 55 holds it constant)
        slot = int(t / imp[P_SUM_SLOT])
        ramp = min((t - slot * imp[P_SUM_SLOT]) / (P_SUM_RAMP_FRACTION * imp[P_SUM_SLOT]), 1.0)
        level = P_SUM_LEVELS[(slot - 1) % 4] + ramp * (P_SUM_LEVELS[slot % 4] - P_SUM_LEVELS[(slot - 1) % 4])
        p_sum += imp[P_SUM_SWING] * (level if slot > 0 else P_SUM_LEVELS[0])
    p_ad = (f_d + p_sum * imp[A_BB] + imp[P_ATM_] * imp[A_R]) / (imp[A_AA] + imp[A_BB])  # Eq. (57)
    p_bd = p_sum - p_ad  # Eq. (55), (57)
    track_pressures(dt, x, xdot, meas[P_A], meas[P_B], p_ad, p_bd, part(prm, 0), part(prm, 1), part(prm, 2),
                    part(prm, 3), part(prm, 4), state, command, terms[3:])
    terms[0], terms[1], terms[2] = r[0], r[1], f_d


class Impedance(KernelController):
    """Target m, b, k at a constant pressure sum, each chamber through its own 3-way valve."""

    name = "impedance"

    def __init__(self, rig, *, m_kg: float, b_n_s_m: float, k_n_m: float, p_sum_pa: float, lambda_: float,
                 k_robust: float, phi_pa: float, ref: dict, law: str = "pneumactl", p_sum_swing_pa: float = 0.0,
                 p_sum_slot_s: float = 0.0):
        check_drives(self.name, rig, valves=2, proportional=True)
        smc = smc_params(rig, lambda_=lambda_, k_robust=k_robust, phi_pa=phi_pa, law=law)
        c, fr = rig.cylinder, rig.friction
        imp = np.zeros(N_IMP)
        imp[M_T], imp[B_T], imp[K_T] = m_kg, b_n_s_m, k_n_m
        imp[M_EST] = rig.load.total_mass_kg  # M~ of Eq. (53): the rig's moving mass
        imp[B_EST] = fr.viscous_n_s_m if fr.model != "none" else 0.0  # B~
        imp[FC_EST] = 0.5 * (fr.coulomb_pos_n + fr.coulomb_neg_n) if fr.model != "none" else 0.0  # F_f~
        # the weight along x (0 on ch. III's horizontal rig): Eq. (51) on a vertical axis has -M g, which F_d carries
        imp[W_EST] = -rig.load.total_mass_kg * rig.gravity_along_x_m_s2
        imp[P_SUM_SWING] = p_sum_swing_pa
        imp[P_SUM_SLOT] = p_sum_slot_s if p_sum_swing_pa > 0.0 else 0.0  # (0: Eq. 55's constant sum, no staircase)
        imp[P_SUM], imp[A_AA], imp[A_BB], imp[A_R], imp[P_ATM_] = p_sum_pa, c.a_a_m2, c.a_b_m2, c.a_r_m2, rig.air.p_atm_pa
        self._prm = pack(smc, *lookups(rig), imp, reference_params(ref["kind"], ref["offset"], ref["amplitude"],
                                                                   ref["frequency"], ref.get("rate") or 0.0))
        by_conn = {vb.connection: vb.command_field for vb in rig.valves}
        self.term_names = IMPEDANCE_TERMS + (by_conn["3-way-a"], by_conn["3-way-b"])
        self.log_channels = {
            "/controller/reference": ("x_d_m", "xdot_d_m_s", "f_d_n", "p_ad_pa", "p_bd_pa"),
            "/controller/command": (*(vb.command_field for vb in rig.valves), "mdot_a_kg_s", "mdot_b_kg_s"),
            "/controller/estimate": ("s_a_pa", "s_b_pa"),
        }
        self.terms = np.zeros(len(self.term_names))
        self._state = np.zeros(N_STATE)
        self._command = np.zeros(2)
        self._kernel = impedance_kernel
        self.settings = dict(m_kg=m_kg, b_n_s_m=b_n_s_m, k_n_m=k_n_m, p_sum_pa=p_sum_pa, lambda_=lambda_,
                             k_robust=k_robust, phi_pa=phi_pa, law=law, m_estimate_kg=float(imp[M_EST]),
                             b_estimate_n_s_m=float(imp[B_EST]), coulomb_estimate_n=float(imp[FC_EST]),
                             weight_estimate_n=float(imp[W_EST]), p_sum_swing_pa=p_sum_swing_pa,
                             p_sum_slot_s=float(imp[P_SUM_SLOT]))
        self.t_s = 0.0

    def reset(self) -> None:
        super().reset()
        self._state[:] = 0.0


# --- the law's declaration (control/spec.py) ----------------------------------------------------
from ..rig.schema import Section, non_negative, positive  # noqa: E402
from .pressure_smc import PRESSURE_LOOP_SETTINGS  # noqa: E402
from .spec import LAW_SETTING, ControllerSpec, chamber_pressure_in_reach, refuse  # noqa: E402


def _build(rig, s, ref: dict, scenario=None):
    if s.k <= 0 and ref.get("quantity") == "position":
        refuse("controller.k = 0: nothing pulls the rod back to x_d (Eq. 52: k (x - x_d)); give a positive "
               "target stiffness")
    # Eq. 55: P_ad + P_bd = P_sum, each set-point a chamber pressure the valves can make
    swing = s.p_sum_swing or 0.0
    if swing > 0 and not s.p_sum_slot:
        refuse("controller.p_sum_swing_kpa without controller.p_sum_slot_s: say how long each level of P_sum is held")
    for bound in (-swing, swing):
        chamber_pressure_in_reach(rig, "p_sum", s.p_sum + bound, 2 * rig.air.p_atm_pa, 2 * rig.air.p_supply_pa,
                                  " (the sum of both chambers' set-points" + (", with its swing)" if swing else ")"))
    return Impedance(rig, m_kg=s.m, b_n_s_m=s.b, k_n_m=s.k, p_sum_pa=s.p_sum, lambda_=s.lambda_,
                     k_robust=s.k_robust, phi_pa=s.phi, ref=ref, law=s.law or "pneumactl", p_sum_swing_pa=swing,
                     p_sum_slot_s=s.p_sum_slot or 0.0)


SPEC = ControllerSpec(
    "impedance", "impedance control without a load cell over the pressure loops: F_d of Eq. 53, set-points of "
    "Eq. 57 at a constant P_sum (ch. III A2, Eq. 51-57)", "position",
    Section((positive("m", "mass"), non_negative("b", "damping"), non_negative("k", "stiffness"),
             positive("p_sum", "pressure"), *PRESSURE_LOOP_SETTINGS, LAW_SETTING,
             non_negative("p_sum_swing", "pressure", required=False), positive("p_sum_slot", "time", required=False))),
    _build,
    default_scenario="impedance-sine-1.5hz", tracks_pressures=True)

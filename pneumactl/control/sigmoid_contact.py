"""Contact without force feedback: a sigmoid velocity toward the estimated contact, ch. II A2
(Eq. 37-38), over the ch. II sliding-mode force loop (Eq. 11-16).

    x_d' = C1 / (1 + exp(-(|x - x_c| - C2) / C3)) + C4             Eq. (37), ch. II (x_c: the estimated contact)
    F_d  = M x'' + B x' + F_f - b (x' - x_d') (+ gravity compensation) Eq. (38), ch. II

Far from the estimated contact the slide runs at C1 + C4; close to it the sigmoid is flat at C4.
At contact x' = x'' = 0, so F_d = F_f + b x_d' and the wall takes F_e = b C4 (ch. II A2): a
contact force set by C4 and b, nearly independent of the wall's stiffness and of where it really
is. M, B, F_f are the rig's mass, viscous and Coulomb friction; x'' is the rig's filtered
acceleration. The approach is toward +x (the wall ahead of the slide).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel, njit
from ..physics import kernels
from .base import CONTROL_SIG, KernelController, check_drives, pack, part
from .measurement import F_A, P_A, P_B, X_M, XDDOT, XDOT
from .smc_force import force_loop_params, smc_area, valve_lookup

(C1_, C2_, C3_, C4_, B_T, X_C, M_EST, B_EST, FC_EST, F_GRAV, N_PRM) = range(11)
SIGMOID_TERMS = ("xdot_d_m_s", "f_d_n", "s_n", "a_v_m2")


@njit(cache=True)
def sigmoid_velocity(x, prm):
    """Eq. (37), ch. II (SI: C1, C4 in m/s, C2, C3 in m)."""
    return prm[C1_] / (1.0 + math.exp(-(abs(x - prm[X_C]) - prm[C2_]) / prm[C3_])) + prm[C4_]


@kernel(CONTROL_SIG)
def sigmoid_contact_kernel(t, dt, meas, prm, state, terms, command):
    force, sp, lut_u, lut_a = part(prm, 0), part(prm, 1), part(prm, 2), part(prm, 3)
    x, xdot, xddot = meas[X_M], meas[XDOT], meas[XDDOT]
    xdot_d = sigmoid_velocity(x, sp)
    f_d = (sp[M_EST] * xddot + sp[B_EST] * xdot + sp[FC_EST] - sp[B_T] * (xdot - xdot_d)
           + sp[F_GRAV])  # Eq. (38), ch. II, with gravity compensation
    area, s, u_eq = smc_area(meas[F_A], f_d, 0.0, x, xdot, meas[P_A], meas[P_B], force)  # Eq. (15)-(16), ch. II
    command[0] = kernels.interp(area, lut_a, lut_u)
    terms[0], terms[1], terms[2], terms[3], terms[4] = xdot_d, f_d, s, area, command[0]


class SigmoidContact(KernelController):
    """Approach at the sigmoid velocity and press with b C4, one 4-way proportional valve."""

    name = "sigmoid-contact"

    def __init__(self, rig, *, c1_m_s: float, c2_m: float, c3_m: float, c4_m_s: float, b_n_s_m: float,
                 x_contact_m: float, kappa_m2: float, phi_n: float):
        check_drives(self.name, rig, valves=1, connection="4-way", proportional=True)
        fr = rig.friction
        sp = np.zeros(N_PRM)
        sp[C1_], sp[C2_], sp[C3_], sp[C4_], sp[B_T], sp[X_C] = c1_m_s, c2_m, c3_m, c4_m_s, b_n_s_m, x_contact_m
        sp[M_EST] = rig.load.total_mass_kg  # M of Eq. (38)
        sp[B_EST] = fr.viscous_n_s_m if fr.model != "none" else 0.0  # B
        sp[FC_EST] = fr.coulomb_pos_n if fr.model != "none" else 0.0  # F_f, in the approach direction (+x)
        up = {"vertical-up": 1.0, "vertical-down": -1.0}.get(rig.orientation, 0.0)
        sp[F_GRAV] = up * rig.load.total_mass_kg * rig.gravity_m_s2  # the weight, when +x is against gravity
        lut_u, lut_a = valve_lookup(rig)
        self._prm = pack(force_loop_params(rig, kappa_m2, phi_n), sp, lut_u, lut_a)
        field = rig.valves[0].command_field
        self.term_names = SIGMOID_TERMS + (field,)
        self.log_channels = {
            "/controller/reference": ("xdot_d_m_s", "f_d_n"),
            "/controller/command": (field, "a_v_m2"),
            "/controller/estimate": ("s_n",),
        }
        self.terms = np.zeros(len(self.term_names))
        self._state = np.zeros(1)
        self._command = np.zeros(1)
        self._kernel = sigmoid_contact_kernel
        self.settings = dict(c1_m_s=c1_m_s, c2_m=c2_m, c3_m=c3_m, c4_m_s=c4_m_s, b_n_s_m=b_n_s_m,
                             x_contact_m=x_contact_m, kappa_m2=kappa_m2, phi_n=phi_n,
                             expected_contact_force_n=b_n_s_m * c4_m_s)
        self.t_s = 0.0


# --- the law's declaration (control/spec.py) ----------------------------------------------------
from ..rig.schema import Q, Section, positive  # noqa: E402
from .smc_force import FORCE_LOOP_SETTINGS  # noqa: E402
from .spec import ControllerSpec  # noqa: E402


def _build(rig, s, ref: dict, scenario=None):
    return SigmoidContact(rig, c1_m_s=s.c1, c2_m=s.c2, c3_m=s.c3, c4_m_s=s.c4, b_n_s_m=s.b, x_contact_m=s.x_contact,
                          kappa_m2=s.kappa, phi_n=s.phi)


SPEC = ControllerSpec(
    "sigmoid-contact", "contact without force feedback: a sigmoid velocity toward the estimated contact (Eq. 37), "
    "F_d of Eq. 38 over the ch. II force loop; the wall gets b C4 (ch. II A2)", None,
    Section((positive("c1", "velocity"), positive("c2", "length"), positive("c3", "length"),
             positive("c4", "velocity"), positive("b", "damping"), Q("x_contact", "length"), *FORCE_LOOP_SETTINGS)),
    _build, default_scenario="contact-sigmoid-90n", presses_on_a_wall=True)

"""Intuitive teaching of a contact task on the 2-DOF manipulator (ch. II A3, Fig. 2-15).

"In the teaching mode, the load cell information is recorded and amplified (x2) so that it can be
used as the input to the actuator force controller along Z direction. Simultaneously, the X
direction works in friction cancellation mode, so that it can freely slide" (ch. II A3). Both
axes run the ch. II sliding-mode force loop (Eq. 11-16) on their own valve:

    X:  F_d,x = F_c~ sgn(x') + B~ x'          (friction cancellation; sgn is 0 below 5 mm/s)
    Z:  F_d,z = 2 F_z + m_z g                  (the load cell amplified x2, and the Z slide's weight)

The teach run's log is the recording: x_m and the load cell's f_z_n in /rig/state.
"""

from __future__ import annotations

import numpy as np

from .._jit import kernel
from ..physics import kernels
from .base import CONTROL_SIG, KernelController, check_drives, pack, part
from .measurement import F_A, MEAS_FIELDS, P_A, P_B, SECOND_AXIS_FIELDS, X_M, XDOT
from .smc_force import A_A, A_B, A_MAX, CF, P_ATM, V_MID_A, V_MID_B, area_lookup, force_loop_params, smc_area

REST_SPEED_M_S = 0.005  # below this the measured x' is noise: no Coulomb term
(FC_X, B_X, GAIN_Z, W_Z, Z_M, ZDOT, P_C, P_D, F_Z, I_X, N_PRM) = range(11)
TEACH_TERMS = ("f_dx_n", "f_dz_n", "s_x_n", "s_z_n", "f_az_n")


@kernel(CONTROL_SIG)
def teach_kernel(t, dt, meas, prm, state, terms, command):
    fx, fz, sp = part(prm, 0), part(prm, 1), part(prm, 2)
    lut_ux, lut_ax, lut_uz, lut_az = part(prm, 3), part(prm, 4), part(prm, 5), part(prm, 6)
    xdot = meas[XDOT]
    sgn = (1.0 if xdot > 0.0 else -1.0) if abs(xdot) > REST_SPEED_M_S else 0.0
    f_dx = sp[FC_X] * sgn + sp[B_X] * xdot  # friction cancellation (ch. II A3)
    area_x, s_x, _ = smc_area(meas[F_A], f_dx, 0.0, meas[X_M], xdot, meas[P_A], meas[P_B], fx)  # Eq. (15)-(16)
    iz, izd, ipc, ipd, ifz = int(sp[Z_M]), int(sp[ZDOT]), int(sp[P_C]), int(sp[P_D]), int(sp[F_Z])
    pc, pd = meas[ipc], meas[ipd]
    f_az = pc * fz[A_A] - pd * fz[A_B] - fz[P_ATM] * (fz[A_A] - fz[A_B])  # Eq. (3), ch. II on the Z axis
    f_dz = sp[GAIN_Z] * meas[ifz] + sp[W_Z]  # the load cell amplified x2, and the slide's weight (ch. II A3)
    area_z, s_z, _ = smc_area(f_az, f_dz, 0.0, meas[iz], meas[izd], pc, pd, fz)
    i_x = int(sp[I_X])
    command[i_x] = kernels.interp(area_x, lut_ax, lut_ux)
    command[1 - i_x] = kernels.interp(area_z, lut_az, lut_uz)
    terms[0], terms[1], terms[2], terms[3], terms[4] = f_dx, f_dz, s_x, s_z, f_az
    terms[5], terms[6] = command[i_x], command[1 - i_x]


def z_force_loop_params(rig, kappa_m2: float, phi_n: float) -> np.ndarray:
    """The ch. II force loop's model of the Z axis: its cylinder and its valve."""
    zc = rig.axis_z.cylinder
    valve = next(vb.valve for vb in rig.valves if vb.axis == "z")
    p = force_loop_params(rig, kappa_m2, phi_n)
    p[A_A], p[A_B], p[V_MID_A], p[V_MID_B] = zc.a_a_m2, zc.a_b_m2, zc.v_mid_a_m3, zc.v_mid_b_m3
    p[CF], p[A_MAX] = valve.discharge_coefficient, valve.max_area_m2
    return p


class Teach(KernelController):
    """Teach mode: X friction cancellation, Z force = 2 x the load cell (+ its weight)."""

    name = "teach"

    def __init__(self, rig, *, kappa_m2: float, phi_n: float, z_gain: float = 2.0):
        from ..errors import UsageError

        check_drives(self.name, rig, valves=2, connection="4-way", proportional=True, plants=("arm",))
        axes = [vb.axis for vb in rig.valves]
        if sorted(axes) != ["x", "z"]:
            raise UsageError(f"controller {self.name} cannot drive rig {rig.name}: it needs one valve per axis (x, z)")
        fr, z_axis = rig.friction, rig.axis_z
        base = len(MEAS_FIELDS)
        sp = np.zeros(N_PRM)
        sp[FC_X] = 0.5 * (fr.coulomb_pos_n + fr.coulomb_neg_n) if fr.model != "none" else 0.0
        sp[B_X] = fr.viscous_n_s_m if fr.model != "none" else 0.0
        sp[GAIN_Z], sp[W_Z] = z_gain, z_axis.moving_mass_kg * (rig.gravity_m_s2 or 9.81)
        sp[Z_M], sp[ZDOT] = base + SECOND_AXIS_FIELDS.index("z_m"), base + SECOND_AXIS_FIELDS.index("zdot_m_s")
        sp[P_C], sp[P_D] = base + SECOND_AXIS_FIELDS.index("p_c_pa"), base + SECOND_AXIS_FIELDS.index("p_d_pa")
        sp[F_Z], sp[I_X] = base + SECOND_AXIS_FIELDS.index("f_z_n"), axes.index("x")
        vx = next(vb for vb in rig.valves if vb.axis == "x")
        vz = next(vb for vb in rig.valves if vb.axis == "z")
        self._prm = pack(force_loop_params(rig, kappa_m2, phi_n), z_force_loop_params(rig, kappa_m2, phi_n), sp,
                         *area_lookup(vx.valve), *area_lookup(vz.valve))
        self.term_names = TEACH_TERMS + (vx.command_field, vz.command_field)
        self.log_channels = {
            "/controller/reference": ("f_dx_n", "f_dz_n"),
            "/controller/command": (vx.command_field, vz.command_field),
            "/controller/estimate": ("s_x_n", "s_z_n", "f_az_n"),
        }
        self.terms = np.zeros(len(self.term_names))
        self._state = np.zeros(1)
        self._command = np.zeros(2)
        self._kernel = teach_kernel
        self.settings = dict(kappa_m2=kappa_m2, phi_n=phi_n, z_gain=z_gain, coulomb_x_n=float(sp[FC_X]),
                             viscous_x_n_s_m=float(sp[B_X]), z_weight_n=float(sp[W_Z]))
        self.t_s = 0.0


# --- the law's declaration (control/spec.py) ----------------------------------------------------
from ..rig.schema import N, Section  # noqa: E402
from .smc_force import FORCE_LOOP_SETTINGS  # noqa: E402
from .spec import ControllerSpec  # noqa: E402


def _build(rig, s, ref: dict, scenario=None):
    return Teach(rig, kappa_m2=s.kappa, phi_n=s.phi, z_gain=2.0 if s.z_gain is None else s.z_gain)


SPEC = ControllerSpec(
    "teach", "teach mode on the 2-DOF arm: X cancels its friction and follows the hand, Z's force is twice the "
    "load cell (ch. II A3); the run's log is the recording", None,
    Section((*FORCE_LOOP_SETTINGS, N("z_gain", required=False, check=lambda v: v >= 0, check_text="a non-negative"))),
    _build, default_scenario="teach-peg")

"""Playback of a taught contact task on the 2-DOF manipulator (ch. II A3, Fig. 2-16).

"In the playback mode, the X direction position and Z direction force are carried out
simultaneously to replay the constrained motion recorded in the teaching mode" (ch. II A3):

    X:  the MRAC position loop of ch. II (Eq. 18-34) on the taught x(t), over its force loop
    Z:  the ch. II sliding-mode force loop (Eq. 11-16) on the taught Z force F_z(t)

The recording is the teach run's own log (`teach --scenario ...` writes it): x_m and the load
cell's f_z_n from /rig/state, the Z set-point f_dz_n = 2 f_z + m_z g from /controller/reference,
all measured, none of it plant truth. Which Z force is replayed is a setting:

    law = "paper":      F_z(t) = f_dz(t)           the input the Z force loop had when taught
    law = "pneumactl":  F_z(t) = f_dz(t) + f_z(t)  ... plus the operator's own push, which moved the
                                                   slide too (the load cell joins the handle to it):
                                                   the surface gets the force it got when taught

Both are low-passed without lag (`recording_cutoff_hz`) so their derivatives, which the loops
feed forward (x_d', x_d'' of Eq. 18; dF_d/dt of Eq. 15), are not the sensors' noise.
"""

from __future__ import annotations

import json
import math

import numpy as np

from .._jit import kernel
from ..errors import BadInputFile, UsageError
from ..physics import kernels
from .base import CONTROL_SIG, KernelController, check_drives, pack, part
from .measurement import MEAS_FIELDS, SECOND_AXIS_FIELDS
from .mrac import MRAC_TERMS, N_MRAC_STATE, mrac_step, outer_loop_params, start_estimates
from .references import evaluate, table_params
from .smc_force import A_A, A_B, P_ATM, area_lookup, force_loop_params, smc_area
from .teach import z_force_loop_params

(Z_M, ZDOT, P_C, P_D, I_X, N_PRM) = range(6)
Z_TERMS = ("f_dz_n", "fdot_dz_n_s", "s_z_n", "f_az_n", "f_push_taught_n")
N_X_TERMS = len(MRAC_TERMS)
RECORDED = {"/rig/state": ("t_s", "x_m", "f_z_n"), "/controller/reference": ("t_s", "f_dz_n")}


@kernel(CONTROL_SIG)
def playback_kernel(t, dt, meas, prm, state, terms, command):
    mrac, fx, x_ref, lut_ux, lut_ax = part(prm, 0), part(prm, 1), part(prm, 2), part(prm, 3), part(prm, 4)
    fz, z_ref, lut_uz, lut_az, sp = part(prm, 5), part(prm, 6), part(prm, 7), part(prm, 8), part(prm, 9)
    push_ref = part(prm, 10)
    # X: the ch. II MRAC position loop on the taught position (Eq. 18-34)
    u_x = mrac_step(t, dt, meas, mrac, fx, x_ref, state[:N_MRAC_STATE], lut_ux, lut_ax, terms[:N_X_TERMS],
                    state[N_MRAC_STATE:N_MRAC_STATE + 3])
    # Z: the ch. II force loop on the taught force, its derivative fed forward (Eq. 15)
    zr = state[N_MRAC_STATE + 3:N_MRAC_STATE + 6]
    evaluate(z_ref, t, zr)
    iz, izd, ipc, ipd = int(sp[Z_M]), int(sp[ZDOT]), int(sp[P_C]), int(sp[P_D])
    pc, pd = meas[ipc], meas[ipd]
    f_az = pc * fz[A_A] - pd * fz[A_B] - fz[P_ATM] * (fz[A_A] - fz[A_B])  # Eq. (3), ch. II on the Z axis
    area_z, s_z, _ = smc_area(f_az, zr[0], zr[1], meas[iz], meas[izd], pc, pd, fz)  # Eq. (15)-(16)
    i_x = int(sp[I_X])
    command[i_x] = u_x
    command[1 - i_x] = kernels.interp(area_z, lut_az, lut_uz)
    k = N_X_TERMS
    terms[k], terms[k + 1], terms[k + 2], terms[k + 3] = zr[0], zr[1], s_z, f_az
    evaluate(push_ref, t, zr)  # what pushed the slide when taught (Z's set-point + the hand), for the report
    terms[k + 4] = zr[0]
    terms[k + 5], terms[k + 6] = command[i_x], command[1 - i_x]


def read_recording(path, rig_name: str) -> dict:
    """The teach run's x(t), f_z(t) and Z set-point from its log; bad input (exit 65) when it is
    not a teach run's log, a usage error (exit 2) when it was taught on another rig."""
    from ..log.reader import read_log
    from ..log.schemas import RUN_METADATA

    log = read_log(path, columns=RECORDED)
    run = log.metadata.get(RUN_METADATA, {})
    if run.get("controller") != "teach":
        what = f"a {run['controller']} run's log, not a teach run's" if run.get("controller") else \
            "not a pneumactl run log"
        raise BadInputFile(f"{path}: {what} (playback replays what teach recorded)")
    if run.get("rig") != rig_name:
        raise UsageError(f"{path} was taught on rig {run.get('rig')}, not {rig_name}: play it back on the rig it "
                         "was taught on")
    out = {}
    for topic, fields in RECORDED.items():
        ch = log.channels.get(topic)
        if ch is None or any(f not in ch.fields for f in fields):
            raise BadInputFile(f"{path}: the teach log has no {topic} {', '.join(fields)}")
        for f in fields[1:]:
            out[f] = ch.rows[:, ch.fields.index(f)]
        out[f"t_s:{topic}"] = ch.rows[:, ch.fields.index("t_s")]
    t, t_ref = out.pop("t_s:/rig/state"), out.pop("t_s:/controller/reference")
    n = min(len(t), len(t_ref))
    if n < 3 or not np.all(np.diff(t[:n]) > 0):
        raise BadInputFile(f"{path}: the teach log holds {n} usable samples; playback needs a recording")
    try:
        params = json.loads(run.get("parameters", "{}")).get("controller", {})
    except (TypeError, ValueError, AttributeError):
        params = {}
    return {"t_s": t[:n], "x_m": out["x_m"][:n], "f_z_n": out["f_z_n"][:n], "f_dz_n": out["f_dz_n"][:n],
            "complete": log.complete and not log.issues, "teach": params if isinstance(params, dict) else {}}


def recording_duration_s(path) -> float:
    """How long the teach run's recording lasts (a playback runs that long unless told otherwise)."""
    from ..log.reader import read_log

    log = read_log(path, columns={"/rig/state": ("t_s",)}, log_times=False)
    ch = log.channels.get("/rig/state")
    if ch is None or len(ch.rows) < 3:
        raise BadInputFile(f"{path}: no /rig/state samples to replay")
    t = ch.rows[:, 0]
    return float(t[-1] + np.median(np.diff(t)))


class Playback(KernelController):
    """Playback: X replays the taught position (MRAC), Z the taught force (SMC)."""

    name = "playback"

    def __init__(self, rig, *, recording: str | None, recording_cutoff_hz: float, law: str, kp: float, kv: float,
                 eta: float, gamma_viscous: float, gamma_coulomb_pos: float, gamma_coulomb_neg: float,
                 model_mass_kg: float, f_v_hat0_n_s_m: float, f_cpos_hat0_n: float, f_cneg_hat0_n: float,
                 kappa_m2: float, phi_n: float, fdot_filter_hz: float, velocity_threshold_m_s: float,
                 rest_band_m: float = math.inf):
        check_drives(self.name, rig, valves=2, connection="4-way", proportional=True, plants=("arm",))
        axes = [vb.axis for vb in rig.valves]
        if sorted(axes) != ["x", "z"]:
            raise UsageError(f"controller {self.name} cannot drive rig {rig.name}: it needs one valve per axis (x, z)")
        if not recording:
            raise UsageError("playback replays a teach run: give its log with --from TEACH.mcap "
                             "(pneumactl sim teach --scenario teach-peg -o teach.mcap writes one)")
        rec = read_recording(recording, rig.name)
        with_hand = law != "paper"
        push = rec["f_dz_n"] + rec["f_z_n"]  # the slide's push when taught: Z's own and the operator's
        x_ref = table_params(rec["t_s"], rec["x_m"], recording_cutoff_hz)
        push_ref = table_params(rec["t_s"], push, recording_cutoff_hz)
        z_ref = push_ref if with_hand else table_params(rec["t_s"], rec["f_dz_n"], recording_cutoff_hz)
        mrac = outer_loop_params(model_mass_kg=model_mass_kg, kp=kp, kv=kv, eta=eta, gamma_viscous=gamma_viscous,
                                 gamma_coulomb_pos=gamma_coulomb_pos, gamma_coulomb_neg=gamma_coulomb_neg,
                                 gravity_force_n=0.0,  # X is horizontal
                                 fdot_filter_hz=fdot_filter_hz, velocity_threshold_m_s=velocity_threshold_m_s,
                                 rest_band_m=rest_band_m)
        base = len(MEAS_FIELDS)
        sp = np.zeros(N_PRM)
        sp[Z_M], sp[ZDOT] = base + SECOND_AXIS_FIELDS.index("z_m"), base + SECOND_AXIS_FIELDS.index("zdot_m_s")
        sp[P_C], sp[P_D] = base + SECOND_AXIS_FIELDS.index("p_c_pa"), base + SECOND_AXIS_FIELDS.index("p_d_pa")
        sp[I_X] = axes.index("x")
        vx = next(vb for vb in rig.valves if vb.axis == "x")
        vz = next(vb for vb in rig.valves if vb.axis == "z")
        self._prm = pack(mrac, force_loop_params(rig, kappa_m2, phi_n), x_ref, *area_lookup(vx.valve),
                         z_force_loop_params(rig, kappa_m2, phi_n), z_ref, *area_lookup(vz.valve), sp, push_ref)
        self.term_names = MRAC_TERMS + Z_TERMS + (vx.command_field, vz.command_field)
        self.log_channels = {
            "/controller/reference": ("x_d_m", "xdot_d_m_s", "xddot_d_m_s2", "f_d_n", "f_dz_n", "fdot_dz_n_s",
                                      "f_push_taught_n"),
            "/controller/command": (vx.command_field, vz.command_field),
            "/controller/estimate": ("f_v_hat_n_s_m", "f_cpos_hat_n", "f_cneg_hat_n", "s_n", "e_m", "s_z_n",
                                     "f_az_n"),
        }
        self.terms = np.zeros(len(self.term_names))
        self._state = np.zeros(N_MRAC_STATE + 6)  # the MRAC's state, its reference scratch, Z's reference scratch
        self._command = np.zeros(2)
        self._kernel = playback_kernel
        self._x_ref = x_ref
        taught_s = float(rec["t_s"][-1] - rec["t_s"][0])
        self.settings = dict(recording=str(recording), recording_duration_s=taught_s,
                             recording_complete=bool(rec["complete"]), recording_cutoff_hz=recording_cutoff_hz,
                             law=law, z_force="taught set-point + operator's push" if with_hand else
                             "taught set-point", z_weight_n=float(rec["teach"].get("z_weight_n", 0.0)),
                             kp=kp, kv=kv, eta=eta, gamma_viscous=gamma_viscous, gamma_coulomb_pos=gamma_coulomb_pos,
                             gamma_coulomb_neg=gamma_coulomb_neg, model_mass_kg=model_mass_kg,
                             f_v_hat0_n_s_m=f_v_hat0_n_s_m, f_cpos_hat0_n=f_cpos_hat0_n, f_cneg_hat0_n=f_cneg_hat0_n,
                             kappa_m2=kappa_m2, phi_n=phi_n, fdot_filter_hz=fdot_filter_hz,
                             velocity_threshold_m_s=velocity_threshold_m_s, rest_band_m=rest_band_m)
        self.reset()

    def reset(self) -> None:
        super().reset()
        self._state[:] = 0.0
        start_estimates(self._state, self.settings)

    def reference_at(self, t_s: float) -> float:
        """The taught x at t (where a simulated run starts the slide)."""
        out = np.zeros(3)
        evaluate(self._x_ref, t_s, out)
        return float(out[0])


# --- the law's declaration (control/spec.py) ----------------------------------------------------
from ..rig.schema import S, Section, positive  # noqa: E402
from .mrac import MRAC_GAINS, MRAC_LOOP  # noqa: E402
from .spec import LAW_SETTING, ControllerSpec  # noqa: E402


def _build(rig, s, ref: dict, scenario=None):
    return Playback(rig, recording=s.recording, recording_cutoff_hz=s.recording_cutoff, law=s.law or "pneumactl",
                    kp=s.kp, kv=s.kv, eta=s.eta, gamma_viscous=s.gamma_viscous,
                    gamma_coulomb_pos=s.gamma_coulomb_pos, gamma_coulomb_neg=s.gamma_coulomb_neg,
                    model_mass_kg=s.model_mass, f_v_hat0_n_s_m=s.f_v_hat0, f_cpos_hat0_n=s.f_cpos_hat0,
                    f_cneg_hat0_n=s.f_cneg_hat0, kappa_m2=s.kappa, phi_n=s.phi, fdot_filter_hz=s.fdot_filter,
                    velocity_threshold_m_s=s.velocity_threshold,
                    rest_band_m=math.inf if s.rest_band is None else s.rest_band)


SPEC = ControllerSpec(
    "playback", "playback on the 2-DOF arm of a teach run's log: X replays the taught position (MRAC), Z the "
    "taught force (SMC) (ch. II A3); --from TEACH.mcap", None,
    Section((
        S("recording", required=False),  # the teach run's log (--from); required at build time
        positive("recording_cutoff", "frequency"),  # the recording's zero-lag low-pass, for its derivatives
        *MRAC_GAINS, *MRAC_LOOP,
        LAW_SETTING,  # "paper": Z replays the taught set-point alone; ours adds the operator's push
    )), _build, default_scenario="playback-peg")

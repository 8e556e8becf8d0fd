"""Model-reference adaptive position control with friction estimation (ch. II §4, Eq. 17-34).

The outer loop asks the sliding-mode force loop (Eq. 11-16) for

    F_hat = M (x_d'' + k_v e' + k_p e) + F_v_hat x' + F_cpos_hat sat1[sgn x'] + F_cneg_hat sat2[sgn x']   (Eq. 18)

plus gravity compensation at a configurable mass, and adapts the three friction
estimates with p_hat' = Gamma H^T M^-1 e1, e1 = e' + eta e (Eq. 33-34).

Beyond the paper (each a scenario setting): sat1/sat2 switch only beyond a velocity
threshold, so sensor noise at rest neither flips the Coulomb terms nor drives the
adaptation; and a piston stuck on a plateau with |e| above a rest band pushes (and
adapts the Coulomb estimate) the way the error asks, so that a step too small for
k_p e alone to break friction still settles.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel, njit
from ..physics import kernels
from .base import CONTROL_SIG, check_drives, pack, part
from .measurement import F_A, P_A, P_B, X_M, XDOT
from .references import evaluate, reference_params
from .smc_force import commanded_mass_flows, force_loop_params, smc_area, valve_lookup

# outer-loop parameters
(M_MODEL, KP, KV, ETA, GAMMA_V, GAMMA_CPOS, GAMMA_CNEG, GRAVITY_FORCE, W_FDOT, V_THRESHOLD, REST_BAND,
 N_MRAC_PARAM) = range(12)
# state
(F_V_HAT, F_CPOS_HAT, F_CNEG_HAT, F_D_PREV, FDOT_D, STARTED, N_MRAC_STATE) = range(7)

MRAC_TERMS = ("x_d_m", "xdot_d_m_s", "xddot_d_m_s2", "e_m", "e1_m_s", "f_d_n", "fdot_d_n_s",
              "f_v_hat_n_s_m", "f_cpos_hat_n", "f_cneg_hat_n", "s_n", "u_eq_m2", "a_v_m2", "u_v",
              "mdot_a_kg_s", "mdot_b_kg_s")
(T_XD, T_XDD, T_XDDD, T_E, T_E1, T_FD, T_FDOT, T_FV, T_FCP, T_FCN, T_S, T_UEQ, T_AV, T_UV, T_MDA,
 T_MDB) = range(len(MRAC_TERMS))


@njit(cache=True)
def _direction(v, threshold):
    """sgn(v) with a threshold: the measured velocity's noise must not flip the
    Coulomb terms (and bias the adaptation) while the piston is at rest."""
    return 1.0 if v > threshold else (-1.0 if v < -threshold else 0.0)


@njit(cache=True, inline="always")  # (inlined: its eleven array arguments crossed a call each step; cylinder 391 -> 404 x)
def mrac_step(t, dt, meas, prm, force_prm, ref, state, lut_u, lut_a, terms, ref_out):
    evaluate(ref, t, ref_out)
    x, xdot = meas[X_M], meas[XDOT]
    e = ref_out[0] - x  # e = x_d - x, Eq. (18), ch. II
    edot = ref_out[1] - xdot
    moving = _direction(xdot, prm[V_THRESHOLD])
    adapt = abs(moving)  # (no adaptation at rest, but for a breakaway below)
    if moving != 0.0:
        sat1 = max(moving, 0.0)  # sat1[sgn(x')] >= 0, Eq. (2), ch. II
        sat2 = min(moving, 0.0)  # sat2[sgn(x')] <= 0
    elif ref_out[1] != 0.0:
        # (nearly) at rest while the reference moves, e.g. at a reversal: push the way the
        # reference asks, so the piston breaks away at once instead of waiting for k_p e
        sat1 = 1.0 if ref_out[1] > 0.0 else 0.0
        sat2 = -1.0 if ref_out[1] < 0.0 else 0.0
    elif abs(e) > prm[REST_BAND]:
        # stuck on a plateau outside the rest band (a step too small for k_p e alone to break
        # away): push the way the error asks and let that side's Coulomb estimate grow by
        # Eq. (34) until the piston moves -- integral action, bounded to outside the band
        sat1 = 1.0 if e > 0.0 else 0.0
        sat2 = -1.0 if e < 0.0 else 0.0
        adapt = 1.0
    else:
        # at rest on a plateau: the mean of sgn(x') under symmetric velocity noise, which is
        # what the paper's unthresholded sgn averages to; the two estimates' difference then
        # carries any gravity-compensation error (ch. II §5, Figs. 2-9, 2-10)
        sat1, sat2 = 0.5, -0.5
    m = prm[M_MODEL]
    f_hat = (m * (ref_out[2] + prm[KV] * edot + prm[KP] * e) + state[F_V_HAT] * xdot
             + state[F_CPOS_HAT] * sat1 + state[F_CNEG_HAT] * sat2)  # Eq. (18), ch. II
    f_d = f_hat - prm[GRAVITY_FORCE]  # gravity compensation: the actuator carries M_gc g along x
    if state[STARTED] < 0.5:
        state[F_D_PREV] = f_d
        state[STARTED] = 1.0
    # dF_d/dt for Eq. (15): a first-order filtered difference (the paper differentiates in Simulink)
    raw = (f_d - state[F_D_PREV]) / dt
    state[FDOT_D] += (raw - state[FDOT_D]) * (1.0 - math.exp(-prm[W_FDOT] * dt))
    state[F_D_PREV] = f_d
    area, s, u_eq = smc_area(meas[F_A], f_d, state[FDOT_D], x, xdot, meas[P_A], meas[P_B], force_prm)
    u_v = kernels.interp(area, lut_a, lut_u)
    mdot_a, mdot_b = commanded_mass_flows(area, meas[P_A], meas[P_B], force_prm)
    e1 = edot + prm[ETA] * e  # e1(s) = (s + eta) e(s), Eq. (25), ch. II
    terms[T_XD], terms[T_XDD], terms[T_XDDD] = ref_out[0], ref_out[1], ref_out[2]
    terms[T_E], terms[T_E1], terms[T_FD], terms[T_FDOT] = e, e1, f_d, state[FDOT_D]
    terms[T_FV], terms[T_FCP], terms[T_FCN] = state[F_V_HAT], state[F_CPOS_HAT], state[F_CNEG_HAT]
    terms[T_S], terms[T_UEQ], terms[T_AV], terms[T_UV] = s, u_eq, area, u_v
    terms[T_MDA], terms[T_MDB] = mdot_a, mdot_b
    # adaptation, Eq. (34), ch. II (explicit Euler over the control period)
    state[F_V_HAT] += dt * prm[GAMMA_V] * xdot * abs(moving) * e1 / m  # (no adaptation at rest)
    state[F_CPOS_HAT] += dt * prm[GAMMA_CPOS] * sat1 * adapt * e1 / m
    state[F_CNEG_HAT] += dt * prm[GAMMA_CNEG] * sat2 * adapt * e1 / m
    return u_v


def outer_loop_params(*, model_mass_kg: float, kp: float, kv: float, eta: float, gamma_viscous: float,
                      gamma_coulomb_pos: float, gamma_coulomb_neg: float, gravity_force_n: float,
                      fdot_filter_hz: float, velocity_threshold_m_s: float, rest_band_m: float) -> np.ndarray:
    """The outer loop's parameter vector for `mrac_step` (rest_band_m = inf: the paper's law, no breakaway rule)."""
    p = np.zeros(N_MRAC_PARAM)
    p[M_MODEL], p[KP], p[KV], p[ETA] = model_mass_kg, kp, kv, eta
    p[GAMMA_V], p[GAMMA_CPOS], p[GAMMA_CNEG] = gamma_viscous, gamma_coulomb_pos, gamma_coulomb_neg
    p[GRAVITY_FORCE], p[W_FDOT] = gravity_force_n, 2.0 * math.pi * fdot_filter_hz
    p[V_THRESHOLD], p[REST_BAND] = velocity_threshold_m_s, rest_band_m
    return p


def start_estimates(state: np.ndarray, settings: dict) -> None:
    """The law's state at rest, its friction estimates at their initial values (settings' *_hat0)."""
    state[:N_MRAC_STATE] = 0.0
    state[F_V_HAT] = settings["f_v_hat0_n_s_m"]
    state[F_CPOS_HAT] = settings["f_cpos_hat0_n"]
    state[F_CNEG_HAT] = settings["f_cneg_hat0_n"]


@kernel(CONTROL_SIG)
def mrac_kernel(t, dt, meas, prm, state, terms, command):
    """`mrac_step` in the kernel contract: prm packs (outer loop, force loop, reference, lookup)."""
    command[0] = mrac_step(t, dt, meas, part(prm, 0), part(prm, 1), part(prm, 2), state[:N_MRAC_STATE],
                           part(prm, 3), part(prm, 4), terms, state[N_MRAC_STATE:])


class MRAC:
    """MRAC position loop over the SMC force loop (ch. II, Figs. 2-1, 2-5 ... 2-10)."""

    name = "mrac"
    term_names = MRAC_TERMS
    log_channels = {
        "/controller/reference": ("x_d_m", "xdot_d_m_s", "xddot_d_m_s2", "f_d_n", "fdot_d_n_s"),
        "/controller/command": ("u_v", "a_v_m2", "mdot_a_kg_s", "mdot_b_kg_s"),
        "/controller/estimate": ("f_v_hat_n_s_m", "f_cpos_hat_n", "f_cneg_hat_n", "s_n", "e_m", "e1_m_s",
                                 "u_eq_m2"),
    }

    def __init__(self, rig, *, kp: float, kv: float, eta: float, gamma_viscous: float, gamma_coulomb_pos: float,
                 gamma_coulomb_neg: float, model_mass_kg: float, gravity_comp_mass_kg: float,
                 f_v_hat0_n_s_m: float, f_cpos_hat0_n: float, f_cneg_hat0_n: float, kappa_m2: float, phi_n: float,
                 fdot_filter_hz: float, velocity_threshold_m_s: float, reference_kind: str, reference_offset_m: float,
                 reference_amplitude_m: float, reference_frequency_hz: float, rest_band_m: float = math.inf):
        check_drives(self.name, rig, valves=1, connection="4-way", proportional=True, plants=("cylinder", "wall"))
        if min(kp, kv, eta, model_mass_kg) <= 0:
            raise ValueError("kp, kv, eta and the model mass must be positive (Eq. 18, 25)")
        self.settings = dict(kp=kp, kv=kv, eta=eta, gamma_viscous=gamma_viscous, gamma_coulomb_pos=gamma_coulomb_pos,
                             gamma_coulomb_neg=gamma_coulomb_neg, model_mass_kg=model_mass_kg,
                             gravity_comp_mass_kg=gravity_comp_mass_kg, f_v_hat0_n_s_m=f_v_hat0_n_s_m,
                             f_cpos_hat0_n=f_cpos_hat0_n, f_cneg_hat0_n=f_cneg_hat0_n, kappa_m2=kappa_m2, phi_n=phi_n,
                             fdot_filter_hz=fdot_filter_hz, velocity_threshold_m_s=velocity_threshold_m_s,
                             rest_band_m=rest_band_m, reference_kind=reference_kind,
                             reference_offset_m=reference_offset_m, reference_amplitude_m=reference_amplitude_m,
                             reference_frequency_hz=reference_frequency_hz)
        self.params = outer_loop_params(
            model_mass_kg=model_mass_kg, kp=kp, kv=kv, eta=eta, gamma_viscous=gamma_viscous,
            gamma_coulomb_pos=gamma_coulomb_pos, gamma_coulomb_neg=gamma_coulomb_neg,
            # the force the actuator must add to hold M_gc against gravity along +x
            gravity_force_n=gravity_comp_mass_kg * rig.gravity_along_x_m_s2, fdot_filter_hz=fdot_filter_hz,
            velocity_threshold_m_s=velocity_threshold_m_s, rest_band_m=rest_band_m)
        self.force_params = force_loop_params(rig, kappa_m2, phi_n)
        self.reference = reference_params(reference_kind, reference_offset_m, reference_amplitude_m,
                                          reference_frequency_hz)
        self.lut_u, self.lut_a = valve_lookup(rig)
        self._kernel_state = np.zeros(N_MRAC_STATE + 3)  # the law's state, then the reference's scratch
        self.state = self._kernel_state[:N_MRAC_STATE]
        self.terms = np.zeros(len(MRAC_TERMS))
        self._command = np.zeros(1)
        self._kernel_prm = pack(self.params, self.force_params, self.reference, self.lut_u, self.lut_a)
        self.reset()

    @property
    def compiled(self) -> tuple:
        """(kernel, prm, state) for the simulation engine's compiled blocks."""
        self._kernel_prm[:] = pack(self.params, self.force_params, self.reference, self.lut_u, self.lut_a)
        return mrac_kernel, self._kernel_prm, self._kernel_state

    def reset(self) -> None:
        self.t_s = 0.0
        start_estimates(self.state, self.settings)
        self.terms[:] = 0.0

    def step(self, meas: np.ndarray, dt_s: float) -> np.ndarray:
        kernel = mrac_kernel
        kernel(self.t_s, dt_s, np.ascontiguousarray(meas, dtype=float), self._kernel_prm, self._kernel_state,
               self.terms, self._command)
        self.t_s += dt_s
        return self._command

    def reference_at(self, t_s: float) -> float:
        out = np.zeros(3)
        evaluate(self.reference, t_s, out)
        return float(out[0])

    def describe(self) -> dict:
        return {"controller": self.name, **self.settings}

    def __repr__(self) -> str:
        return f"MRAC({', '.join(f'{k}={v!r}' for k, v in self.settings.items())})"


# --- the law's declaration (control/spec.py) ----------------------------------------------------
from ..rig.schema import N, Q, Section, non_negative, positive  # noqa: E402
from .smc_force import FORCE_LOOP_SETTINGS  # noqa: E402
from .spec import LAW_SETTING, ControllerSpec  # noqa: E402

MRAC_GAINS = (
    N("kp", check=lambda v: v > 0, check_text="a positive"),  # [1/s^2], Eq. (18)
    N("kv", check=lambda v: v > 0, check_text="a positive"),  # [1/s]
    N("eta", check=lambda v: v > 0, check_text="a positive"),  # [1/s], Eq. (25)
    N("gamma_viscous", check=lambda v: v >= 0, check_text="a non-negative"),  # Eq. (34)
    N("gamma_coulomb_pos", check=lambda v: v >= 0, check_text="a non-negative"),
    N("gamma_coulomb_neg", check=lambda v: v >= 0, check_text="a non-negative"),
    positive("model_mass", "mass"),
)
MRAC_LOOP = (
    Q("f_v_hat0", "damping"), Q("f_cpos_hat0", "force"), Q("f_cneg_hat0", "force"),
    *FORCE_LOOP_SETTINGS, positive("fdot_filter", "frequency"), non_negative("velocity_threshold", "velocity"),
    non_negative("rest_band", "length", required=False),  # absent: no breakaway rule at rest
)


def _build(rig, s, ref: dict, scenario=None):
    paper = s.law == "paper"  # the literal Eq. (18)/(34): sgn(xdot) without a dead-band and no rest band
    return MRAC(rig, kp=s.kp, kv=s.kv, eta=s.eta, gamma_viscous=s.gamma_viscous,
                gamma_coulomb_pos=s.gamma_coulomb_pos, gamma_coulomb_neg=s.gamma_coulomb_neg,
                model_mass_kg=s.model_mass, gravity_comp_mass_kg=s.gravity_comp_mass,
                f_v_hat0_n_s_m=s.f_v_hat0, f_cpos_hat0_n=s.f_cpos_hat0, f_cneg_hat0_n=s.f_cneg_hat0,
                kappa_m2=s.kappa, phi_n=s.phi, fdot_filter_hz=s.fdot_filter,
                velocity_threshold_m_s=0.0 if paper else s.velocity_threshold,
                rest_band_m=math.inf if s.rest_band is None or paper else s.rest_band,
                reference_kind=ref["kind"], reference_offset_m=ref["offset"], reference_amplitude_m=ref["amplitude"],
                reference_frequency_hz=ref["frequency"])


SPEC = ControllerSpec(
    "mrac", "MRAC position loop with friction adaptation over the SMC force loop (ch. II, Eq. 11-34)", "position",
    Section((*MRAC_GAINS, non_negative("gravity_comp_mass", "mass"), *MRAC_LOOP, LAW_SETTING)), _build,
    default_scenario="step-60mm")

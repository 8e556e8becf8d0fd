"""Sliding-mode actuator-force control (ch. II §3, Eq. 11-16).

The sliding surface is the force error s = F_a - F_d (n = 1).  The equivalent
control of Eq. (15) gives the orifice area that makes dF_a/dt = dF_d/dt; the
boundary-layer term of Eq. (16) drives s to zero.  The area becomes a spool
voltage through the valve's voltage <-> area lookup (ch. II A1).
"""

from __future__ import annotations

import functools

import numpy as np

from .._jit import kernel, njit
from ..physics import kernels
from ..physics.orifice import flow_constants
from .base import CONTROL_SIG, check_drives, pack, part
from .measurement import F_A, P_A, P_B, X_M, XDOT
from .references import evaluate, reference_params

# force-loop parameters (shared with the MRAC outer loop)
(A_A, A_B, V_MID_A, V_MID_B, P_S, P_ATM, TEMP, R_GAS, POLY, CF, K_HEAT, C1, C2, CR, KAPPA, PHI, A_MAX,
 N_FORCE_PARAM) = range(18)


@njit(cache=True)
def sat(z):
    return min(max(z, -1.0), 1.0)


@njit(cache=True)
def smc_area(f_a, f_d, fdot_d, x, xdot, p_a, p_b, prm):
    """Orifice area [m^2] for force tracking, and (s, u_eq): Eq. (15)-(16), ch. II.

    With polytropic index r the feed-forward rate is dF_d/dt / r (r = 1 is the
    paper's isothermal Eq. 15).  Psi_a, Psi_b are picked by the sign of the
    area (Eq. 8): u >= 0 fills a from the supply and vents b; u < 0 the reverse.
    """
    v_a = max(prm[V_MID_A] + prm[A_A] * x, 1e-9)
    v_b = max(prm[V_MID_B] - prm[A_B] * x, 1e-9)
    s = f_a - f_d  # sliding surface, n = 1 (ch. II §3)
    num = (p_a * prm[A_A] ** 2 * v_b + p_b * prm[A_B] ** 2 * v_a) * xdot + v_a * v_b * fdot_d / prm[POLY]  # Eq. (15), ch. II
    rt = prm[R_GAS] * prm[TEMP]
    k, c1, c2, cr, cf, t = prm[K_HEAT], prm[C1], prm[C2], prm[CR], prm[CF], prm[TEMP]
    den_pos = rt * (prm[A_A] * v_b * kernels.psi(prm[P_S], p_a, cf, t, k, c1, c2, cr)
                    + prm[A_B] * v_a * kernels.psi(p_b, prm[P_ATM], cf, t, k, c1, c2, cr))  # Eq. (15), A >= 0
    den_neg = rt * (prm[A_A] * v_b * kernels.psi(p_a, prm[P_ATM], cf, t, k, c1, c2, cr)
                    + prm[A_B] * v_a * kernels.psi(prm[P_S], p_b, cf, t, k, c1, c2, cr))  # Eq. (15), A < 0
    robust = prm[KAPPA] * sat(s / prm[PHI])  # Eq. (16), ch. II
    u_pos = num / den_pos - robust if den_pos > 0.0 else 0.0
    u_neg = num / den_neg - robust if den_neg > 0.0 else 0.0
    if u_pos >= 0.0:
        u, u_eq = u_pos, u_pos + robust
    elif u_neg < 0.0:
        u, u_eq = u_neg, u_neg + robust
    else:
        u, u_eq = 0.0, 0.0  # neither sign is consistent: hold the valve closed
    u = min(max(u, -prm[A_MAX]), prm[A_MAX])
    return u, s, u_eq


@njit(cache=True)
def commanded_mass_flows(area, p_a, p_b, prm):
    """(mdot_a, mdot_b) [kg/s] the commanded area makes at the measured pressures, Eq. (6)-(7)."""
    k, c1, c2, cr, cf, t = prm[K_HEAT], prm[C1], prm[C2], prm[CR], prm[CF], prm[TEMP]
    mdot_a = kernels.chamber_mass_flow(area, p_a, prm[P_S], prm[P_ATM], cf, t, k, c1, c2, cr)
    mdot_b = kernels.chamber_mass_flow(-area, p_b, prm[P_S], prm[P_ATM], cf, t, k, c1, c2, cr)
    return mdot_a, mdot_b


def force_loop_params(rig, kappa_m2: float, phi_n: float) -> np.ndarray:
    """The force loop's model of the rig: geometry, air and the first valve's Cf."""
    c = rig.cylinder
    valve = rig.valves[0].valve
    c1, c2, cr = flow_constants(rig.air.heat_capacity_ratio, rig.air.gas_constant_j_kg_k)
    p = np.zeros(N_FORCE_PARAM)
    p[A_A], p[A_B], p[V_MID_A], p[V_MID_B] = c.a_a_m2, c.a_b_m2, c.v_mid_a_m3, c.v_mid_b_m3
    p[P_S], p[P_ATM], p[TEMP], p[R_GAS] = rig.air.p_supply_pa, rig.air.p_atm_pa, rig.air.temperature_k, rig.air.gas_constant_j_kg_k
    p[POLY], p[CF], p[K_HEAT], p[C1], p[C2], p[CR] = (rig.air.polytropic_index, valve.discharge_coefficient,
                                                       rig.air.heat_capacity_ratio, c1, c2, cr)
    p[KAPPA], p[PHI], p[A_MAX] = kappa_m2, phi_n, valve.max_area_m2
    return p


def valve_lookup(rig) -> tuple[np.ndarray, np.ndarray]:
    """The voltage <-> area table of the rig's first valve (ch. II A1's lookup)."""
    return area_lookup(rig.valves[0].valve)


@functools.lru_cache(maxsize=64)
def area_lookup(valve) -> tuple[np.ndarray, np.ndarray]:
    """A valve's voltage <-> area table with a strictly increasing area axis (ch. II A1's lookup).
    Made once per valve recipe (a ValveRecipe is frozen) and read-only: a sweep builds its law
    for every sample, and the table was 4 % of an evaluation's overhead under cProfile."""
    u = np.linspace(valve.min_voltage_v, valve.max_voltage_v, 2001)
    a = np.asarray(valve.area(u), dtype=float)
    # a strictly increasing area axis for the inverse (flat ends and the closed band collapse)
    keep = np.concatenate(([True], np.diff(a) > 0))
    u, a = np.ascontiguousarray(u[keep]), np.ascontiguousarray(a[keep])
    u.setflags(write=False)
    a.setflags(write=False)
    return u, a


# terms
FORCE_TERMS = ("f_d_n", "fdot_d_n_s", "s_n", "u_eq_m2", "a_v_m2", "u_v", "mdot_a_kg_s", "mdot_b_kg_s")
(T_FD, T_FDOT, T_S, T_UEQ, T_AV, T_UV, T_MDA, T_MDB) = range(len(FORCE_TERMS))


@njit(cache=True)
def force_smc_step(t, meas, prm, ref, lut_u, lut_a, terms, ref_out):
    evaluate(ref, t, ref_out)
    area, s, u_eq = smc_area(meas[F_A], ref_out[0], ref_out[1], meas[X_M], meas[XDOT], meas[P_A], meas[P_B], prm)
    u_v = kernels.interp(area, lut_a, lut_u)
    mdot_a, mdot_b = commanded_mass_flows(area, meas[P_A], meas[P_B], prm)
    terms[T_FD], terms[T_FDOT], terms[T_S], terms[T_UEQ] = ref_out[0], ref_out[1], s, u_eq
    terms[T_AV], terms[T_UV], terms[T_MDA], terms[T_MDB] = area, u_v, mdot_a, mdot_b
    return u_v


@kernel(CONTROL_SIG)
def force_smc_kernel(t, dt, meas, prm, state, terms, command):
    """`force_smc_step` in the kernel contract: prm packs (force loop, reference, lookup)."""
    command[0] = force_smc_step(t, meas, part(prm, 0), part(prm, 1), part(prm, 2), part(prm, 3), terms, state)


class ForceSMC:
    """Actuator-force tracking of a sinusoid with the rod held (ch. II §3, Fig. 2-3)."""

    name = "force-smc"
    term_names = FORCE_TERMS
    log_channels = {
        "/controller/reference": ("f_d_n", "fdot_d_n_s"),
        "/controller/command": ("u_v", "a_v_m2", "mdot_a_kg_s", "mdot_b_kg_s"),
        "/controller/estimate": ("s_n", "u_eq_m2"),
    }

    def __init__(self, rig, *, kappa_m2: float, phi_n: float, force_offset_n: float, force_amplitude_n: float,
                 frequency_hz: float):
        check_drives(self.name, rig, valves=1, connection="4-way", proportional=True, plants=("cylinder", "wall"))
        self.params = force_loop_params(rig, kappa_m2, phi_n)
        self.reference = reference_params("sine", force_offset_n, force_amplitude_n, frequency_hz)
        self.lut_u, self.lut_a = valve_lookup(rig)
        self.terms = np.zeros(len(FORCE_TERMS))
        self._ref = np.zeros(3)
        self._command = np.zeros(1)
        self._kernel_prm = pack(self.params, self.reference, self.lut_u, self.lut_a)
        self._kernel_state = self._ref
        self.t_s = 0.0
        self.settings = {"kappa_m2": kappa_m2, "phi_n": phi_n, "force_offset_n": force_offset_n,
                         "force_amplitude_n": force_amplitude_n, "frequency_hz": frequency_hz}

    @property
    def compiled(self) -> tuple:
        """(kernel, prm, state) for the simulation engine's compiled blocks."""
        self._kernel_prm[:] = pack(self.params, self.reference, self.lut_u, self.lut_a)
        return force_smc_kernel, self._kernel_prm, self._ref

    def reset(self) -> None:
        self.t_s = 0.0
        self.terms[:] = 0.0

    def step(self, meas: np.ndarray, dt_s: float) -> np.ndarray:
        kernel = force_smc_kernel
        kernel(self.t_s, dt_s, np.ascontiguousarray(meas, dtype=float), self._kernel_prm, self._kernel_state,
               self.terms, self._command)
        self.t_s += dt_s
        return self._command

    def describe(self) -> dict:
        return {"controller": self.name, **self.settings}

    def __repr__(self) -> str:
        return f"ForceSMC({', '.join(f'{k}={v!r}' for k, v in self.settings.items())})"


# --- the law's declaration (control/spec.py) ----------------------------------------------------
from ..rig.schema import Section, positive  # noqa: E402
from .spec import ControllerSpec  # noqa: E402

FORCE_LOOP_SETTINGS = (positive("kappa", "area"), positive("phi", "force"))  # Eq. (16): kappa, the layer phi


def _build(rig, s, ref: dict, scenario=None):
    if ref["kind"] != "sine":
        raise ValueError("force-smc tracks a sinusoidal force: reference.kind must be 'sine'")
    return ForceSMC(rig, kappa_m2=s.kappa, phi_n=s.phi, force_offset_n=ref["offset"],
                    force_amplitude_n=ref["amplitude"], frequency_hz=ref["frequency"])


SPEC = ControllerSpec("force-smc", "sliding-mode actuator-force tracking, rod held (ch. II §3, Eq. 11-16)", "force",
                      Section(FORCE_LOOP_SETTINGS), _build, default_scenario="force-20hz")

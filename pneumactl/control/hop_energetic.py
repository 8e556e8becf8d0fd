"""Energetic hopping with proportional valves (ch. IV §4-5, Eq. 44-59).

While the foot is on the ground, chamber a keeps the position-dependent pressure of Eq. (44),
which fixes the air spring's stiffness (Eq. 13) and so the time scale of contact; chamber b keeps
the position-dependent velocity of Eq. (50), which puts back the energy the hop loses. In
flight both valves are sealed (m_a' = m_b' = 0). P_a0 and E_d come from the desired hop period
and flight time by the design of ch. IV §3 (`design.hopper`). Each valve is used as 3-way: a
mass flow is turned into its orifice area by Eq. (6)-(9), ch. II at the measured pressure, and
that into volts by the valve's lookup (ch. II A1).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel, njit
from ..physics import kernels
from ..physics.orifice import flow_constants
from .base import CONTROL_SIG, KernelController, check_drives, pack, part
from .measurement import P_A, P_B, X_M, XDDOT, XDOT, Y_M
from .smc_force import area_lookup

(M_HOUSING, GAMMA, R_GAS, TEMP, A_A, A_B, V_MID_A, V_MID_B, P_ATM, P_S, G, P_A0, P_B0, E_D, LAMBDA1, LAMBDA2, K2,
 CONTACT_Y, CF_A, CF_B, K_HEAT, C1, C2, CR, VALVE_A, CHARGE_A_ONLY, FOOT_LOAD_MIN, ACC_FROM_PRESSURES, B_SEAL,
 N_PRM) = range(30)

HOP_TERMS = ("p_ad_pa", "xdot_d_m_s", "xddot_d_m_s2", "s_m_s3", "contact", "mdot_a_kg_s", "mdot_b_kg_s",
             "a_a_m2", "a_b_m2", "u_a_v", "u_b_v")
(T_PAD, T_XDD, T_XDDD, T_S, T_CONTACT, T_MDA, T_MDB, T_AA, T_AB, T_UA, T_UB) = range(len(HOP_TERMS))


@njit(cache=True)
def _chamber_pe(p0, v_mid, v, gamma, p_atm):
    """PEa(x) or PEb(x) of Eq. (16)-(17), ch. IV: the chamber's adiabatic potential at volume v."""
    ratio = (v_mid / v) ** gamma
    return p0 * v / (1.0 - gamma) * ratio * ((p0 / p_atm * ratio) ** ((1.0 - gamma) / gamma) - 1.0)


@njit(cache=True)
def desired_motion(x, xdot, prm):
    """(P_ad, xdot_d, xddot_d, x'''_d) at x: Eq. (44), (50), (51), (52), ch. IV."""
    g, p0, big_m = prm[GAMMA], prm[P_A0], prm[M_HOUSING]
    v_a = prm[V_MID_A] + prm[A_A] * x
    v_b = prm[V_MID_B] - prm[A_B] * x
    ra = (prm[V_MID_A] / v_a) ** g
    rb = (prm[V_MID_B] / v_b) ** g
    p_ad = p0 * ra  # Eq. (44), ch. IV
    a_r = prm[A_A] - prm[A_B]
    rest = (prm[E_D] - _chamber_pe(p0, prm[V_MID_A], v_a, g, prm[P_ATM])
            - _chamber_pe(prm[P_B0], prm[V_MID_B], v_b, g, prm[P_ATM])
            - prm[P_ATM] * a_r * x - big_m * prm[G] * x)  # E_d - PEa - PEb - PEr - M g x
    direction = 1.0 if xdot >= 0.0 else -1.0  # sign(x'), with x' = 0 taken as rising (the start)
    k = 2.0 / big_m * rest
    xdot_d = direction * math.sqrt(max(k, 0.0))  # Eq. (50), ch. IV; beyond the turning points (k < 0): at rest
    load = prm[P_ATM] * a_r + big_m * prm[G]
    xddot_d = (p0 * prm[A_A] * (ra - rb) + load * (rb - 1.0)) / big_m  # Eq. (51), ch. IV
    jerk = (-g * prm[A_A] ** 2 * p0 * prm[V_MID_A] ** g / v_a ** (1.0 + g)
            - g * prm[A_B] * (p0 * prm[A_A] - load) * prm[V_MID_B] ** g / v_b ** (1.0 + g)) / big_m * xdot_d  # Eq. (52)
    return p_ad, xdot_d, xddot_d, jerk


@njit(cache=True)
def foot_load(pa, pb, prm):
    """The air springs' push of the foot into the ground, P_a A_a - P_b A_b - P_atm A_r (Eq. 61,
    ch. IV, less the foot's weight). Eq. (44)-(59) hold only while the foot is on the ground (ch. IV
    §4); charging chamber b at touchdown to speed the housing down can pull the 50 g foot off the
    ground instead and start a second, short flight. With keep_foot_down the law stops charging b
    while the foot carries less than FOOT_LOAD_MIN (-inf: the paper's literal law)."""
    return pa * prm[A_A] - pb * prm[A_B] - prm[P_ATM] * (prm[A_A] - prm[A_B])


@njit(cache=True)
def area_for_flow(mdot, p, cf, prm):
    """The signed 3-way orifice area that passes mdot into a chamber at pressure p, Eq. (6)-(9),
    ch. II: from the supply for mdot > 0, to the atmosphere for mdot < 0 (0 where none can flow)."""
    k, c1, c2, cr, t = prm[K_HEAT], prm[C1], prm[C2], prm[CR], prm[TEMP]
    if mdot > 0.0:
        psi = kernels.psi(prm[P_S], p, cf, t, k, c1, c2, cr)
        return mdot / psi if psi > 0.0 else 0.0
    if mdot < 0.0:
        psi = kernels.psi(p, prm[P_ATM], cf, t, k, c1, c2, cr)
        return mdot / psi if psi > 0.0 else 0.0
    return 0.0


@njit(cache=True)
def housing_acceleration(meas, prm):
    """x'' as the law uses it: the rig's filtered acceleration, or (ACC_FROM_PRESSURES) the
    housing's equation of motion on the measured pressures, Eq. (60), ch. IV with the foot on the
    ground: M x'' = P_a A_a - P_b A_b - P_atm A_r - M g - b x'. The rig's acceleration is the
    position differentiated twice through a 30 Hz filter (ch. IV §6), some 5 ms late against the
    2.5 ms pole of Eq. (57); the pressures are read without that lag."""
    if prm[ACC_FROM_PRESSURES] < 0.5:
        return meas[XDDOT]
    return (foot_load(meas[P_A], meas[P_B], prm) - prm[B_SEAL] * meas[XDOT]) / prm[M_HOUSING] - prm[G]  # Eq. (60)


@njit(cache=True)
def hop_energetic_step(dt, meas, prm, lut_ua, lut_aa, lut_ub, lut_ab, terms, command):
    x, xdot, pa, pb = meas[X_M], meas[XDOT], meas[P_A], meas[P_B]
    xddot = housing_acceleration(meas, prm)
    g, rt = prm[GAMMA], prm[R_GAS] * prm[TEMP]
    p_ad, xdot_d, xddot_d, jerk_d = desired_motion(x, xdot, prm)
    contact = meas[Y_M] <= prm[CONTACT_Y]
    mdot_a = mdot_b = 0.0
    s = (xddot - xddot_d) + prm[LAMBDA2] * (xdot - xdot_d)  # Eq. (54), ch. IV
    if contact:  # in flight both chambers are sealed (ch. IV §4)
        v_a = prm[V_MID_A] + prm[A_A] * x
        v_b = prm[V_MID_B] - prm[A_B] * x
        mdot_a = (-prm[LAMBDA1] * v_a / (g * rt) + prm[A_A] * xdot / rt) * (pa - p_ad)  # Eq. (49), ch. IV
        if prm[CHARGE_A_ONLY] > 0.5:  # ch. IV A1: "only executed for positive mass flow rates"
            mdot_a = max(mdot_a, 0.0)
        # Eq. (58) for the jerk: x''' = x'''_d - (l2 + k2)(x'' - x''_d) - k2 l2 (x' - x'_d) (Eq. 57), then Eq. (43)
        # with m_a' = 0 solved for m_b': Eq. (59), ch. IV
        jerk = jerk_d - (prm[LAMBDA2] + prm[K2]) * (xddot - xddot_d) - prm[K2] * prm[LAMBDA2] * (xdot - xdot_d)
        va_rate, vb_rate = prm[A_A] * xdot, -prm[A_B] * xdot
        mdot_b = -prm[M_HOUSING] * v_b / (g * rt * prm[A_B]) * (
            g * pa * va_rate * prm[A_A] / (prm[M_HOUSING] * v_a) - g * pb * vb_rate * prm[A_B] / (prm[M_HOUSING] * v_b)
            + jerk)  # Eq. (59), ch. IV
        if mdot_b > 0.0 and foot_load(pa, pb, prm) < prm[FOOT_LOAD_MIN]:
            mdot_b = 0.0  # pneumactl's keep-the-foot-down rule (not the paper's): see foot_load
    area_a = area_for_flow(mdot_a, pa, prm[CF_A], prm)
    area_b = area_for_flow(mdot_b, pb, prm[CF_B], prm)
    area_a = min(max(area_a, lut_aa[0]), lut_aa[-1])
    area_b = min(max(area_b, lut_ab[0]), lut_ab[-1])
    u_a, u_b = kernels.interp(area_a, lut_aa, lut_ua), kernels.interp(area_b, lut_ab, lut_ub)
    i_a = int(prm[VALVE_A])  # the commands in the recipe's valve order
    command[i_a], command[1 - i_a] = u_a, u_b
    terms[T_PAD], terms[T_XDD], terms[T_XDDD], terms[T_S] = p_ad, xdot_d, xddot_d, s
    terms[T_CONTACT], terms[T_MDA], terms[T_MDB] = 1.0 if contact else 0.0, mdot_a, mdot_b
    terms[T_AA], terms[T_AB], terms[T_UA], terms[T_UB] = area_a, area_b, u_a, u_b


@kernel(CONTROL_SIG)
def hop_energetic_kernel(t, dt, meas, prm, state, terms, command):
    hop_energetic_step(dt, meas, part(prm, 0), part(prm, 1), part(prm, 2), part(prm, 3), part(prm, 4), terms,
                       command)


def design_for(controller: str, rig, t_hop_s: float, t_air_s: float):
    """The hopper design of ch. IV §3 (P_a0, P_b0, E_d) for a rig and the desired periods, with the
    air the controller assumes (the rig's polytropic index); an unflyable one is exit 2."""
    from ..design.hopper import HopperInputs, design_hopper
    from ..errors import UsageError

    c, air = rig.cylinder, rig.air
    design = design_hopper(HopperInputs(
        m_housing_kg=rig.load.total_mass_kg, m_piston_kg=rig.load.foot_mass_kg, a_a_m2=c.a_a_m2, a_b_m2=c.a_b_m2,
        v_mid_a_m3=c.v_mid_a_m3, v_mid_b_m3=c.v_mid_b_m3, gamma=air.polytropic_index, p_atm_pa=air.p_atm_pa,
        p_supply_pa=air.p_supply_pa, g_m_s2=rig.gravity_m_s2, t_hop_s=t_hop_s, t_air_s=t_air_s,
        half_stroke_m=c.stroke_m / 2.0))
    if not math.isfinite(design.e_d_j):
        raise UsageError(f"controller {controller}: the design for T_hop = {t_hop_s:g} s, T_air = {t_air_s:g} s "
                         f"cannot be flown: {'; '.join(design.warnings)}")
    return design


def flown_design(controller: str, rig, t_hop_s: float, t_air_s: float, p_a0_pa: float | None = None,
                 e_d_j: float | None = None) -> tuple[float, float, float]:
    """(P_a0, P_b0, E_d) the law flies: the design of ch. IV §3 for (T_hop, T_air), or a refined
    P_a0 and E_d in its place (`pneumactl design hop --refine`), P_b0 then from Eq. (8)."""
    from ..physics.energy import equilibrium_pb0

    design = design_for(controller, rig, t_hop_s, t_air_s)
    p_a0 = design.pa0_pa if p_a0_pa is None else p_a0_pa
    p_b0 = design.pb0_pa if p_a0_pa is None else equilibrium_pb0(p_a0, design.inputs.oscillator())  # Eq. (8)
    return p_a0, p_b0, design.e_d_j if e_d_j is None else e_d_j


def energetic_params(rig, *, p_a0, p_b0, e_d, g, lambda1, lambda2, k2, contact_height_m,
                     charge_a_only=False, discharge=True, foot_load_min_n=-math.inf,
                     acceleration_from_pressures=False) -> np.ndarray:
    """The energetic laws' parameter vector: the rig as the controller knows it, the design
    (P_a0, P_b0, E_d), the gains and how contact is told."""
    c, air = rig.cylinder, rig.air
    valves = {vb.connection: vb.valve for vb in rig.valves}
    c1, c2, cr = flow_constants(air.heat_capacity_ratio, air.gas_constant_j_kg_k)
    p = np.zeros(N_PRM)
    p[M_HOUSING], p[GAMMA], p[R_GAS], p[TEMP] = (rig.load.total_mass_kg, air.polytropic_index,
                                                 air.gas_constant_j_kg_k, air.temperature_k)
    p[A_A], p[A_B], p[V_MID_A], p[V_MID_B] = c.a_a_m2, c.a_b_m2, c.v_mid_a_m3, c.v_mid_b_m3
    p[P_ATM], p[P_S], p[G] = air.p_atm_pa, air.p_supply_pa, g
    p[P_A0], p[P_B0], p[E_D] = p_a0, p_b0, e_d
    p[LAMBDA1], p[LAMBDA2], p[K2], p[CONTACT_Y] = lambda1, lambda2, k2, contact_height_m
    if discharge:  # proportional valves: the Cf of Eq. (9) that turns a mass flow into an area
        p[CF_A], p[CF_B] = valves["3-way-a"].discharge_coefficient, valves["3-way-b"].discharge_coefficient
    p[K_HEAT], p[C1], p[C2], p[CR] = air.heat_capacity_ratio, c1, c2, cr
    p[VALVE_A] = [vb.connection for vb in rig.valves].index("3-way-a")
    p[CHARGE_A_ONLY] = 1.0 if charge_a_only else 0.0
    p[FOOT_LOAD_MIN] = foot_load_min_n
    p[ACC_FROM_PRESSURES] = 1.0 if acceleration_from_pressures else 0.0
    p[B_SEAL] = rig.friction.viscous_n_s_m if rig.friction.model != "none" else 0.0  # ch. IV §5: b of Eq. (60)
    return p


def law_changes(law: str, acceleration: str, keep_foot_down: bool) -> dict:
    """pneumactl's two changes to the paper's law, each a setting; law = "paper" turns both off:
    x'' from the pressures (`housing_acceleration`) and no charging of b that lifts the foot
    (`foot_load`)."""
    paper = law == "paper"
    return dict(acceleration_from_pressures=not paper and acceleration == "pressures",
                foot_load_min_n=-math.inf if paper or not keep_foot_down else 0.0)


class HopEnergetic(KernelController):
    """The controlled hopper of ch. IV §4 with two proportional valves used as 3-way."""

    name = "hop-energetic"

    def __init__(self, rig, *, t_hop_s: float, t_air_s: float, lambda1: float, lambda2: float, k2: float,
                 contact_height_m: float, law: str = "pneumactl", acceleration: str = "pressures",
                 keep_foot_down: bool = True, p_a0_pa: float | None = None, e_d_j: float | None = None):
        from ..errors import UsageError

        check_drives(self.name, rig, valves=2, proportional=True, plants=("hopper",))
        if {vb.connection for vb in rig.valves} != {"3-way-a", "3-way-b"}:
            raise UsageError(f"controller {self.name} cannot drive rig {rig.name}: it needs one 3-way valve per "
                             "chamber (3-way-a and 3-way-b)")
        p_a0, p_b0, e_d = flown_design(self.name, rig, t_hop_s, t_air_s, p_a0_pa, e_d_j)
        p = energetic_params(rig, p_a0=p_a0, p_b0=p_b0, e_d=e_d, g=rig.gravity_m_s2,
                             lambda1=lambda1, lambda2=lambda2, k2=k2, contact_height_m=contact_height_m,
                             **law_changes(law, acceleration, keep_foot_down))
        self._setup(rig, p, dict(t_hop_s=t_hop_s, t_air_s=t_air_s, lambda1=lambda1, lambda2=lambda2, k2=k2,
                                 contact_height_m=contact_height_m, law=law, acceleration=acceleration,
                                 keep_foot_down=keep_foot_down, p_a0_pa=p_a0, p_b0_pa=p_b0, e_d_j=e_d))

    def _setup(self, rig, p: np.ndarray, settings: dict) -> None:
        """Lookups, terms and log channels around a parameter vector (`energetic_params`)."""
        self.params = p
        valves = {vb.connection: vb.valve for vb in rig.valves}
        ua, aa = area_lookup(valves["3-way-a"])
        ub, ab = area_lookup(valves["3-way-b"])
        self._prm = pack(p, ua, aa, ub, ab)
        # the valve commands are named after the recipe's valves: u_<valve>_v (chamber a's, then b's)
        by_conn = {vb.connection: vb.command_field for vb in rig.valves}
        self.term_names = HOP_TERMS[:T_UA] + (by_conn["3-way-a"], by_conn["3-way-b"])
        self.log_channels = {
            "/controller/reference": ("p_ad_pa", "xdot_d_m_s", "xddot_d_m_s2"),
            "/controller/command": (*(vb.command_field for vb in rig.valves), "a_a_m2", "a_b_m2", "mdot_a_kg_s",
                                    "mdot_b_kg_s"),
            "/controller/estimate": ("s_m_s3", "contact"),
        }
        self.terms = np.zeros(len(HOP_TERMS))
        self._state = np.zeros(1)
        self._command = np.zeros(2)
        self._kernel = hop_energetic_kernel
        self.settings = settings
        self.t_s = 0.0


class OscillatorLaw(HopEnergetic):
    """The horizontal pneumatic oscillator of ch. IV A1 (Eq. 73-77): the hopper's two laws without
    gravity or flight -- chamber a on Eq. (44)'s P_ad(x) for the chosen P_a0 (charging only, as in
    the experiment), chamber b on Eq. (76)'s x_d'(x) for the E_d of Eq. (77) from x_max."""

    name = "oscillator"

    def __init__(self, rig, *, p_a0_pa: float, x_max_m: float, lambda1: float, lambda2: float, k2: float,
                 charge_a_only: bool = True):
        from ..design.oscillator import OscillatorInputs, design_oscillator
        from ..errors import UsageError

        check_drives(self.name, rig, valves=2, proportional=True, plants=("oscillator",))
        if {vb.connection for vb in rig.valves} != {"3-way-a", "3-way-b"}:
            raise UsageError(f"controller {self.name} cannot drive rig {rig.name}: it needs one 3-way valve per "
                             "chamber (3-way-a and 3-way-b)")
        c, air = rig.cylinder, rig.air
        design = design_oscillator(OscillatorInputs(
            mass_kg=rig.load.total_mass_kg, a_a_m2=c.a_a_m2, a_b_m2=c.a_b_m2, v_mid_a_m3=c.v_mid_a_m3,
            v_mid_b_m3=c.v_mid_b_m3, gamma=air.polytropic_index, p_atm_pa=air.p_atm_pa, p_supply_pa=air.p_supply_pa,
            pa0_pa=p_a0_pa, x_max_m=x_max_m, half_stroke_m=c.stroke_m / 2.0))
        if not math.isfinite(design.e_d_j):
            raise UsageError(f"controller {self.name}: P_a0 = {p_a0_pa:g} Pa, x_max = {x_max_m:g} m cannot be "
                             f"flown: {'; '.join(design.warnings)}")
        p = energetic_params(rig, p_a0=p_a0_pa, p_b0=design.pb0_pa, e_d=design.e_d_j, g=0.0, lambda1=lambda1,
                             lambda2=lambda2, k2=k2, contact_height_m=math.inf, charge_a_only=charge_a_only)
        self._setup(rig, p, dict(p_a0_pa=p_a0_pa, x_max_m=x_max_m, lambda1=lambda1, lambda2=lambda2, k2=k2,
                                 charge_a_only=charge_a_only, p_b0_pa=design.pb0_pa, e_d_j=design.e_d_j))


# --- the laws' declarations (control/spec.py) ---------------------------------------------------
from ..rig.schema import B, C, N, Section, non_negative, positive  # noqa: E402
from .spec import LAW_SETTING, ControllerSpec, chamber_pressure_in_reach  # noqa: E402


def gain(name: str, equation: str):
    """A positive gain [1/s] of the energetic laws; ``equation``: where it enters (for the reader)."""
    return N(name, check=lambda v: v > 0, check_text="a positive")


HOP_DESIGN = (positive("t_hop", "time"), positive("t_air", "time"),  # the design of ch. IV §3 (P_a0, E_d) ...
              positive("p_a0", "pressure", required=False),  # ... or refined values in its place
              positive("e_d", "energy", required=False))  # (`pneumactl design hop --refine`)
CONTACT = non_negative("contact_height", "length")  # the foot below this height is on the ground
HOP_LAW = (LAW_SETTING, C("acceleration", ["pressures", "filtered"], required=False),  # x'' from Eq. (60) or the filter
           B("keep_foot_down", required=False))  # no charging of chamber b that lifts the foot in stance


def law_settings(s, rig) -> dict:
    """The energetic hoppers' changes to the paper's law (`law_changes`), and the design's P_a0 checked:
    chamber a's pressure at the bottom of the stance (ch. IV §3) must be one the valves can make."""
    chamber_pressure_in_reach(rig, "p_a0", s.p_a0, low_pa=rig.air.p_atm_pa * (1 + 1e-9))
    return dict(law=s.law or "pneumactl", acceleration=s.acceleration or "pressures",
                keep_foot_down=True if s.keep_foot_down is None else s.keep_foot_down, p_a0_pa=s.p_a0, e_d_j=s.e_d)


def _build(rig, s, ref: dict, scenario=None):
    return HopEnergetic(rig, t_hop_s=s.t_hop, t_air_s=s.t_air, lambda1=s.lambda1, lambda2=s.lambda2, k2=s.k2,
                        contact_height_m=s.contact_height, **law_settings(s, rig))


SPEC = ControllerSpec(
    "hop-energetic", "energetic hopping with proportional valves: P_a tracks Eq. 44, x' tracks Eq. 50 (ch. IV, "
    "Eq. 44-59)", None,
    Section((*HOP_DESIGN, gain("lambda1", "Eq. 46"), gain("lambda2", "Eq. 54"), gain("k2", "Eq. 55"), CONTACT,
             *HOP_LAW)), _build, default_scenario="hop-case-2")

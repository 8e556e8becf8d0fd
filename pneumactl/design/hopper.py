"""Hopper parameter design from a desired hop period and flight time (ch. IV §3).

Given T_hop and T_air, solve Eq. (34), ch. IV for the compression period T2, then
K_stiff (Eq. 26), x(t1) (Eq. 27), the launch velocity (Eq. 29), the hop height
(Eq. 30), P_a0 (Eq. 15), P_b0 (Eq. 8) and the desired energy E_d (Eq. 35).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

from ..errors import UsageError
from ..physics.energy import Oscillator, equilibrium_pb0, pa0_for_stiffness, pe_a, pe_b, pe_r


@dataclass(frozen=True)
class HopperInputs:
    m_housing_kg: float  # M: the cylinder housing (ch. IV: 0.54 kg)
    m_piston_kg: float  # m: piston, rod and foot (ch. IV: 0.05 kg)
    a_a_m2: float
    a_b_m2: float
    v_mid_a_m3: float
    v_mid_b_m3: float
    gamma: float
    p_atm_pa: float
    p_supply_pa: float
    g_m_s2: float
    t_hop_s: float
    t_air_s: float
    half_stroke_m: float = field(default=math.inf, metadata={"json": False})

    def oscillator(self) -> Oscillator:
        return Oscillator(self.m_housing_kg, self.a_a_m2, self.a_b_m2, self.v_mid_a_m3,
                          self.v_mid_b_m3, self.gamma, self.p_atm_pa, self.g_m_s2)


@dataclass(frozen=True)
class HopperDesign:
    inputs: HopperInputs
    t2_s: float
    t1_s: float
    k_stiff_n_m: float
    x_t1_m: float
    xdot_t1_m_s: float
    h_m: float
    pa0_pa: float
    pb0_pa: float
    e_d_j: float
    warnings: list[str]

    def to_json(self) -> dict:
        inputs = {k: v for k, v in asdict(self.inputs).items() if k != "half_stroke_m"}
        out = {"inputs": inputs}
        out.update({k: getattr(self, k) for k in
                    ("t2_s", "t1_s", "k_stiff_n_m", "x_t1_m", "xdot_t1_m_s", "h_m",
                     "pa0_pa", "pb0_pa", "e_d_j")})
        out["warnings"] = list(self.warnings)
        return out


def launch_period(t2_s: float, M: float, m: float, g: float, t_air_s: float) -> float:
    """T1(T2) [s], Eq. (33), ch. IV."""
    w2 = (math.pi / t2_s) ** 2
    return t2_s / math.pi * math.asin(8 * (M + m) * g / (8 * (M + m) * g + M * w2 * g * t_air_s**2))  # Eq. (33), ch. IV


def hop_period_residual(t2_s: float, inp: HopperInputs) -> float:
    """Right side minus left side of Eq. (34), ch. IV (T3 = T1, Eq. 19)."""
    t1 = launch_period(t2_s, inp.m_housing_kg, inp.m_piston_kg, inp.g_m_s2, inp.t_air_s)
    return 2.0 * t1 + inp.t_air_s + t2_s - inp.t_hop_s  # Eq. (34), ch. IV


# hop periods the design is computed for: far beyond them Eq. (26)-(35) only overflow
T_HOP_RANGE_S = (1e-3, 1e3)


def solve_t2(inp: HopperInputs) -> float:
    """The compression period T2 that satisfies Eq. (34), ch. IV (bracketed root)."""
    from scipy.optimize import brentq

    if inp.t_air_s <= 0.0 or inp.t_hop_s <= 0.0:
        raise UsageError("T_hop and T_air must be positive")
    if not T_HOP_RANGE_S[0] <= inp.t_hop_s <= T_HOP_RANGE_S[1] or inp.t_air_s < T_HOP_RANGE_S[0] / 10:
        raise UsageError(f"T_hop = {inp.t_hop_s:g} s, T_air = {inp.t_air_s:g} s: a hop period is designed between "
                         f"{T_HOP_RANGE_S[0]:g} s and {T_HOP_RANGE_S[1]:g} s, with a flight of at least "
                         f"{T_HOP_RANGE_S[0] / 10:g} s")
    if inp.t_air_s >= inp.t_hop_s:
        raise UsageError(f"T_air ({inp.t_air_s:g} s) must be shorter than T_hop ({inp.t_hop_s:g} s): "
                         "the foot must spend some of each hop on the ground")
    # The residual rises monotonically from T_air - T_hop < 0 as T2 -> 0 (T1 -> 0)
    # to 2 T2/pi asin(1) + ... > 0 once T2 >= T_hop - T_air.
    lo = 1e-9 * inp.t_hop_s
    hi = inp.t_hop_s - inp.t_air_s
    f_lo, f_hi = hop_period_residual(lo, inp), hop_period_residual(hi, inp)
    if not (f_lo < 0.0 <= f_hi):
        raise UsageError(f"Eq. (34), ch. IV has no root for T_hop = {inp.t_hop_s:g} s, "
                         f"T_air = {inp.t_air_s:g} s")
    return brentq(hop_period_residual, lo, hi, args=(inp,), xtol=1e-15, rtol=1e-14, maxiter=200)


def design_hopper(inp: HopperInputs) -> HopperDesign:
    M, m, g = inp.m_housing_kg, inp.m_piston_kg, inp.g_m_s2
    t2 = solve_t2(inp)
    t1 = launch_period(t2, M, m, g, inp.t_air_s)  # Eq. (33), ch. IV
    w2 = (math.pi / t2) ** 2
    k_stiff = w2 * M  # Eq. (26), ch. IV
    x_t1 = (M + m) * g / (M * w2)  # Eq. (27), ch. IV
    xdot_t1 = inp.t_air_s * g / 2.0  # Eq. (29), ch. IV
    h = g * inp.t_air_s**2 / 8.0  # Eq. (30), ch. IV
    osc = inp.oscillator()
    pa0 = pa0_for_stiffness(k_stiff, osc)  # Eq. (15), ch. IV
    pb0 = equilibrium_pb0(pa0, osc)  # Eq. (8), ch. IV
    warnings = []
    if pb0 <= 0.0:
        e_d = math.nan  # no absolute pressure can hold the housing: Eq. (17) is undefined
        warnings.append(f"P_b0 = {pb0 / 1e5:.3f} bar(abs) is not a pressure: chamber a alone is too weak to be "
                        "balanced, so E_d (Eq. 35) is undefined; choose a stiffer design (shorter T_hop - T_air)")
    elif osc.v_mid_b_m3 - osc.a_b_m2 * x_t1 <= 0.0:
        e_d = math.nan  # chamber b would have no volume left at lift-off: Eq. (17) is undefined
        warnings.append(f"x(t1) = {x_t1 * 1e3:.1f} mm leaves no volume in chamber b, so E_d (Eq. 35) is "
                        "undefined: choose a stiffer design (shorter T_hop - T_air)")
    else:
        e_d = (0.5 * M * xdot_t1**2 + pe_a(x_t1, pa0, osc) + pe_b(x_t1, pb0, osc)
               + pe_r(x_t1, osc) + M * g * x_t1)  # Eq. (35), ch. IV
    bar = 1e5
    if pa0 > inp.p_supply_pa:
        warnings.append(f"P_a0 = {pa0 / bar:.3f} bar(abs) is above the supply ({inp.p_supply_pa / bar:.3f} bar): "
                        "raise the supply, or choose a softer design (longer T_hop - T_air)")
    if pb0 > inp.p_supply_pa:
        warnings.append(f"P_b0 = {pb0 / bar:.3f} bar(abs) is above the supply ({inp.p_supply_pa / bar:.3f} bar): "
                        "raise the supply, or choose a softer design (longer T_hop - T_air)")
    if 0.0 < pb0 < inp.p_atm_pa:
        warnings.append(f"P_b0 = {pb0 / bar:.3f} bar(abs) is below atmosphere ({inp.p_atm_pa / bar:.3f} bar): "
                        "chamber b cannot be exhausted down to it; add dead volume (tubing) to the chambers, "
                        "or choose a stiffer design (shorter T_hop - T_air)")
    if x_t1 > inp.half_stroke_m:
        warnings.append(f"x(t1) = {x_t1 * 1e3:.1f} mm is outside the half stroke ({inp.half_stroke_m * 1e3:.1f} mm): "
                        "choose a stiffer design (shorter T_hop - T_air) or a longer cylinder")
    # the piston's travel: in flight the housing rises above the stroke with its foot (Eq. 32's x_max is
    # the housing's apex, not a stroke), in stance it compresses to the bottom of the harmonic motion of
    # Eq. (14) that leaves x(t1) at x'(t1): sqrt(x(t1)^2 + (x'(t1) / w)^2), w = pi / T2 (Eq. 26)
    depth = math.hypot(x_t1, xdot_t1 / math.sqrt(w2))
    if depth > inp.half_stroke_m:
        warnings.append(f"the stance compresses the piston {depth * 1e3:.1f} mm (Eq. 14 from x(t1), x'(t1)), beyond "
                        f"the half stroke ({inp.half_stroke_m * 1e3:.1f} mm): shorten T_air, choose a stiffer design, "
                        "or use a longer cylinder")
    return HopperDesign(inp, t2, t1, k_stiff, x_t1, xdot_t1, h, pa0, pb0, e_d, warnings)

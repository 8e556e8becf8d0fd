"""Compressible flow through a valve orifice (ch. II, Eq. 6-10).

Sign convention of Eq. (6)-(8), ch. II: a positive orifice area connects the supply
to the chamber (flow in), a negative one connects the chamber to the exhaust
(flow out).  Flows are mass flow rates in kg/s, positive into the chamber.
"""

from __future__ import annotations

import math

import numpy as np

from .constants import K_AIR, R_AIR_J_KG_K


def flow_constants(k: float = K_AIR, R: float = R_AIR_J_KG_K) -> tuple[float, float, float]:
    """C1, C2 [sqrt(s^2 K / m^2)] and the critical ratio Cr of Eq. (9)-(10), ch. II."""
    c1 = math.sqrt(k / R * (2.0 / (k + 1.0)) ** ((k + 1.0) / (k - 1.0)))  # Eq. (10), ch. II
    c2 = math.sqrt(2.0 * k / (R * (k - 1.0)))  # Eq. (10), ch. II
    cr = (2.0 / (k + 1.0)) ** (k / (k - 1.0))  # choking ratio of an ideal nozzle (0.528)
    return c1, c2, cr


def unchoked_flow_factor(pressure_ratio, k: float = K_AIR, R: float = R_AIR_J_KG_K):
    """C_m of Eq. (35), ch. II: C2 r^(1/k) sqrt(1 - r^((k-1)/k)) for r = Pd/Pu > Cr."""
    _, c2, _ = flow_constants(k, R)
    r = np.asarray(pressure_ratio, dtype=float)
    return c2 * r ** (1.0 / k) * np.sqrt(np.clip(1.0 - r ** ((k - 1.0) / k), 0.0, None))


def psi(p_up_pa, p_down_pa, discharge_coefficient: float, temperature_k: float,
        k: float = K_AIR, R: float = R_AIR_J_KG_K):
    """Area-normalised mass flow Psi(Pu, Pd) [kg/(s m^2)] of Eq. (9), ch. II.

    Zero for Pd >= Pu: flow reversal is handled by the caller choosing Pu, Pd
    (Eq. 8, ch. II), never by a negative Psi.
    """
    c1, c2, cr = flow_constants(k, R)
    pu = np.asarray(p_up_pa, dtype=float)
    pd = np.asarray(p_down_pa, dtype=float)
    safe_pu = np.where(pu > 0.0, pu, 1.0)
    ratio = np.clip(pd / safe_pu, 0.0, 1.0)
    scale = discharge_coefficient * pu / math.sqrt(temperature_k)
    choked = c1 * scale  # Eq. (9), ch. II, Pd/Pu <= Cr
    unchoked = c2 * scale * ratio ** (1.0 / k) * np.sqrt(
        np.clip(1.0 - ratio ** ((k - 1.0) / k), 0.0, None))  # Eq. (9), ch. II, otherwise
    out = np.where(ratio <= cr, choked, unchoked)
    out = np.where((pu > 0.0) & (pd < pu), out, 0.0)
    return out if out.ndim else float(out)


def chamber_mass_flow(area_m2, p_chamber_pa, p_supply_pa: float, p_exhaust_pa: float,
                      discharge_coefficient: float, temperature_k: float,
                      k: float = K_AIR, R: float = R_AIR_J_KG_K):
    """Mass flow into a chamber through a signed orifice area [kg/s].

    Eq. (6) and (8), ch. II: A >= 0 draws from the supply, Psi(Ps, P);
    A < 0 vents to the exhaust, Psi(P, Patm), and the flow is out of the chamber.
    For side b of a 4-way valve, pass the area with the sign of Eq. (7), ch. II
    (the same spool displacement that fills a empties b).
    """
    a = np.asarray(area_m2, dtype=float)
    p = np.asarray(p_chamber_pa, dtype=float)
    fill = psi(p_supply_pa, p, discharge_coefficient, temperature_k, k, R)  # Eq. (8), ch. II, A >= 0
    vent = psi(p, p_exhaust_pa, discharge_coefficient, temperature_k, k, R)  # Eq. (8), ch. II, A < 0
    out = np.where(a >= 0.0, a * fill, a * vent)  # Eq. (6), ch. II: mdot = A_v Psi
    return out if out.ndim else float(out)


def volume_flow_to_mass_flow(q_m3_s, density_kg_m3: float):
    """Standard volumetric flow (as on datasheets) to mass flow."""
    return np.asarray(q_m3_s, dtype=float) * density_kg_m3


def discharge_coefficient_from_nominal(mass_flow_kg_s: float, area_m2: float, p_up_pa: float,
                                       p_down_pa: float, temperature_k: float,
                                       k: float = K_AIR, R: float = R_AIR_J_KG_K,
                                       c_m: float | None = None) -> float:
    """Cf from one measured operating point, Eq. (36), ch. II.

    ``c_m`` overrides the flow factor (the paper rounds it to 0.0309); by default
    it is computed from the pressure ratio with the regime of Eq. (9), ch. II.
    """
    c1, _, cr = flow_constants(k, R)
    ratio = p_down_pa / p_up_pa
    if c_m is None:
        c_m = c1 if ratio <= cr else float(unchoked_flow_factor(ratio, k, R))
    return mass_flow_kg_s * math.sqrt(temperature_k) / (area_m2 * p_up_pa * c_m)  # Eq. (36), ch. II

"""ISO 6358 flow-rate characteristics, and conversion to and from the Cf*A form.

Datasheets give a valve's sonic conductance C, critical pressure ratio b and
subsonic index m (ISO 6358-1:2013), with a laminar region near r = 1 so that
the flow has a finite slope at equal pressures.  The dissertation uses the
Cf*A form of Eq. (9), ch. II; the two agree in the choked regime when
C = C1 Cf A / (rho0 sqrt(T0)).
"""

from __future__ import annotations

import math

import numpy as np

from .constants import K_AIR, R_AIR_J_KG_K
from .orifice import flow_constants, psi

RHO0_KG_M3 = 1.185  # ISO 8778 reference atmosphere: 20 degC, 100 kPa, 65 % RH
T0_K = 293.15  # ISO 8778 reference temperature
LAMINAR_RATIO = 0.999  # ISO 6358-1:2013: laminar flow above this pressure ratio


def iso6358_mass_flow(p_up_pa, p_down_pa, sonic_conductance_m3_s_pa: float,
                      critical_ratio: float, temperature_k: float,
                      subsonic_index: float = 0.5, laminar_ratio: float = LAMINAR_RATIO):
    """Mass flow [kg/s] from Pu to Pd (zero when Pd >= Pu).

    choked (r <= b):      q = C Pu rho0 sqrt(T0/T)
    subsonic (b < r):     q = C Pu rho0 sqrt(T0/T) [1 - ((r - b)/(1 - b))^2]^m
    laminar (r > r_lam):  straight line from the subsonic value at r_lam to 0 at r = 1
    """
    pu = np.asarray(p_up_pa, dtype=float)
    pd = np.asarray(p_down_pa, dtype=float)
    b = critical_ratio
    safe_pu = np.where(pu > 0.0, pu, 1.0)
    r = np.clip(pd / safe_pu, 0.0, 1.0)
    q_choked = sonic_conductance_m3_s_pa * pu * RHO0_KG_M3 * math.sqrt(T0_K / temperature_k)

    def subsonic(ratio):
        x = np.clip((ratio - b) / (1.0 - b), 0.0, 1.0)
        return (1.0 - x**2) ** subsonic_index

    factor = np.where(r <= b, 1.0, subsonic(r))
    lam_value = subsonic(np.float64(laminar_ratio))
    factor = np.where(r > laminar_ratio, lam_value * (1.0 - r) / (1.0 - laminar_ratio), factor)
    out = np.where((pu > 0.0) & (pd < pu), q_choked * factor, 0.0)
    return out if out.ndim else float(out)


def sonic_conductance_from_cf_area(cf_area_m2: float, k: float = K_AIR,
                                   R: float = R_AIR_J_KG_K) -> float:
    """C [m^3/(s Pa)] that gives the same choked flow as Eq. (9), ch. II with Cf*A."""
    c1, _, _ = flow_constants(k, R)
    return c1 * cf_area_m2 / (RHO0_KG_M3 * math.sqrt(T0_K))


def cf_area_from_sonic_conductance(sonic_conductance_m3_s_pa: float, k: float = K_AIR,
                                   R: float = R_AIR_J_KG_K) -> float:
    """Cf*A [m^2] that gives the same choked flow as ISO 6358 conductance C."""
    c1, _, _ = flow_constants(k, R)
    return sonic_conductance_m3_s_pa * RHO0_KG_M3 * math.sqrt(T0_K) / c1


def equivalent_critical_ratio(k: float = K_AIR, R: float = R_AIR_J_KG_K,
                              subsonic_index: float = 0.5) -> float:
    """The b whose ISO 6358 curve best matches Eq. (9), ch. II (least squares over r).

    Both curves are normalised by their choked value, so b depends only on k, R
    and m, not on Cf*A.
    """
    from scipy.optimize import minimize_scalar

    ratios = np.linspace(0.0, 0.995, 400)
    c1, _, _ = flow_constants(k, R)
    target = psi(1.0, ratios, 1.0, 1.0, k, R) / c1  # Eq. (9), ch. II normalised

    def misfit(b):
        x = np.clip((ratios - b) / (1.0 - b), 0.0, 1.0)
        return float(np.sum(((1.0 - x**2) ** subsonic_index - target) ** 2))

    return float(minimize_scalar(misfit, bounds=(0.05, 0.95), method="bounded").x)

"""Chamber pressure dynamics (Eq. 5, ch. II; Eq. 41-42, ch. IV; Eq. 43, ch. III)."""

from __future__ import annotations

from .constants import R_AIR_J_KG_K, T_ROOM_K


def pressure_rate(p_pa, volume_m3, volume_rate_m3_s, mass_flow_kg_s,
                  polytropic_index: float, temperature_k: float = T_ROOM_K,
                  R: float = R_AIR_J_KG_K):
    """dP/dt [Pa/s] of a chamber of volume V changing at dV/dt with inflow mdot.

    ``polytropic_index`` r runs from 1 (isothermal, ch. II and III) to gamma
    (adiabatic, ch. IV).
    """
    return (polytropic_index * R * temperature_k / volume_m3 * mass_flow_kg_s
            - polytropic_index * p_pa * volume_rate_m3_s / volume_m3)  # Eq. (5), ch. II / Eq. (41), ch. IV

"""Physical constants of air as used by the dissertation (Table 2-1, ch. II)."""

from __future__ import annotations

from dataclasses import dataclass

R_AIR_J_KG_K = 287.0  # Table 2-1, ch. II: gas constant of air
K_AIR = 1.4  # Table 2-1, ch. II: ratio of specific heats
T_ROOM_K = 293.0  # Table 2-1, ch. II: air temperature
P_ATM_PA = 101_325.0  # standard atmosphere (the paper uses P_atm without a value)
G_M_S2 = 9.81  # ch. II §5: "0.73 kg ... the gravity is 7.15 N"
RHO_AIR_20C_KG_M3 = 1.204  # ch. II A1: density of air at 1 atm, 20 degC


@dataclass(frozen=True)
class Air:
    """Properties of the working gas and its surroundings."""

    gas_constant_j_kg_k: float = R_AIR_J_KG_K
    heat_capacity_ratio: float = K_AIR
    temperature_k: float = T_ROOM_K
    p_atm_pa: float = P_ATM_PA

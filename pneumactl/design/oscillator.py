"""Horizontal pneumatic oscillator design (ch. IV Addendum A1, Eq. 73-77).

Given the equilibrium pressure P_a0 (which sets the stiffness, Eq. 13) and the
desired amplitude x_max, the desired conservative energy E_d follows from Eq. (77).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from ..errors import UsageError
from ..physics.energy import Oscillator, equilibrium_pb0, oscillator_energy, stiffness


@dataclass(frozen=True)
class OscillatorInputs:
    mass_kg: float
    a_a_m2: float
    a_b_m2: float
    v_mid_a_m3: float
    v_mid_b_m3: float
    gamma: float
    p_atm_pa: float
    p_supply_pa: float
    pa0_pa: float
    x_max_m: float
    half_stroke_m: float

    def oscillator(self) -> Oscillator:
        return Oscillator(self.mass_kg, self.a_a_m2, self.a_b_m2, self.v_mid_a_m3,
                          self.v_mid_b_m3, self.gamma, self.p_atm_pa, 0.0)


@dataclass(frozen=True)
class OscillatorDesign:
    inputs: OscillatorInputs
    pb0_pa: float
    e_d_j: float
    k_stiff_n_m: float
    natural_frequency_hz: float
    warnings: list[str]

    def to_json(self) -> dict:
        return {"inputs": asdict(self.inputs), "pb0_pa": self.pb0_pa, "e_d_j": self.e_d_j,
                "k_stiff_n_m": self.k_stiff_n_m, "natural_frequency_hz": self.natural_frequency_hz,
                "warnings": list(self.warnings)}


def design_oscillator(inp: OscillatorInputs) -> OscillatorDesign:
    if inp.x_max_m <= 0.0:
        raise UsageError("--xmax must be a positive amplitude")
    if inp.x_max_m >= inp.half_stroke_m:
        raise UsageError(f"--xmax {inp.x_max_m * 1e3:g} mm does not fit in the half stroke "
                         f"({inp.half_stroke_m * 1e3:g} mm)")
    osc = inp.oscillator()
    pb0 = equilibrium_pb0(inp.pa0_pa, osc)  # horizontal balance, the P_b factor of Eq. (77), ch. IV
    if pb0 <= 0.0:
        raise UsageError(f"P_a0 = {inp.pa0_pa:g} Pa cannot balance the rod force: P_b0 would be {pb0:g} Pa")
    # Eq. (77), ch. IV is Eq. (73) evaluated at x = x_max, xdot = 0 with adiabatic pressures.
    e_d = float(oscillator_energy(inp.x_max_m, 0.0, inp.pa0_pa, osc))  # Eq. (77), ch. IV
    k_stiff = stiffness(inp.pa0_pa, osc)  # Eq. (13), ch. IV with g = 0
    f_n = math.sqrt(k_stiff / inp.mass_kg) / (2.0 * math.pi)  # linearised Eq. (14), ch. IV
    warnings = []
    if inp.pa0_pa > inp.p_supply_pa:
        warnings.append(f"P_a0 = {inp.pa0_pa / 1e5:.3f} bar(abs) is above the supply "
                        f"({inp.p_supply_pa / 1e5:.3f} bar): it cannot be reached")
    if pb0 > inp.p_supply_pa:
        warnings.append(f"P_b0 = {pb0 / 1e5:.3f} bar(abs) is above the supply ({inp.p_supply_pa / 1e5:.3f} bar)")
    if pb0 < inp.p_atm_pa:
        warnings.append(f"P_b0 = {pb0 / 1e5:.3f} bar(abs) is below atmosphere: chamber b cannot be exhausted "
                        "down to it; raise P_a0")
    return OscillatorDesign(inp, pb0, e_d, k_stiff, f_n, warnings)

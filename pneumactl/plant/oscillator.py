"""The horizontal pneumatic oscillator of ch. IV A1: a cart (5.7 kg on `bimba-oscillator`)
on one cylinder whose chambers are each served by a valve used as 3-way (Eq. 74).

The mechanics and thermodynamics are the cylinder's (`plant.cylinder`, Eq. 5, ch. II with the
plant's polytropic index; Eq. 41-42, ch. IV when adiabatic); what differs is the start: the
cart rests at mid-stroke with both chambers at the scenario's pressures (default: P_a = P_b,
the pressure that balances the rod area, Eq. 74 at rest), so a sealed, lossless run keeps the
energy of Eq. (73).
"""

from __future__ import annotations

from .cylinder import build as build_cylinder
from .cylinder import plant_polytropic_index


def rest_pressures(rig, p_a0_pa: float | None, p_b0_pa: float | None) -> tuple[float, float]:
    """Chamber pressures in balance at rest (Eq. 74: P_a A_a - P_b A_b - P_atm A_r = 0): one given,
    the other from the balance; neither: P_a half-way between atmosphere and supply."""
    c, atm = rig.cylinder, rig.air.p_atm_pa
    if p_a0_pa is None and p_b0_pa is None:
        p_a0_pa = 0.5 * (rig.air.p_supply_pa + atm)
    if p_b0_pa is None:
        p_b0_pa = (p_a0_pa * c.a_a_m2 - atm * c.a_r_m2) / c.a_b_m2
    if p_a0_pa is None:
        p_a0_pa = (p_b0_pa * c.a_b_m2 + atm * c.a_r_m2) / c.a_a_m2
    return p_a0_pa, p_b0_pa


def build(rig, substeps: int, options: dict):
    """At mid-stroke in balance, or released at options["x0_m"] with the chambers sealed on the way
    there: P V^n = const from (P_a0, V_mida), (P_b0, V_midb), Eq. (6)-(7), ch. IV."""
    p_a0, p_b0 = rest_pressures(rig, options.get("p_a0_pa"), options.get("p_b0_pa"))
    c, x0 = rig.cylinder, float(options.get("x0_m", 0.0))
    n = plant_polytropic_index(rig, options)
    p_a = p_a0 * (c.v_mid_a_m3 / (c.v_mid_a_m3 + c.a_a_m2 * x0)) ** n  # Eq. (6), ch. IV
    p_b = p_b0 * (c.v_mid_b_m3 / (c.v_mid_b_m3 - c.a_b_m2 * x0)) ** n  # Eq. (7), ch. IV
    plant = build_cylinder(rig, substeps, {**options, "p_a0_pa": p_a, "p_b0_pa": p_b}, name="oscillator")
    plant.params.update(p_a0_pa=p_a0, p_b0_pa=p_b0)
    return plant

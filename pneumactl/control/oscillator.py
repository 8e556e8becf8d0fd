"""The horizontal pneumatic oscillator of ch. IV A1 (Eq. 73-77): the energetic laws of
`hop_energetic` without gravity or flight, E_d from the amplitude x_max by Eq. (77). The law is
`hop_energetic.OscillatorLaw`; this module declares it."""

from __future__ import annotations

from ..rig.schema import B, Section, positive
from .hop_energetic import OscillatorLaw, gain
from .spec import ControllerSpec


def _build(rig, s, ref: dict, scenario=None):
    return OscillatorLaw(rig, p_a0_pa=s.p_a0, x_max_m=s.x_max, lambda1=s.lambda1, lambda2=s.lambda2, k2=s.k2,
                         charge_a_only=True if s.charge_a_only is None else s.charge_a_only)


SPEC = ControllerSpec(
    "oscillator", "energetic horizontal oscillator: P_a tracks Eq. 44, x' tracks Eq. 76 for the E_d of Eq. 77 "
    "(ch. IV A1)", None,
    Section((
        positive("p_a0", "pressure"), positive("x_max", "length"),  # ch. IV A1: P_a0 and the amplitude
        gain("lambda1", "Eq. 46"), gain("lambda2", "Eq. 54"), gain("k2", "Eq. 55"),
        B("charge_a_only", required=False),  # ch. IV A1: chamber a's law only for positive mass flow
    )), _build, default_scenario="oscillator-450kpa")

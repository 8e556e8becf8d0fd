"""The controllers a scenario or `pneumactl sim/run CONTROLLER` can name, with the
schema of their [controller] settings (gains in the scenario recipe)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from ..rig.schema import B, C, N, Q, S, Section, non_negative, positive


@dataclass(frozen=True)
class ControllerSpec:
    name: str
    summary: str
    reference_quantity: str | None  # "position", "force", or None (nothing to track: open loop)
    settings: Section
    build: Callable  # (rig, settings dict, reference dict, scenario) -> Controller
    plays_commands: bool = False  # it plays the scenario's [[command]] tables (open loop)
    presses_on_a_wall: bool = False  # its experiment is a contact: the scenario's wall must be in reach


def _build_mrac(rig, s: dict, ref: dict, scenario=None):
    from .mrac import MRAC

    return MRAC(rig, kp=s["kp"], kv=s["kv"], eta=s["eta"], gamma_viscous=s["gamma_viscous"],
                gamma_coulomb_pos=s["gamma_coulomb_pos"], gamma_coulomb_neg=s["gamma_coulomb_neg"],
                model_mass_kg=s["model_mass"], gravity_comp_mass_kg=s["gravity_comp_mass"],
                f_v_hat0_n_s_m=s["f_v_hat0"], f_cpos_hat0_n=s["f_cpos_hat0"], f_cneg_hat0_n=s["f_cneg_hat0"],
                kappa_m2=s["kappa"], phi_n=s["phi"], fdot_filter_hz=s["fdot_filter"],
                # law = "paper": the literal Eq. (18)/(34), sgn(xdot) without a dead-band and no rest band
                velocity_threshold_m_s=0.0 if s.get("law") == "paper" else s["velocity_threshold"],
                rest_band_m=math.inf if s.get("rest_band") is None or s.get("law") == "paper" else s["rest_band"],
                reference_kind=ref["kind"], reference_offset_m=ref["offset"], reference_amplitude_m=ref["amplitude"],
                reference_frequency_hz=ref["frequency"])


def _build_force_smc(rig, s: dict, ref: dict, scenario=None):
    from .smc_force import ForceSMC

    if ref["kind"] != "sine":
        raise ValueError("force-smc tracks a sinusoidal force: reference.kind must be 'sine'")
    return ForceSMC(rig, kappa_m2=s["kappa"], phi_n=s["phi"], force_offset_n=ref["offset"],
                    force_amplitude_n=ref["amplitude"], frequency_hz=ref["frequency"])


def _build_open_loop(rig, s: dict, ref: dict, scenario=None):
    from .open_loop import OpenLoop

    return OpenLoop(rig, scenario.commands if scenario is not None else ())


def _build_hop_energetic(rig, s: dict, ref: dict, scenario=None):
    from .hop_energetic import HopEnergetic

    return HopEnergetic(rig, t_hop_s=s["t_hop"], t_air_s=s["t_air"], lambda1=s["lambda1"], lambda2=s["lambda2"],
                        k2=s["k2"], contact_height_m=s["contact_height"], **_law_settings(s, rig))


def _refuse(text: str):
    from ..errors import UsageError

    raise UsageError(text)


def _chamber_pressure(rig, key: str, value_pa: float | None, low_pa: float | None = None, high_pa: float | None = None,
                      what: str = ""):
    """A pressure a chamber must hold: between atmosphere and the supply (absolute), or it can never be made."""
    low = rig.air.p_atm_pa if low_pa is None else low_pa
    high = rig.air.p_supply_pa if high_pa is None else high_pa
    if value_pa is not None and not low <= value_pa <= high:
        _refuse(f"controller.{key} = {value_pa / 1e3:g} kPa abs{what}: outside what rig {rig.name}'s valves can "
                f"make ({low / 1e3:g} ... {high / 1e3:g} kPa abs)")


def _law_settings(s: dict, rig=None) -> dict:
    """The energetic hoppers' changes to the paper's law (hop_energetic._our_changes)."""
    if rig is not None:  # chamber a's pressure at the bottom of the stance (ch. IV §3, P_a0)
        _chamber_pressure(rig, "p_a0", s.get("p_a0"), low_pa=rig.air.p_atm_pa * (1 + 1e-9))
    return dict(law=s.get("law") or "pneumactl", acceleration=s.get("acceleration") or "pressures",
                keep_foot_down=s.get("keep_foot_down", True), p_a0_pa=s.get("p_a0"), e_d_j=s.get("e_d"))


def _build_hop_solenoid(rig, s: dict, ref: dict, scenario=None):
    from .hop_solenoid import HopSolenoid

    return HopSolenoid(rig, t_hop_s=s["t_hop"], t_air_s=s["t_air"], lambda2=s["lambda2"], tau_b_s=s["tau_b"],
                       contact_height_m=s["contact_height"],
                       **_law_settings(s, rig))


def _build_hop_raibert(rig, s: dict, ref: dict, scenario=None):
    from .hop_raibert import HopRaibert

    return HopRaibert(rig, apex_m=s["apex"], k_height_s_m=s["k_height"], t_thrust0_s=s["t_thrust0"],
                      t_thrust_max_s=s["t_thrust_max"], p_vent_pa=s["p_vent"], contact_height_m=s["contact_height"],
                      thrust_opening=s.get("thrust_opening", 1.0))


def _build_passive_force(rig, s: dict, ref: dict, scenario=None):
    from .passive_force import PassiveForce

    # the most the cylinder can push: supply on a, atmosphere on b (Eq. 23's F_a), and the rig's force limit
    c = rig.cylinder
    reach = min(rig.air.p_supply_pa * c.a_a_m2 - rig.air.p_atm_pa * (c.a_b_m2 + c.a_r_m2),
                rig.limits.f_max_n if rig.limits.f_max_n is not None else math.inf)
    if abs(s["f_d"]) > reach:
        _refuse(f"controller.f_d = {s['f_d']:g} N: beyond what rig {rig.name} can press with "
                f"({reach:.0f} N: the supply on chamber a, or the force limit)")
    return PassiveForce(rig, k0=s["k0"], k_d=s["k_d"], f_d_n=s["f_d"], coulomb_compensation_n=s["coulomb_compensation"])


def _build_pressure_smc(rig, s: dict, ref: dict, scenario=None):
    from .pressure_smc import PressureSMC

    return PressureSMC(rig, lambda_=s["lambda"], k_robust=s["k_robust"], phi_pa=s["phi"], p_b_d_pa=s["p_b_d"], ref=ref,
                       law=s.get("law") or "pneumactl")


def _build_impedance(rig, s: dict, ref: dict, scenario=None):
    from .impedance import Impedance

    if s["k"] <= 0 and ref.get("quantity") == "position":
        _refuse("controller.k = 0: nothing pulls the rod back to x_d (Eq. 52: k (x - x_d)); give a positive "
                "target stiffness")
    # Eq. 55: P_ad + P_bd = P_sum, each set-point a chamber pressure the valves can make
    _chamber_pressure(rig, "p_sum", s["p_sum"], 2 * rig.air.p_atm_pa, 2 * rig.air.p_supply_pa,
                      " (the sum of both chambers' set-points)")
    return Impedance(rig, m_kg=s["m"], b_n_s_m=s["b"], k_n_m=s["k"], p_sum_pa=s["p_sum"], lambda_=s["lambda"],
                     k_robust=s["k_robust"], phi_pa=s["phi"], ref=ref, law=s.get("law") or "pneumactl")


def _build_sigmoid_contact(rig, s: dict, ref: dict, scenario=None):
    from .sigmoid_contact import SigmoidContact

    return SigmoidContact(rig, c1_m_s=s["c1"], c2_m=s["c2"], c3_m=s["c3"], c4_m_s=s["c4"], b_n_s_m=s["b"],
                          x_contact_m=s["x_contact"], kappa_m2=s["kappa"], phi_n=s["phi"])


def _build_teach(rig, s: dict, ref: dict, scenario=None):
    from .teach import Teach

    return Teach(rig, kappa_m2=s["kappa"], phi_n=s["phi"], z_gain=s.get("z_gain", 2.0))


def _build_playback(rig, s: dict, ref: dict, scenario=None):
    from .playback import Playback

    return Playback(rig, recording=s.get("recording"), recording_cutoff_hz=s["recording_cutoff"],
                    law=s.get("law") or "pneumactl", kp=s["kp"], kv=s["kv"], eta=s["eta"],
                    gamma_viscous=s["gamma_viscous"], gamma_coulomb_pos=s["gamma_coulomb_pos"],
                    gamma_coulomb_neg=s["gamma_coulomb_neg"], model_mass_kg=s["model_mass"],
                    f_v_hat0_n_s_m=s["f_v_hat0"], f_cpos_hat0_n=s["f_cpos_hat0"], f_cneg_hat0_n=s["f_cneg_hat0"],
                    kappa_m2=s["kappa"], phi_n=s["phi"], fdot_filter_hz=s["fdot_filter"],
                    velocity_threshold_m_s=s["velocity_threshold"],
                    rest_band_m=math.inf if s.get("rest_band") is None else s["rest_band"])


def _build_oscillator(rig, s: dict, ref: dict, scenario=None):
    from .hop_energetic import OscillatorLaw

    return OscillatorLaw(rig, p_a0_pa=s["p_a0"], x_max_m=s["x_max"], lambda1=s["lambda1"], lambda2=s["lambda2"],
                         k2=s["k2"], charge_a_only=s.get("charge_a_only", True))


_FORCE_LOOP = (positive("kappa", "area"), positive("phi", "force"))


def _gain(name: str, equation: str):
    """A positive gain [1/s] of the energetic laws; ``equation``: where it enters (for the reader)."""
    return N(name, check=lambda v: v > 0, check_text="a positive")


_HOP_DESIGN = (positive("t_hop", "time"), positive("t_air", "time"),  # the design of ch. IV §3 (P_a0, E_d) ...
               positive("p_a0", "pressure", required=False),  # ... or refined values in its place
               positive("e_d", "energy", required=False))  # (`pneumactl design hop --refine`)
_CONTACT = non_negative("contact_height", "length")  # the foot below this height is on the ground
_LAW = C("law", ["pneumactl", "paper"], required=False)  # "paper": the literal law (pneumactl paper check)
# ch. III A1's pressure loops: lambda of Eq. (45) [1/s], K of Eq. (49) [kg/s], the boundary layer phi of sat(s/phi)
_PRESSURE_LOOP = (N("lambda", check=lambda v: v > 0, check_text="a positive"), non_negative("k_robust", "mass_flow"),
                  positive("phi", "pressure"))
_HOP_LAW = (_LAW, C("acceleration", ["pressures", "filtered"], required=False),  # x'' from Eq. (60) or the rig's filter
            B("keep_foot_down", required=False))  # no charging of chamber b that lifts the foot in stance

_MRAC_GAINS = (
    N("kp", check=lambda v: v > 0, check_text="a positive"),  # [1/s^2], Eq. (18)
    N("kv", check=lambda v: v > 0, check_text="a positive"),  # [1/s]
    N("eta", check=lambda v: v > 0, check_text="a positive"),  # [1/s], Eq. (25)
    N("gamma_viscous", check=lambda v: v >= 0, check_text="a non-negative"),  # Eq. (34)
    N("gamma_coulomb_pos", check=lambda v: v >= 0, check_text="a non-negative"),
    N("gamma_coulomb_neg", check=lambda v: v >= 0, check_text="a non-negative"),
    positive("model_mass", "mass"),
)
_MRAC_LOOP = (
    Q("f_v_hat0", "damping"), Q("f_cpos_hat0", "force"), Q("f_cneg_hat0", "force"),
    *_FORCE_LOOP, positive("fdot_filter", "frequency"), non_negative("velocity_threshold", "velocity"),
    non_negative("rest_band", "length", required=False),  # absent: no breakaway rule at rest
)

CONTROLLERS: dict[str, ControllerSpec] = {
    "mrac": ControllerSpec(
        "mrac", "MRAC position loop with friction adaptation over the SMC force loop (ch. II, Eq. 11-34)",
        "position",
        Section((*_MRAC_GAINS, non_negative("gravity_comp_mass", "mass"), *_MRAC_LOOP, _LAW)),
        _build_mrac),
    "force-smc": ControllerSpec(
        "force-smc", "sliding-mode actuator-force tracking, rod held (ch. II §3, Eq. 11-16)", "force",
        Section(_FORCE_LOOP), _build_force_smc),
    "hop-energetic": ControllerSpec(
        "hop-energetic", "energetic hopping with proportional valves: P_a tracks Eq. 44, x' tracks Eq. 50 "
        "(ch. IV, Eq. 44-59)", None,
        Section((*_HOP_DESIGN, _gain("lambda1", "Eq. 46"), _gain("lambda2", "Eq. 54"), _gain("k2", "Eq. 55"),
                 _CONTACT, *_HOP_LAW)),
        _build_hop_energetic),
    "hop-solenoid": ControllerSpec(
        "hop-solenoid", "energetic hopping with 3-position solenoid valves: Eq. 66 on chamber a, the switching "
        "law of ch. IV §6 on chamber b (Eq. 63-72)", None,
        Section((*_HOP_DESIGN, _gain("lambda2", "Eq. 54"),
                 positive("tau_b", "time"),  # Eq. (70): the linearised pressure response of chamber b
                 _CONTACT, *_HOP_LAW)),
        _build_hop_solenoid),
    "hop-raibert": ControllerSpec(
        "hop-raibert", "Raibert-style baseline: chamber a charged for a servoed thrust time from the bottom of the "
        "stance, exhausted in flight (no energy model)", None,
        Section((
            Q("apex", "length"),  # the desired housing apex (the hop height the servo holds)
            positive("k_height", "time_per_length"),  # thrust time per metre of apex error
            non_negative("t_thrust0", "time"), positive("t_thrust_max", "time"),
            positive("p_vent", "pressure"),  # chamber a is exhausted down to this in flight
            N("thrust_opening", required=False, check=lambda v: 0 < v <= 1, check_text="a fraction 0 < f <= 1 of"),
            _CONTACT,
        )),
        _build_hop_raibert),
    "passive-force": ControllerSpec(
        "passive-force", "passivity-based impact and force control: x_v' = -k0 (F_a - F_d) - k_d x_v, F_a from the "
        "pressures (ch. III, Eq. 23, 39, 42)", None,
        Section((
            N("k0", check=lambda v: v > 0, check_text="a positive"),  # [V/(N s)], Eq. (39)
            N("k_d", check=lambda v: v >= 0, check_text="a non-negative"),  # [1/s], Eq. (42); 0: the Fig. 3-8 law
            Q("f_d", "force"),  # the desired contact force
            Q("coulomb_compensation", "force"),  # ch. III §4: "a constant coulomb friction compensation"
        )),
        _build_passive_force, presses_on_a_wall=True),
    "pressure-smc": ControllerSpec(
        "pressure-smc", "sliding-mode pressure tracking of each chamber through its own 3-way valve: chamber a on "
        "the reference, b held (ch. III A1, Eq. 43-50)", "pressure",
        Section((*_PRESSURE_LOOP, positive("p_b_d", "pressure"), _LAW)),
        _build_pressure_smc),
    "impedance": ControllerSpec(
        "impedance", "impedance control without a load cell over the pressure loops: F_d of Eq. 53, set-points of "
        "Eq. 57 at a constant P_sum (ch. III A2, Eq. 51-57)", "position",
        Section((positive("m", "mass"), non_negative("b", "damping"), non_negative("k", "stiffness"),
                 positive("p_sum", "pressure"), *_PRESSURE_LOOP, _LAW)),
        _build_impedance),
    "sigmoid-contact": ControllerSpec(
        "sigmoid-contact", "contact without force feedback: a sigmoid velocity toward the estimated contact (Eq. 37), "
        "F_d of Eq. 38 over the ch. II force loop; the wall gets b C4 (ch. II A2)", None,
        Section((positive("c1", "velocity"), positive("c2", "length"), positive("c3", "length"),
                 positive("c4", "velocity"), positive("b", "damping"), Q("x_contact", "length"), *_FORCE_LOOP)),
        _build_sigmoid_contact, presses_on_a_wall=True),
    "teach": ControllerSpec(
        "teach", "teach mode on the 2-DOF arm: X cancels its friction and follows the hand, Z's force is twice the "
        "load cell (ch. II A3); the run's log is the recording", None,
        Section((*_FORCE_LOOP, N("z_gain", required=False, check=lambda v: v >= 0, check_text="a non-negative"))),
        _build_teach),
    "playback": ControllerSpec(
        "playback", "playback on the 2-DOF arm of a teach run's log: X replays the taught position (MRAC), Z the "
        "taught force (SMC) (ch. II A3); --from TEACH.mcap", None,
        Section((
            S("recording", required=False),  # the teach run's log (--from); required at build time
            positive("recording_cutoff", "frequency"),  # the recording's zero-lag low-pass, for its derivatives
            *_MRAC_GAINS, *_MRAC_LOOP,
            _LAW,  # "paper": Z replays the taught set-point alone; ours adds the operator's push
        )),
        _build_playback),
    "oscillator": ControllerSpec(
        "oscillator", "energetic horizontal oscillator: P_a tracks Eq. 44, x' tracks Eq. 76 for the E_d of Eq. 77 "
        "(ch. IV A1)", None,
        Section((
            positive("p_a0", "pressure"), positive("x_max", "length"),  # ch. IV A1: P_a0 and the amplitude
            _gain("lambda1", "Eq. 46"), _gain("lambda2", "Eq. 54"), _gain("k2", "Eq. 55"),
            B("charge_a_only", required=False),  # ch. IV A1: chamber a's law only for positive mass flow
        )),
        _build_oscillator),
    "open-loop": ControllerSpec(
        "open-loop", "per-valve steps and ramps from the scenario's [[command]] tables (rig characterisation)",
        None, Section((), required=False), _build_open_loop, plays_commands=True),
}


def controller_spec(name: str) -> ControllerSpec:
    from ..errors import UsageError

    if name not in CONTROLLERS:
        raise UsageError(f"unknown controller {name!r} (known: {', '.join(CONTROLLERS)})")
    return CONTROLLERS[name]

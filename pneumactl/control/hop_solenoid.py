"""Energetic hopping with on/off 3-position solenoid valves (ch. IV §6, Eq. 63-72).

The same energy targets as `hop_energetic` (P_ad(x) of Eq. 44, x_d'(x) of Eq. 50 from the design
of ch. IV §3), met with valves that can only charge, seal or exhaust. While the foot is on the
ground:
- chamber a is charged while it is under-pressurised, P_a < P_ad(x) (Eq. 66), else sealed;
- chamber b takes, of u_b in {P_b (seal), P_s (charge), P_atm (exhaust)} (Eq. 71), the first in
  that order whose candidate V' = s s' (Eq. 68) is not positive, s' from Eq. (67) with the jerk of
  Eq. (70) (the linearised pressure dynamics P_b' = (u_b - P_b) / tau_b); if none is, the one of
  the least V' (the switching law of §6).
In flight both valves are sealed.

pneumactl's change, a setting (`chamber_a = "stance-pump"`; the default "eq66" and `law = "paper"` keep
Eq. 66): after the first flight, chamber a is set once a stance rather than sample by sample
(`stance_pump`). Eq. (66) on a leaking chamber fires the valve's smallest shot (about a quarter of a's
air) every few hops at whatever phase the leak leaves it, so a's stiffness runs a five-hop cycle
(docs/solenoid-hopper.md).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel, njit
from .base import CONTROL_SIG, KernelController, check_drives, pack, part
from .hop_energetic import (
    A_A,
    A_B,
    CONTACT_Y,
    FOOT_LOAD_MIN,
    GAMMA,
    LAMBDA2,
    M_HOUSING,
    P_ATM,
    P_S,
    V_MID_A,
    VALVE_A,
    desired_motion,
    energetic_params,
    foot_load,
    housing_acceleration,
    law_changes,
)
from .measurement import P_A, P_B, X_M, XDOT, Y_M

SOLENOID_TERMS = ("p_ad_pa", "xdot_d_m_s", "xddot_d_m_s2", "s_m_s3", "contact", "vdot_seal", "vdot_charge",
                  "vdot_exhaust", "s_a", "s_b")
(T_PAD, T_XDD, T_XDDD, T_S, T_CONTACT, T_VSEAL, T_VCHARGE, T_VEXHAUST, T_SA, T_SB) = range(len(SOLENOID_TERMS))
CHAMBER_A_LAWS = ("eq66", "stance-pump")
# the law's own values (part 1 of its parameters) and its state
(TAU_B, PUMP, SHOT_S, VALVE_DELAY_S) = range(4)
(FLOWN, SHOT_LEFT, EXHAUST, LAST_E, E_RATE, LAST_XDOT) = range(6)
(IDLE, ARMED, EXHAUSTING, DONE) = (0.0, 1.0, 2.0, 3.0)  # the stance pump's exhaust
# the pump's shot: the valve's switching time and this much more (a solenoid opens only for a command
# longer than its switching time, plant/valve_set.py; 2 ms more is the shot measured in docs/solenoid-hopper.md)
SHOT_BEYOND_DELAY_S = 0.002
PUMP_EXHAUST_ABOVE_M = 0.0  # the upstroke's upper half: air let out there has given most of its work
E_RATE_FILTER = 0.3  # the first-order filter on d(P_a - P_ad)/dt whose value predicts the exhaust's end


@njit(cache=True)
def stance_pump(dt, x, xdot, pa, p_ad, law, state):
    """Chamber a's command in stance, once the hopper has flown (pneumactl's, not the paper's):
    at the bottom of the stance (x' turning upwards) one shot of the valve's smallest opening if
    P_a < P_ad(x) (Eq. 44), then above PUMP_EXHAUST_ABOVE_M in the upstroke an exhaust down to
    P_ad(x), whose command ends one switching delay early: when P_a - P_ad, extrapolated over the
    delay at its filtered rate, reaches zero (the valve goes on exhausting for the delay).
    Sealed otherwise. So a's air is set at the same phase of every hop."""
    out = 0.0
    if state[SHOT_LEFT] > 0.5 * dt:  # a shot under way
        state[SHOT_LEFT] -= dt
        out = 1.0
    elif state[LAST_XDOT] <= 0.0 < xdot and state[EXHAUST] == IDLE:  # the bottom of the stance
        if pa < p_ad:
            state[SHOT_LEFT] = law[SHOT_S] - dt
            out = 1.0
        state[EXHAUST] = ARMED
    e = pa - p_ad
    if out == 0.0:
        if state[EXHAUST] == ARMED and xdot > 0.0 and x > PUMP_EXHAUST_ABOVE_M:
            state[EXHAUST], state[LAST_E], state[E_RATE] = EXHAUSTING, e, 0.0
        if state[EXHAUST] == EXHAUSTING:
            state[E_RATE] += E_RATE_FILTER * ((e - state[LAST_E]) / dt - state[E_RATE])
            state[LAST_E] = e
            if e + min(state[E_RATE], 0.0) * law[VALVE_DELAY_S] > 0.0:
                out = -1.0
            else:
                state[EXHAUST] = DONE
    state[LAST_XDOT] = xdot
    return out


@njit(cache=True)
def hop_solenoid_step(dt, meas, prm, law, state, terms, command):
    x, xdot, pa, pb = meas[X_M], meas[XDOT], meas[P_A], meas[P_B]
    tau_b = law[TAU_B]
    xddot = housing_acceleration(meas, prm)
    p_ad, xdot_d, xddot_d, jerk_d = desired_motion(x, xdot, prm)
    contact = meas[Y_M] <= prm[CONTACT_Y]
    s = (xddot - xddot_d) + prm[LAMBDA2] * (xdot - xdot_d)  # Eq. (54), (67), ch. IV
    state_a = state_b = 0.0
    vdots = np.zeros(3)  # seal, charge, exhaust
    if contact:
        if law[PUMP] > 0.5 and state[FLOWN] > 0.5:
            state_a = stance_pump(dt, x, xdot, pa, p_ad, law, state)
        elif pa < p_ad:  # Eq. (66), ch. IV
            state_a = 1.0
        v_a = prm[V_MID_A] + prm[A_A] * x
        for k, u_b in enumerate((pb, prm[P_S], prm[P_ATM])):  # Eq. (71), ch. IV
            jerk = (-prm[GAMMA] * pa * prm[A_A] * xdot / v_a * prm[A_A]
                    - (u_b - pb) / tau_b * prm[A_B]) / prm[M_HOUSING]  # Eq. (70), ch. IV
            vdots[k] = s * ((jerk - jerk_d) + prm[LAMBDA2] * (xddot - xddot_d))  # Eq. (68), ch. IV
        if vdots[0] <= 0.0:  # the switching law of ch. IV §6: seal first, then charge, then exhaust
            state_b = 0.0
        elif vdots[1] <= 0.0:
            state_b = 1.0
        elif vdots[2] <= 0.0:
            state_b = -1.0
        else:
            state_b = (0.0, 1.0, -1.0)[int(np.argmin(vdots))]
        if state_b > 0.0 and foot_load(pa, pb, prm) < prm[FOOT_LOAD_MIN]:
            state_b = 0.0  # pneumactl's keep-the-foot-down rule (not the paper's): see hop_energetic.foot_load
    else:  # in flight: the next stance's pump starts afresh
        state[FLOWN], state[SHOT_LEFT], state[EXHAUST], state[LAST_XDOT] = 1.0, 0.0, IDLE, xdot
    i_a = int(prm[VALVE_A])
    command[i_a], command[1 - i_a] = state_a, state_b
    terms[T_PAD], terms[T_XDD], terms[T_XDDD], terms[T_S] = p_ad, xdot_d, xddot_d, s
    terms[T_CONTACT] = 1.0 if contact else 0.0
    terms[T_VSEAL], terms[T_VCHARGE], terms[T_VEXHAUST] = vdots[0], vdots[1], vdots[2]
    terms[T_SA], terms[T_SB] = state_a, state_b


@kernel(CONTROL_SIG)
def hop_solenoid_kernel(t, dt, meas, prm, state, terms, command):
    hop_solenoid_step(dt, meas, part(prm, 0), part(prm, 1), state, terms, command)


class HopSolenoid(KernelController):
    """The hopper of ch. IV §6 on two Numatics 3-position solenoid valves."""

    name = "hop-solenoid"

    def __init__(self, rig, *, t_hop_s: float, t_air_s: float, lambda2: float, tau_b_s: float,
                 contact_height_m: float, law: str = "pneumactl", acceleration: str = "pressures",
                 keep_foot_down: bool = True, p_a0_pa: float | None = None, e_d_j: float | None = None,
                 chamber_a: str = "eq66"):
        from ..errors import UsageError
        from .hop_energetic import flown_design

        check_drives(self.name, rig, valves=2, plants=("hopper",))
        if {vb.connection for vb in rig.valves} != {"3-way-a", "3-way-b"} or not all(vb.is_solenoid
                                                                                     for vb in rig.valves):
            raise UsageError(f"controller {self.name} cannot drive rig {rig.name}: it needs a 3-position solenoid "
                             "valve on each chamber (3-way-a and 3-way-b)")
        p_a0, p_b0, e_d = flown_design(self.name, rig, t_hop_s, t_air_s, p_a0_pa, e_d_j)
        p = energetic_params(rig, p_a0=p_a0, p_b0=p_b0, e_d=e_d, g=rig.gravity_m_s2,
                             lambda1=math.nan, lambda2=lambda2, k2=math.nan, contact_height_m=contact_height_m,
                             discharge=False, **law_changes(law, acceleration, keep_foot_down))
        if law == "paper":
            chamber_a = "eq66"
        switching_s = max(vb.valve.switching_time_s for vb in rig.valves)  # the datasheet's, as the law knows it
        self._prm = pack(p, np.array([tau_b_s, 1.0 if chamber_a == "stance-pump" else 0.0,
                                      switching_s + SHOT_BEYOND_DELAY_S, switching_s]))
        by_conn = {vb.connection: vb.command_field for vb in rig.valves}
        self.term_names = SOLENOID_TERMS[:T_SA] + (by_conn["3-way-a"], by_conn["3-way-b"])
        self.log_channels = {
            "/controller/reference": ("p_ad_pa", "xdot_d_m_s", "xddot_d_m_s2"),
            "/controller/command": tuple(vb.command_field for vb in rig.valves),
            "/controller/estimate": ("s_m_s3", "contact", "vdot_seal", "vdot_charge", "vdot_exhaust"),
        }
        self.terms = np.zeros(len(SOLENOID_TERMS))
        self._state = np.zeros(6)
        self._command = np.zeros(2)
        self._kernel = hop_solenoid_kernel
        self.settings = dict(t_hop_s=t_hop_s, t_air_s=t_air_s, lambda2=lambda2, tau_b_s=tau_b_s,
                             contact_height_m=contact_height_m, law=law, acceleration=acceleration,
                             keep_foot_down=keep_foot_down, p_a0_pa=p_a0, p_b0_pa=p_b0, e_d_j=e_d,
                             chamber_a=chamber_a)
        self.t_s = 0.0

    def reset(self) -> None:
        super().reset()
        self._state[:] = 0.0  # (the stance pump's: not flown yet)


# --- the law's declaration (control/spec.py) ----------------------------------------------------
from ..rig.schema import C, Section, positive  # noqa: E402
from .hop_energetic import CONTACT, HOP_DESIGN, HOP_LAW, gain, law_settings  # noqa: E402
from .spec import ControllerSpec  # noqa: E402


def _build(rig, s, ref: dict, scenario=None):
    return HopSolenoid(rig, t_hop_s=s.t_hop, t_air_s=s.t_air, lambda2=s.lambda2, tau_b_s=s.tau_b,
                       contact_height_m=s.contact_height, chamber_a=s.chamber_a or "eq66", **law_settings(s, rig))


SPEC = ControllerSpec(
    "hop-solenoid", "energetic hopping with 3-position solenoid valves: Eq. 66 on chamber a, the switching law of "
    "ch. IV §6 on chamber b (Eq. 63-72)", None,
    Section((*HOP_DESIGN, gain("lambda2", "Eq. 54"),
             positive("tau_b", "time"),  # Eq. (70): the linearised pressure response of chamber b
             CONTACT, *HOP_LAW, C("chamber_a", list(CHAMBER_A_LAWS), required=False))), _build,
    default_scenario="hop-solenoid-case-2")

"""A Raibert-style hopping baseline (the thrust-and-exhaust scheme ch. IV §1 names and does not
run; Raibert, *Legged Robots That Balance*, 1986, ch. 2).

Chamber a is the leg's air spring. A hop is a fixed sequence keyed to the foot and the housing:
- touchdown: the thrust time is servoed to the desired housing apex from the apex of the flight
  just ended, t_thrust += k_h (h_d - x_apex), within 0 ... t_thrust_max (Raibert's hop-height loop);
  a stance that rebounds without lifting off counts as a hop that reached its stance apex;
- compression (the housing moving down): chamber a sealed, the air spring takes the landing;
- thrust (from the bottom, x' >= 0, for t_thrust): chamber a charged from the supply (a solenoid
  open, a proportional valve at `thrust_opening` of its travel);
- then sealed to lift-off;
- flight: chamber a exhausted down to the vent pressure P_vent it lands on, then sealed.
Chamber b stays sealed on its initial charge throughout (the return spring). There is no energy
model: the height loop finds by trial, hop after hop, the thrust that replaces what a hop loses.
"""

from __future__ import annotations

import numpy as np

from .._jit import kernel
from .base import CONTROL_SIG, KernelController, check_drives
from .measurement import P_A, X_M, XDOT, Y_M

(CONTACT_Y, H_D, K_H, T_THRUST0, T_THRUST_MAX, P_VENT, A_CHARGE, A_SEAL, A_EXHAUST, B_SEAL, VALVE_A,
 N_PRM) = range(12)
FLIGHT, COMPRESSION, THRUST, SEALED = 0.0, 1.0, 2.0, 3.0
S_PHASE, S_T_THRUST, S_T_START, S_APEX, N_STATE = range(5)
RAIBERT_TERMS = ("phase", "t_thrust_s", "apex_m", "u_a", "u_b")


@kernel(CONTROL_SIG)
def hop_raibert_kernel(t, dt, meas, prm, state, terms, command):
    x, xdot, pa = meas[X_M], meas[XDOT], meas[P_A]
    contact = meas[Y_M] <= prm[CONTACT_Y]
    phase = state[S_PHASE]
    u_a = prm[A_SEAL]
    if phase != COMPRESSION:
        state[S_APEX] = max(state[S_APEX], x)  # the highest the housing got since the thrust began
    if not contact:
        phase = FLIGHT
        if pa > prm[P_VENT]:
            u_a = prm[A_EXHAUST]  # exhaust in flight down to the landing pressure
    else:
        # touchdown, or a stance that rebounded without lifting off: the hop-height servo on the apex reached
        if phase == FLIGHT or (phase == SEALED and xdot < 0.0):
            state[S_T_THRUST] = min(max(state[S_T_THRUST] + prm[K_H] * (prm[H_D] - state[S_APEX]), 0.0),
                                    prm[T_THRUST_MAX])
            phase = COMPRESSION
        if phase == COMPRESSION and xdot >= 0.0:  # the bottom of the stance
            phase, state[S_T_START], state[S_APEX] = THRUST, t, x
        if phase == THRUST and t - state[S_T_START] >= state[S_T_THRUST]:
            phase = SEALED
        if phase == THRUST:
            u_a = prm[A_CHARGE]
    state[S_PHASE] = phase
    i_a = int(prm[VALVE_A])
    command[i_a], command[1 - i_a] = u_a, prm[B_SEAL]
    terms[0], terms[1], terms[2], terms[3], terms[4] = phase, state[S_T_THRUST], state[S_APEX], u_a, prm[B_SEAL]


def _commands(vb, charge_opening: float = 1.0) -> tuple[float, float, float]:
    """(charge, seal, exhaust) for a valve: -1/0/+1 for a solenoid; for a proportional valve
    `charge_opening` of the way from the null to the far end, the null, and the near end (a
    3-way valve: more volts, more supply)."""
    if vb.is_solenoid:
        return 1.0, 0.0, -1.0
    v = vb.valve
    return v.null_voltage_v + charge_opening * (v.max_voltage_v - v.null_voltage_v), v.null_voltage_v, v.min_voltage_v


class HopRaibert(KernelController):
    """Thrust for a servoed time in stance, exhaust in flight; proportional or solenoid valves."""

    name = "hop-raibert"

    def __init__(self, rig, *, apex_m: float, k_height_s_m: float, t_thrust0_s: float, t_thrust_max_s: float,
                 p_vent_pa: float, contact_height_m: float, thrust_opening: float = 1.0):
        from ..errors import UsageError

        check_drives(self.name, rig, valves=2, plants=("hopper",))
        if {vb.connection for vb in rig.valves} != {"3-way-a", "3-way-b"}:
            raise UsageError(f"controller {self.name} cannot drive rig {rig.name}: it needs one 3-way valve per "
                             "chamber (3-way-a and 3-way-b)")
        if not t_thrust0_s <= t_thrust_max_s:
            raise UsageError(f"controller {self.name}: t_thrust0 ({t_thrust0_s:g} s) exceeds t_thrust_max "
                             f"({t_thrust_max_s:g} s)")
        by_conn = {vb.connection: vb for vb in rig.valves}
        p = np.zeros(N_PRM)
        p[CONTACT_Y], p[H_D], p[K_H] = contact_height_m, apex_m, k_height_s_m
        p[T_THRUST0], p[T_THRUST_MAX], p[P_VENT] = t_thrust0_s, t_thrust_max_s, p_vent_pa
        # a proportional valve thrusts part-open: at full opening the thrust lasts a few control steps and the
        # height servo can only step it by whole ones
        p[A_CHARGE], p[A_SEAL], p[A_EXHAUST] = _commands(by_conn["3-way-a"], thrust_opening)
        p[B_SEAL] = _commands(by_conn["3-way-b"])[1]
        p[VALVE_A] = [vb.connection for vb in rig.valves].index("3-way-a")
        self.params = self._prm = p
        self.term_names = RAIBERT_TERMS[:3] + (by_conn["3-way-a"].command_field, by_conn["3-way-b"].command_field)
        self.log_channels = {
            "/controller/command": tuple(vb.command_field for vb in rig.valves),
            "/controller/estimate": ("phase", "t_thrust_s", "apex_m"),
        }
        self.terms = np.zeros(len(RAIBERT_TERMS))
        self._state = np.zeros(N_STATE)
        self._command = np.zeros(2)
        self._kernel = hop_raibert_kernel
        self.settings = dict(apex_m=apex_m, k_height_s_m=k_height_s_m, t_thrust0_s=t_thrust0_s,
                             t_thrust_max_s=t_thrust_max_s, p_vent_pa=p_vent_pa, contact_height_m=contact_height_m,
                             thrust_opening=thrust_opening)
        self.reset()

    def reset(self) -> None:
        super().reset()
        # at rest on the ground: the first "bottom" is now, so the first thrust starts the first hop
        self._state[:] = 0.0
        self._state[S_PHASE], self._state[S_T_THRUST] = COMPRESSION, self._prm[T_THRUST0]


# --- the law's declaration (control/spec.py) ----------------------------------------------------
from ..rig.schema import N, Q, Section, non_negative, positive  # noqa: E402
from .hop_energetic import CONTACT  # noqa: E402
from .spec import ControllerSpec  # noqa: E402


def _build(rig, s, ref: dict, scenario=None):
    return HopRaibert(rig, apex_m=s.apex, k_height_s_m=s.k_height, t_thrust0_s=s.t_thrust0,
                      t_thrust_max_s=s.t_thrust_max, p_vent_pa=s.p_vent, contact_height_m=s.contact_height,
                      thrust_opening=1.0 if s.thrust_opening is None else s.thrust_opening)


SPEC = ControllerSpec(
    "hop-raibert", "Raibert-style baseline: chamber a charged for a servoed thrust time from the bottom of the "
    "stance, exhausted in flight (no energy model)", None,
    Section((
        Q("apex", "length"),  # the desired housing apex (the hop height the servo holds)
        positive("k_height", "time_per_length"),  # thrust time per metre of apex error
        non_negative("t_thrust0", "time"), positive("t_thrust_max", "time"),
        positive("p_vent", "pressure"),  # chamber a is exhausted down to this in flight
        N("thrust_opening", required=False, check=lambda v: 0 < v <= 1, check_text="a fraction 0 < f <= 1 of"),
        CONTACT,
    )), _build, default_scenario="hop-raibert-case-2")

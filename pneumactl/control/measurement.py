"""What a controller sees: sensor values in SI after scaling and filtering.

The same pipeline runs behind the simulator and behind every DAQ driver: raw SI
readings (volts already scaled through the recipe) go in, a measurement vector
comes out.  Velocity and acceleration come from first-order differentiating
filters, as on the paper's rig (ch. II §5: "a 20 dB roll-off at 33 Hz" for
velocity from position, "at 30 Hz" for acceleration from velocity).
"""

from __future__ import annotations

import math

import numpy as np
from .._jit import njit

# measurement vector fields (all SI); the names are the log's field names
MEAS_FIELDS = ("t_s", "x_m", "xdot_m_s", "xddot_m_s2", "p_a_pa", "p_b_pa", "f_a_n", "f_ext_n", "y_m")
T_S, X_M, XDOT, XDDOT, P_A, P_B, F_A, F_EXT, Y_M = range(len(MEAS_FIELDS))
N_MEAS = len(MEAS_FIELDS)

# what each sensor's `measures` feeds
SLOT_OF = {"x": X_M, "p_a": P_A, "p_b": P_B, "f_ext": F_EXT, "y": Y_M}

# pipeline parameters
(W_VEL, W_ACC, A_A, A_B, P_ATM, N_PIPE_PARAM) = range(6)
# pipeline state
(PREV_X, PREV_V, VEL, ACC, STARTED, N_PIPE_STATE) = range(6)


@njit(cache=True)
def differentiate(x, prev_x, prev_y, w_c, dt):
    """One step of y = s w_c / (s + w_c) x, discretised with Tustin's rule."""
    k = 2.0 / dt
    return ((k - w_c) * prev_y + w_c * k * (x - prev_x)) / (k + w_c)


@njit(cache=True)
def pipeline_step(raw, slots, t_s, state, prm, dt, meas):
    """raw[i] is sensor i in SI; slots[i] the measurement field it feeds."""
    for i in range(meas.shape[0]):
        meas[i] = 0.0
    for i in range(raw.shape[0]):
        meas[slots[i]] = raw[i]
    meas[T_S] = t_s
    x = meas[X_M]
    if state[STARTED] < 0.5:
        state[PREV_X] = x
        state[PREV_V] = 0.0
        state[VEL] = 0.0
        state[ACC] = 0.0
        state[STARTED] = 1.0
    vel = differentiate(x, state[PREV_X], state[VEL], prm[W_VEL], dt)  # ch. II §5: 33 Hz roll-off
    acc = differentiate(vel, state[PREV_V], state[ACC], prm[W_ACC], dt)  # ch. II §5: 30 Hz roll-off
    state[PREV_X], state[PREV_V], state[VEL], state[ACC] = x, vel, vel, acc
    meas[XDOT] = vel
    meas[XDDOT] = acc
    meas[F_A] = meas[P_A] * prm[A_A] - meas[P_B] * prm[A_B] - prm[P_ATM] * (prm[A_A] - prm[A_B])  # Eq. (3), ch. II


class MeasurementPipeline:
    """Scaled sensor readings -> the measurement vector of `MEAS_FIELDS`."""

    def __init__(self, rig):
        self.sensor_names = tuple(rig.sensors)
        slots = []
        for name in self.sensor_names:
            measures = rig.sensors[name].measures
            if measures not in SLOT_OF:
                raise ValueError(f"sensor {name}: cannot use measures = {measures!r}")
            slots.append(SLOT_OF[measures])
        self.slots = np.array(slots, dtype=np.int64)
        self.params = np.zeros(N_PIPE_PARAM)
        self.params[W_VEL] = 2.0 * math.pi * rig.filters.velocity_cutoff_hz
        self.params[W_ACC] = 2.0 * math.pi * rig.filters.acceleration_cutoff_hz
        self.params[A_A], self.params[A_B] = rig.cylinder.a_a_m2, rig.cylinder.a_b_m2
        self.params[P_ATM] = rig.air.p_atm_pa
        self.state = np.zeros(N_PIPE_STATE)
        self.meas = np.zeros(N_MEAS)

    def reset(self) -> None:
        self.state[:] = 0.0

    def update(self, raw_si: np.ndarray, t_s: float, dt_s: float) -> np.ndarray:
        pipeline_step(raw_si, self.slots, t_s, self.state, self.params, dt_s, self.meas)
        return self.meas

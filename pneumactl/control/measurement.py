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
# a plant's measurement fields beyond these (the 2-DOF arm's Z axis) follow them; a position
# field "<q>_m" followed by "<q>dot_m_s" and "<q>ddot_m_s2" is differentiated like x

# pipeline parameters
(W_VEL, W_ACC, A_A, A_B, P_ATM, SECOND_AXIS, N_PIPE_PARAM) = range(7)
# pipeline state
(PREV_X, PREV_V, VEL, ACC, STARTED, PREV_Z, PREV_ZV, ZVEL, ZACC, N_PIPE_STATE) = range(10)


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
    z_slot = int(prm[SECOND_AXIS])
    if z_slot > 0:  # the second axis's position, velocity and acceleration fields
        z = meas[z_slot]
        if state[STARTED] < 1.5:
            state[PREV_Z] = z
            state[STARTED] = 2.0
        zvel = differentiate(z, state[PREV_Z], state[ZVEL], prm[W_VEL], dt)
        zacc = differentiate(zvel, state[PREV_ZV], state[ZACC], prm[W_ACC], dt)
        state[PREV_Z], state[PREV_ZV], state[ZVEL], state[ZACC] = z, zvel, zvel, zacc
        meas[z_slot + 1] = zvel
        meas[z_slot + 2] = zacc
    meas[F_A] = meas[P_A] * prm[A_A] - meas[P_B] * prm[A_B] - prm[P_ATM] * (prm[A_A] - prm[A_B])  # Eq. (3), ch. II


SECOND_AXIS_FIELDS = ("z_m", "zdot_m_s", "zddot_m_s2", "p_c_pa", "p_d_pa", "f_z_n")


def extra_measurement_fields(rig) -> tuple[str, ...]:
    """Fields a rig's measurement has beyond MEAS_FIELDS: a 2-DOF rig's Z axis (chambers c, d and
    its load cell)."""
    return SECOND_AXIS_FIELDS if getattr(rig, "axis_z", None) is not None else ()


class MeasurementPipeline:
    """Scaled sensor readings -> the measurement vector of `MEAS_FIELDS`."""

    def __init__(self, rig):
        self.sensor_names = tuple(rig.sensors)
        extra_fields = extra_measurement_fields(rig)
        self.fields = MEAS_FIELDS + tuple(extra_fields)
        slot_of = dict(SLOT_OF)
        for i, f in enumerate(extra_fields):
            slot_of[f.rsplit("_", 1)[0]] = N_MEAS + i
        slots = []
        for name in self.sensor_names:
            measures = rig.sensors[name].measures
            if measures not in slot_of:
                from ..errors import UsageError

                raise UsageError(f"rig {rig.name}: sensor {name} measures {measures!r}, which the {rig.plant} plant "
                                 "does not have")
            slots.append(slot_of[measures])
        self.slots = np.array(slots, dtype=np.int64)
        self.params = np.zeros(N_PIPE_PARAM)
        self.params[W_VEL] = 2.0 * math.pi * rig.filters.velocity_cutoff_hz
        self.params[W_ACC] = 2.0 * math.pi * rig.filters.acceleration_cutoff_hz
        self.params[A_A], self.params[A_B] = rig.cylinder.a_a_m2, rig.cylinder.a_b_m2
        self.params[P_ATM] = rig.air.p_atm_pa
        axes = [N_MEAS + i for i, f in enumerate(extra_fields) if f.endswith("_m") and
                extra_fields[i + 1:i + 2] == (f[:-2] + "dot_m_s",)]
        self.params[SECOND_AXIS] = axes[0] if axes else 0
        self.state = np.zeros(N_PIPE_STATE)
        self.meas = np.zeros(len(self.fields))

    def reset(self) -> None:
        self.state[:] = 0.0

    def update(self, raw_si: np.ndarray, t_s: float, dt_s: float) -> np.ndarray:
        pipeline_step(raw_si, self.slots, t_s, self.state, self.params, dt_s, self.meas)
        return self.meas

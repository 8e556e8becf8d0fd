"""The simulated rig's valves: one command per valve in, one opening per chamber out.

A proportional valve takes volts: saturation at its input range, its spool dynamics (a
first-order lag of the recipe's time constant, or a second-order one from a datasheet
bandwidth and damping), then the plant's own voltage -> area map (a measured flow table where
the rig gives one, ch. II A1, else the valve recipe's model). A 4-way valve opens (A, -A) on
chambers (a, b), Eq. (6)-(8), ch. II; a valve used as 3-way opens A on its one chamber.

An on/off 3-position solenoid (ch. IV §6, Eq. 71) takes -1 / 0 / +1 (exhaust / seal / charge)
and reaches that state one switching time after the command changes; its flow is ISO 6358
through the conductance C, critical ratio b and index m of its recipe.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

from .._jit import njit
from ..physics import kernels
from .base import COEF, ISO_B, ISO_M, LAW, LAW_ISO6358, LAW_ORIFICE, OPENING

# valve parameter columns
(KIND, CH_POS, CH_NEG, SPOOL_ORDER, TAU, W_N, ZETA, DELAY, N_VPRM) = range(9)
KIND_PROPORTIONAL, KIND_SOLENOID = 0.0, 1.0
# valve state columns: proportional (spool volts, spool rate); solenoid (state, pending state, time left)
(V_POS, V_RATE, V_LEFT, N_VSTATE) = range(4)
LUT_POINTS = 4001
SECOND_ORDER_SUBSTEPS = 8
# a first-order spool this close to its command (0.4 pm of an MPYE's 2 mm travel) has arrived: without
# it the lag approaches the null forever and a closed valve's orifice law runs in every derivative
SPOOL_SETTLED_V = 1e-9


@njit(cache=True)
def spool_lag(u_cmd, u_state, dt, tau):
    """A first-order spool (time constant tau) driven by a command held over dt: the step's mean
    input (what the orifice sees on average) and the input at its end. tau = 0: no lag."""
    if tau <= 0.0 or abs(u_state - u_cmd) < SPOOL_SETTLED_V:
        return u_cmd, u_cmd  # settled: exactly at the command (a closed valve then passes nothing at all)
    e = math.exp(-dt / tau)
    return u_cmd + (u_state - u_cmd) * tau / dt * (1.0 - e), u_cmd + (u_state - u_cmd) * e


@njit(cache=True)
def spool_second_order(u_cmd, state, dt, w_n, zeta):
    """u'' = w_n^2 (u_cmd - u) - 2 zeta w_n u' over dt (semi-implicit Euler sub-steps): the mean input."""
    h = dt / SECOND_ORDER_SUBSTEPS
    total = 0.0
    for _ in range(SECOND_ORDER_SUBSTEPS):
        state[V_RATE] += h * (w_n * w_n * (u_cmd - state[V_POS]) - 2.0 * zeta * w_n * state[V_RATE])
        state[V_POS] += h * state[V_RATE]
        total += state[V_POS]
    return total / SECOND_ORDER_SUBSTEPS


@njit(cache=True)
def solenoid_opening(command, state, dt, delay):
    """The mean opening over dt of a solenoid commanded to ``command`` (-1, 0, +1)."""
    target = float(round(min(max(command, -1.0), 1.0)))
    if target != state[V_RATE]:  # a new command: the coil switches after the delay
        state[V_RATE] = target
        state[V_LEFT] = delay
    if state[V_LEFT] >= dt:
        state[V_LEFT] -= dt
        return state[V_POS]
    frac = state[V_LEFT] / dt
    mean = state[V_POS] * frac + state[V_RATE] * (1.0 - frac)
    state[V_POS] = state[V_RATE]
    state[V_LEFT] = 0.0
    return mean


@njit(cache=True)
def actuate(command, vprm, vstate, lut_u, lut_a, dt, ideal_area, cin):
    """Commands held over dt -> each chamber's opening (cin[:, OPENING]); returns valve 0's
    mean area or opening. ``ideal_area`` (not NaN): valve 0 opens exactly that area (no
    saturation, no lag: a scenario's valve_saturation = false)."""
    for c in range(cin.shape[0]):
        cin[c, OPENING] = 0.0
    first = 0.0
    for v in range(vprm.shape[0]):
        if vprm[v, KIND] == KIND_PROPORTIONAL:
            u = min(max(command[v], lut_u[v, 0]), lut_u[v, -1])  # valve saturation
            if vprm[v, SPOOL_ORDER] == 2.0:
                u_mean = spool_second_order(u, vstate[v], dt, vprm[v, W_N], vprm[v, ZETA])
            else:
                u_mean, vstate[v, V_POS] = spool_lag(u, vstate[v, V_POS], dt, vprm[v, TAU])
            area = kernels.interp(u_mean, lut_u[v], lut_a[v])
            if v == 0 and not math.isnan(ideal_area):
                area = ideal_area
        else:
            area = solenoid_opening(command[v], vstate[v], dt, vprm[v, DELAY])
        if v == 0:
            first = area
        if vprm[v, CH_POS] >= 0.0:
            cin[int(vprm[v, CH_POS]), OPENING] += area
        if vprm[v, CH_NEG] >= 0.0:
            cin[int(vprm[v, CH_NEG]), OPENING] -= area  # A_b = -A_v, Eq. (7), ch. II
    return first


def plant_area_table(rig, binding) -> tuple[np.ndarray, np.ndarray]:
    """A proportional valve's voltage grid and the simulated plant's signed area on it. With
    [simulated_plant] valve_characteristic the area comes from the measured flow (ch. II A1,
    Table 2-2), not from the catalogue model the controller uses: A(u) = Q_meas(u) rho /
    Psi(P_u, P_d) at the table's test conditions (Eq. 35, ch. II, solved for the area), mirrored
    about the null for the other direction."""
    sp = rig.simulated_plant
    test, version = (), None
    if sp.valve_characteristic:
        test = tuple(sorted((e.key.split(".", 1)[1], e.value) for e in binding.valve_entries))
        stat = Path(sp.valve_characteristic).stat()
        version = (stat.st_mtime_ns, stat.st_size)  # (the table file as it is now)
    args = (binding.valve, sp.valve_null_offset_v, sp.valve_characteristic, test, sp.valve_flow_scale, version)
    try:
        return _plant_area_table(*args)
    except TypeError:  # a value that cannot be a cache key: made afresh
        return _plant_area_table.__wrapped__(*args)


@functools.lru_cache(maxsize=64)
def _plant_area_table(valve, shift: float, table_path, test: tuple, flow_scale: float, version):
    """`plant_area_table` of these values, made once (read-only): a sweep builds the valves for
    every sample, and the table (4001 points through Eq. 9) was 7 % of an evaluation's overhead under cProfile."""
    from ..physics.orifice import psi

    u = np.linspace(valve.min_voltage_v, valve.max_voltage_v, LUT_POINTS)
    # a null error: the plant's spool sits where the law's would at u - offset
    area = np.asarray(valve.area(u - shift), dtype=float)
    if table_path:
        from ..rig.flow_table import load_flow_table

        test = dict(test)
        table = load_flow_table(table_path, test["reference_density"])
        order = np.argsort(table.voltage_v)
        v_meas = table.voltage_v[order]
        a_meas = (np.abs(table.measured_flow_m3_s[order]) * test["reference_density"]
                  / psi(test["nominal_p_up"], test["nominal_p_down"], valve.discharge_coefficient,
                        test["nominal_temperature"]))  # Eq. (35), ch. II, for the area
        null = valve.null_voltage_v
        d = np.abs(u - shift - null)
        area = np.sign(u - shift - null) * np.interp(null + d, v_meas, a_meas, left=0.0, right=a_meas[-1])
    area = np.ascontiguousarray(area * flow_scale)
    u.setflags(write=False)
    area.setflags(write=False)
    return u, area


class ValveSet:
    """Every valve of a rig as the simulated plant has them, and the chambers they feed."""

    def __init__(self, rig, chambers: tuple[str, ...]):
        self.names = tuple(vb.name for vb in rig.valves)
        n = len(rig.valves)
        self.params = np.full((n, N_VPRM), -1.0)
        self.state = np.zeros((n, N_VSTATE))
        self.lut_u = np.zeros((n, LUT_POINTS))
        self.lut_a = np.zeros((n, LUT_POINTS))
        self.safe = np.array([vb.safe_command for vb in rig.valves])
        self.null = np.array([0.0 if vb.is_solenoid else vb.valve.null_voltage_v for vb in rig.valves])
        self.chamber_setup = np.zeros((len(chambers), 5))  # LAW, COEF, ISO_B, ISO_M per chamber
        sp = rig.simulated_plant
        for i, vb in enumerate(rig.valves):
            offset = 2 * ("xz".index(vb.axis))  # chambers a, b of axis x; c, d of axis z
            served = {"4-way": (0, 1), "3-way-a": (0, -1), "3-way-b": (1, -1)}[vb.connection]
            pos, neg = (offset + served[0], offset + served[1] if served[1] >= 0 else -1)
            if pos >= len(chambers) or neg >= len(chambers):
                from ..errors import UsageError

                raise UsageError(f"rig {rig.name}: valve {vb.name} drives a chamber the {rig.plant} plant lacks")
            self.params[i, CH_POS], self.params[i, CH_NEG] = pos, neg
            v = vb.valve
            if vb.is_solenoid:
                self.params[i, KIND], self.params[i, DELAY] = KIND_SOLENOID, v.switching_time_s
                self.lut_u[i] = np.linspace(-1.0, 1.0, LUT_POINTS)
                self.lut_a[i] = self.lut_u[i]
                law = (LAW_ISO6358, v.sonic_conductance_m3_s_pa * sp.valve_flow_scale, v.critical_ratio, v.subsonic_index)
            else:
                self.params[i, KIND] = KIND_PROPORTIONAL
                self.lut_u[i], self.lut_a[i] = plant_area_table(rig, vb)
                tau = sp.spool_time_constant_s
                if tau is None:
                    tau = getattr(v, "spool_time_constant_s", 0.0)
                bandwidth = getattr(v, "spool_bandwidth_hz", 0.0)
                self.params[i, TAU] = tau
                if bandwidth > 0.0 and sp.spool_time_constant_s is None:
                    self.params[i, SPOOL_ORDER] = 2.0
                    self.params[i, W_N], self.params[i, ZETA] = 2.0 * math.pi * bandwidth, v.spool_damping
                else:
                    self.params[i, SPOOL_ORDER] = 1.0
                law = (LAW_ORIFICE, v.discharge_coefficient, 0.0, 0.0)
            for c in (pos, neg):
                if c >= 0:
                    self.chamber_setup[c, :4] = law
        self.reset()

    def reset(self, closed: bool = False) -> None:
        """Every valve at its safe command (a spool at the safe voltage, a solenoid in its safe
        state: a rig before a run), or ``closed`` (spools at their null, solenoids sealed: a plant
        at rest holding the pressures it starts with, as an offline scenario begins)."""
        start = np.where(self.params[:, KIND] == KIND_SOLENOID, 0.0, self.null) if closed else self.safe
        self.state[:] = 0.0
        self.state[:, V_POS] = start
        self.state[:, V_RATE] = np.where(self.params[:, KIND] == KIND_SOLENOID, start, 0.0)

    def prepare(self, cin: np.ndarray) -> None:
        """Write each chamber's flow law into the plant's chamber_in rows."""
        cin[:, LAW], cin[:, COEF], cin[:, ISO_B], cin[:, ISO_M] = (self.chamber_setup[:, 0], self.chamber_setup[:, 1],
                                                                   self.chamber_setup[:, 2], self.chamber_setup[:, 3])

    def saturate(self, commands) -> np.ndarray:
        """The commands as the valves take them: volts clipped to the input range, states rounded."""
        out = np.empty(len(self.names))
        for i in range(len(self.names)):
            c = float(commands[i])
            if self.params[i, KIND] == KIND_SOLENOID:
                out[i] = float(round(min(max(c, -1.0), 1.0))) if math.isfinite(c) else self.safe[i]
            else:
                out[i] = min(max(c, self.lut_u[i, 0]), self.lut_u[i, -1]) if math.isfinite(c) else self.safe[i]
        return out

    def actuate(self, commands: np.ndarray, dt_s: float, cin: np.ndarray) -> float:
        return actuate(np.ascontiguousarray(commands, dtype=float), self.params, self.state, self.lut_u, self.lut_a,
                       dt_s, math.nan, cin)

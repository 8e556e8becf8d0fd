"""The fixed-step simulation engine.

The controller runs at the rig's control rate with zero-order hold; the plant is
integrated with fixed RK4 sub-steps at the scenario's sub-step rate.  Every step
goes through the same path a live rig does: plant truth -> sensor volts (noise,
ADC quantisation) -> recipe scaling -> filters -> controller -> valve command
volts -> valve saturation -> orifice area -> plant.

Results come in blocks of about one second of simulated time, so a log writer
can take them as they are made; `simulate` gathers them into arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Iterator

import numpy as np
from .._jit import njit

from ..control.compiled import controller_step
from ..control.measurement import MEAS_FIELDS, MeasurementPipeline, pipeline_step
from ..control.registry import controller_spec
from ..log import schemas
from ..plant.cylinder import (MASS, M_SUPPLY, P_A, P_B, X, XDOT, CylinderPlant, CylinderPlantParams, advance,
                              friction_force)
from ..rig.recipe import Rig, load_rig
from .scenario import Scenario, check_fits_rig
from .sensors import scaling_table, true_to_volts, volts_to_si

TRUTH_FIELDS = ("t_s", "x_m", "xdot_m_s", "p_a_pa", "p_b_pa", "f_friction_n", "mass_kg", "m_supply_kg")
STICK_VELOCITY_M_S = 1e-4  # Karnopp band: below 0.1 mm/s the piston is treated as stuck
# an offline run keeps every sample for its report: refuse one that would not fit
SIM_MEMORY_BUDGET_BYTES = 4 * 2**30
COMPILED_BLOCKS = True  # False: step controllers from Python (what a benchmark of other plants needs)


@njit(cache=True)
def _measure(s, sources, table, normals, true_vals, volts, raw, slots, t, pipe_state, pipe_prm, dt, meas):
    """Plant truth -> ADC volts -> SI -> filtered measurement (what a rig gives a controller)."""
    for i in range(sources.shape[0]):
        true_vals[i] = s[sources[i]] if sources[i] >= 0 else 0.0
    true_to_volts(true_vals, table, normals, volts)
    volts_to_si(volts, table, raw)
    pipeline_step(raw, slots, t, pipe_state, pipe_prm, dt, meas)


@njit(cache=True)
def _actuate_and_measure(j, command, terms, area_term, ideal_valve, t, dt, n_sub, s, p, lut_u, lut_a, scratch,
                         truth_rows, term_rows, sources, table, normals, sensor_buf, slots, pipe_state, pipe_prm,
                         meas_rows):
    """Record step j (controller terms, truth at t), saturate the command, open the valve,
    advance the plant over dt (zero-order hold), then take the measurement of t + dt."""
    term_rows[j, :] = terms
    u = min(max(command[0], lut_u[0]), lut_u[-1])  # valve saturation
    u_mean, command[1] = spool_lag(u, command[1], dt, command[2])  # command[1]: spool state, [2]: its tau
    area = terms[area_term] if ideal_valve else np.interp(u_mean, lut_u, lut_a)
    truth = truth_rows[j]
    truth[0] = t
    truth[1], truth[2], truth[3], truth[4] = s[X], s[XDOT], s[P_A], s[P_B]
    truth[5] = friction_force(s, p, area, -area, dt / n_sub)
    truth[6] = p[MASS]
    truth[7] = s[M_SUPPLY]
    advance(s, p, area, -area, dt, n_sub, scratch[0], scratch[1], scratch[2], scratch[3], scratch[4])  # A_b = -A_v, Eq. (7), ch. II
    _measure(s, sources, table, normals[j], sensor_buf[0], sensor_buf[1], sensor_buf[2], slots, t + dt, pipe_state,
             pipe_prm, dt, meas_rows[j + 1])


@njit(cache=True)
def _run_steps(j0, j1, k0, t_ctrl, kind, prm, force_prm, ref, state, lut_cu, lut_ca, terms, ref_out, command,
               area_term, ideal_valve, dt, n_sub, s, p, lut_u, lut_a, scratch, truth_rows, term_rows, sources, table,
               normals, sensor_buf, slots, pipe_state, pipe_prm, meas_rows):
    """Steps j0..j1-1 of a block entirely compiled: the controller's own kernel, then the
    plant and sensors exactly as in the per-step path.  Returns the controller's clock."""
    for j in range(j0, j1):
        command[0] = controller_step(kind, t_ctrl, dt, meas_rows[j], prm, force_prm, ref, state, lut_cu, lut_ca,
                                     terms, ref_out)
        t_ctrl += dt
        _actuate_and_measure(j, command, terms, area_term, ideal_valve, (k0 + j) * dt, dt, n_sub, s, p, lut_u,
                             lut_a, scratch, truth_rows, term_rows, sources, table, normals, sensor_buf, slots,
                             pipe_state, pipe_prm, meas_rows)
    return t_ctrl


@dataclass
class SimulationSetup:
    rig: Rig
    scenario: Scenario
    controller: object
    plant: CylinderPlant
    pipeline: MeasurementPipeline
    control_dt_s: float
    n_steps: int
    substeps: int
    channels: dict[str, tuple[str, ...]] = field(default_factory=dict)

    def parameters(self) -> dict:
        """Every parameter the run used, for the log's `pneumactl.run` metadata."""
        return {
            "controller": self.controller.describe(),
            "scenario": {e.key: e.value for e in self.scenario.entries},
            "rig": {e.key: e.value for e in self.rig.entries},
            "plant": dict(self.plant.params.__dict__),
            "control_dt_s": self.control_dt_s, "substeps": self.substeps,
        }


def _initial_pressures(rig: Rig, mass_kg: float, x0: float) -> tuple[float, float]:
    """Chamber pressures that hold the piston still at x0 against gravity: P_b at the
    middle of supply and atmosphere, P_a from the force balance (Eq. 3, ch. II)."""
    c, air = rig.cylinder, rig.air
    p_b = 0.5 * (air.p_supply_pa + air.p_atm_pa)
    f_needed = -mass_kg * rig.gravity_along_x_m_s2
    p_a = (f_needed + p_b * c.a_b_m2 + air.p_atm_pa * c.a_r_m2) / c.a_a_m2
    return min(max(p_a, air.p_atm_pa), air.p_supply_pa), p_b


def build(scenario: Scenario, rig: Rig | str | None = None, substep_rate_hz: float | None = None) -> SimulationSetup:
    """Compose rig, plant, sensors and controller for a scenario (rig: name, path or Rig)."""
    rig = load_rig(rig or scenario.rig) if not isinstance(rig, Rig) else rig
    if len(rig.valves) != 1 or rig.valves[0].connection != "4-way":
        from ..errors import UsageError

        raise UsageError(f"rig {rig.name}: the single-cylinder simulation needs one 4-way valve")
    check_fits_rig(scenario, rig)
    spec = controller_spec(scenario.controller)
    controller = spec.build(rig, scenario.controller_settings, scenario.reference)
    dt = 1.0 / rig.control_rate_hz
    rate = substep_rate_hz or scenario.substep_rate_hz
    substeps = max(1, int(round(rate * dt)))
    x0 = scenario.initial_position_m
    if x0 is None:
        x0 = controller.reference_at(0.0) if hasattr(controller, "reference_at") else 0.0
    plant = make_plant(rig, x0, substeps, fixed_rod=scenario.fixed_rod, friction=scenario.friction)
    setup = SimulationSetup(rig, scenario, controller, plant, MeasurementPipeline(rig), dt,
                            int(math.floor(scenario.duration_s / dt + 0.5)), substeps)
    setup.channels = {schemas.STATE_TOPIC: MEAS_FIELDS,
                      **{topic: ("t_s", *names) for topic, names in controller.log_channels.items()},
                      schemas.TRUTH_TOPIC: TRUTH_FIELDS}
    return setup


def check_memory(setup: SimulationSetup, bytes_per_step: int, what: str) -> None:
    """Refuse a run whose kept samples would not fit the budget (exit 2, before any work)."""
    held = setup.n_steps * bytes_per_step
    if held > SIM_MEMORY_BUDGET_BYTES:
        from ..errors import UsageError

        raise UsageError(f"a {setup.scenario.duration_s:g} s simulation at {setup.rig.control_rate_hz:g} Hz "
                         f"{what} about {held / 2**30:.1f} GiB (the limit is {SIM_MEMORY_BUDGET_BYTES / 2**30:g} GiB); "
                         "shorten scenario.duration")


def make_plant(rig: Rig, x0_m: float, substeps: int, fixed_rod: bool = False, friction: bool = True) -> CylinderPlant:
    """The single-cylinder plant of a rig, at rest at x0 (also the `sim` driver's plant)."""
    fr = rig.friction
    use_friction = friction and fr.model != "none"
    model = {"stribeck": 1, "stribeck-asymmetric": 2}.get(fr.model, 0)
    params = CylinderPlantParams(
        mass_kg=rig.load.total_mass_kg, gravity_along_x_m_s2=rig.gravity_along_x_m_s2,
        a_a_m2=rig.cylinder.a_a_m2, a_b_m2=rig.cylinder.a_b_m2, v_mid_a_m3=rig.cylinder.v_mid_a_m3,
        v_mid_b_m3=rig.cylinder.v_mid_b_m3, x_min_m=rig.cylinder.x_min_m, x_max_m=rig.cylinder.x_max_m,
        p_supply_pa=rig.air.p_supply_pa, p_atm_pa=rig.air.p_atm_pa, temperature_k=rig.air.temperature_k,
        gas_constant_j_kg_k=rig.air.gas_constant_j_kg_k, polytropic_index=rig.simulated_plant.polytropic_index or rig.air.polytropic_index,
        discharge_coefficient=rig.valves[0].valve.discharge_coefficient,
        heat_capacity_ratio=rig.air.heat_capacity_ratio, friction_model=model,
        viscous_n_s_m=fr.viscous_n_s_m if use_friction else 0.0,
        coulomb_pos_n=(fr.coulomb_n if model == 1 else fr.coulomb_pos_n) if use_friction else 0.0,
        coulomb_neg_n=(fr.coulomb_n if model == 1 else fr.coulomb_neg_n) if use_friction else 0.0,  # model 2 as 0
        stribeck_n=fr.stribeck_n if use_friction else 0.0, stribeck_velocity_m_s=fr.stribeck_velocity_m_s,
        stick_velocity_m_s=STICK_VELOCITY_M_S if use_friction else 0.0,
        stop_stiffness_n_m=rig.end_stops.stiffness_n_m, stop_damping_n_s_m=rig.end_stops.damping_n_s_m,
        fixed_rod=fixed_rod)
    p_a0, p_b0 = _initial_pressures(rig, params.mass_kg, 0.0 if fixed_rod else x0_m)
    return CylinderPlant(params, x0_m, p_a0, p_b0, substeps)


def _valve_table(valve) -> tuple[np.ndarray, np.ndarray]:
    """A valve model's voltage -> area map on a fine grid (interpolated in the loop)."""
    u = np.linspace(valve.min_voltage_v, valve.max_voltage_v, 4001)
    return u, np.ascontiguousarray(np.asarray(valve.area(u), dtype=float))


def plant_valve(rig: Rig) -> tuple[np.ndarray, np.ndarray, float]:
    """The simulated plant's own valve: voltage grid, signed orifice area at the model's C_f, and
    the spool time constant [s] (0: none). With [simulated_plant] valve_characteristic the area
    comes from the measured flow (ch. II A1, Table 2-2), not from the catalogue model the
    controller uses: A(u) = Q_meas(u) rho / Psi(P_u, P_d) at the table's test conditions
    (Eq. 35, ch. II, solved for the area), mirrored about the null for the other direction."""
    from ..physics.orifice import psi

    binding = rig.valves[0]
    valve = binding.valve
    u, area = _valve_table(valve)
    sp = rig.simulated_plant
    if sp.valve_characteristic:
        from ..design.valve_fit import load_flow_table

        test = {e.key.split(".", 1)[1]: e.value for e in binding.valve_entries}
        table = load_flow_table(sp.valve_characteristic, test["reference_density"])
        order = np.argsort(table.voltage_v)
        v_meas = table.voltage_v[order]
        a_meas = (np.abs(table.measured_flow_m3_s[order]) * test["reference_density"]
                  / psi(test["nominal_p_up"], test["nominal_p_down"], valve.discharge_coefficient,
                        test["nominal_temperature"]))  # Eq. (35), ch. II, for the area
        null = valve.null_voltage_v
        d = np.abs(u - null)
        area = np.sign(u - null) * np.interp(null + d, v_meas, a_meas, left=0.0, right=a_meas[-1])
        area = np.ascontiguousarray(area)
    tau = sp.spool_time_constant_s
    if tau is None:
        tau = getattr(valve, "spool_time_constant_s", 0.0)
    return u, area, float(tau)


@njit(cache=True)
def spool_lag(u_cmd, u_state, dt, tau):
    """A first-order spool (time constant tau) driven by a command held over dt: the step's mean
    input (what the orifice sees on average) and the input at its end. tau = 0: no lag."""
    if tau <= 0.0:
        return u_cmd, u_cmd
    e = math.exp(-dt / tau)
    return u_cmd + (u_state - u_cmd) * tau / dt * (1.0 - e), u_cmd + (u_state - u_cmd) * e


@dataclass
class Block:
    """About one second of samples: topic -> rows (first column t_s); events."""

    rows: dict[str, np.ndarray]
    events: list[tuple[float, int, str]]
    done_steps: int


def run_blocks(setup: SimulationSetup, block_s: float = 1.0) -> Iterator[Block]:
    rig, sc, ctrl, plant, pipe = setup.rig, setup.scenario, setup.controller, setup.plant, setup.pipeline
    dt, n = setup.control_dt_s, setup.n_steps
    names = pipe.sensor_names
    table = scaling_table(rig, names)
    truth_index = {"x": X, "p_a": P_A, "p_b": P_B}  # sensors of other quantities read 0 here
    sources = [truth_index.get(rig.sensors[nm].measures, -1) for nm in names]
    sensor_buf = np.zeros((3, len(names)))  # true values, volts, SI
    rng = np.random.default_rng(sc.seed)
    sources = np.array(sources, dtype=np.int64)
    lut_u, lut_a, spool_tau = plant_valve(rig)
    term_pos = {name: i for i, name in enumerate(ctrl.term_names)}
    area_term = term_pos["a_v_m2"]
    ctrl_topics = {topic: np.array([term_pos[f] for f in fields[1:]]) for topic, fields in setup.channels.items()
                   if topic.startswith("/controller/")}
    events = list(sc.events)
    ctrl.reset()
    pipe.reset()
    block_len = max(1, int(round(block_s / dt)))
    # one extra row: the measurement taken at the end of a block starts the next one
    meas_rows = np.zeros((block_len + 1, len(MEAS_FIELDS)))
    term_rows = np.zeros((block_len, len(ctrl.term_names)))
    truth_rows = np.zeros((block_len, len(TRUTH_FIELDS)))
    base_mass = rig.load.moving_mass_kg
    scratch = np.zeros((5, len(plant.s)))
    s_vec, p_vec, n_sub = plant.s, plant.p, plant.substeps
    ideal = not sc.valve_saturation
    command = np.array([0.0, rig.valves[0].valve.null_voltage_v if hasattr(rig.valves[0].valve, "null_voltage_v")
                        else 0.0, spool_tau])  # command, spool state (starts at the null), spool tau
    noise_scale = 1.0 if sc.sensor_noise else 0.0
    normals = rng.standard_normal((block_len + 1, len(names))) * noise_scale
    _measure(s_vec, sources, table, normals[block_len], sensor_buf[0], sensor_buf[1], sensor_buf[2], pipe.slots,
             0.0, pipe.state, pipe.params, dt, meas_rows[0])
    k = 0
    while k < n:
        m = min(block_len, n - k)
        normals = rng.standard_normal((m, len(names))) * noise_scale
        block_events = []
        compiled = getattr(ctrl, "compiled", None) if COMPILED_BLOCKS else None
        j = 0
        while j < m:
            t = (k + j) * dt
            while events and events[0].t_s <= t + 1e-12:
                ev = events.pop(0)
                plant.set_mass(base_mass + ev.payload_mass_kg)
                block_events.append((t, schemas.INFO, f"payload changed to {ev.payload_mass_kg:g} kg "
                                                      f"(moving mass {base_mass + ev.payload_mass_kg:g} kg)"))
            # run up to the next event (or the block's end) in one go
            stop = m
            if events:
                stop = min(m, max(j + 1, int(math.ceil(events[0].t_s / dt - 1e-9)) - k))
            if compiled is not None:
                ctrl.t_s = _run_steps(j, stop, k, ctrl.t_s, *compiled, command, area_term, ideal, dt, n_sub, s_vec,
                                      p_vec, lut_u, lut_a, scratch, truth_rows, term_rows, sources, table, normals,
                                      sensor_buf, pipe.slots, pipe.state, pipe.params, meas_rows)
            else:  # a controller without a compiled kernel: step by step from Python
                for jj in range(j, stop):
                    command[0] = np.asarray(ctrl.step(meas_rows[jj], dt), dtype=float).ravel()[0]
                    _actuate_and_measure(jj, command, ctrl.terms, area_term, ideal, (k + jj) * dt, dt, n_sub, s_vec,
                                         p_vec, lut_u, lut_a, scratch, truth_rows, term_rows, sources, table, normals,
                                         sensor_buf, pipe.slots, pipe.state, pipe.params, meas_rows)
            j = stop
        rows = {schemas.STATE_TOPIC: meas_rows[:m].copy(), schemas.TRUTH_TOPIC: truth_rows[:m].copy()}
        t_col = meas_rows[:m, :1]
        for topic, idx in ctrl_topics.items():
            rows[topic] = np.hstack([t_col, term_rows[:m][:, idx]])
        meas_rows[0] = meas_rows[m]
        k += m
        yield Block(rows, block_events, k)


@dataclass
class SimResult:
    setup: SimulationSetup
    channels: dict[str, tuple[str, ...]]
    data: dict[str, np.ndarray]
    events: list[tuple[float, int, str]]
    fault: str | None = None  # why the run stopped early (the plant left its physical range)
    samples: int = 0  # control samples simulated (also when they were not kept)

    def column(self, topic: str, field_name: str) -> np.ndarray:
        return self.data[topic][:, self.channels[topic].index(field_name)]


def simulate(setup: SimulationSetup, on_block: Callable[[Block], None] | None = None, keep: bool = True) -> SimResult:
    """Run the scenario block by block. ``keep``: hold every sample in the result (what the
    reports of `tune`, `sweep` and `paper check` read); without it memory does not grow with
    the run's length: each block goes to ``on_block`` (the log writer) and is dropped."""
    if keep:
        check_memory(setup, sum(len(f) for f in setup.channels.values()) * 8 * 2, "keeps samples in memory of")
    parts: dict[str, list[np.ndarray]] = {t: [] for t in setup.channels}
    samples = 0
    events = []
    fault = None
    blocks = run_blocks(setup)
    while fault is None:
        try:
            block = next(blocks)
        except StopIteration:
            break
        except (ZeroDivisionError, FloatingPointError) as exc:  # raised inside the compiled plant
            done = sum(len(p) for p in parts[schemas.STATE_TOPIC]) * setup.control_dt_s
            fault = f"the plant left its physical range near t = {done:.3f} s (the model failed: {exc})"
            block = Block({}, [(done, schemas.ERROR, fault)], 0)
        else:
            found = plant_range_fault(setup.rig, block.rows[schemas.TRUTH_TOPIC])
            if found is not None:  # keep the block up to the first sample outside the range
                i, fault = found
                block = Block({t: r[:i + 1] for t, r in block.rows.items()},
                              [*block.events, (float(block.rows[schemas.TRUTH_TOPIC][i, 0]), schemas.ERROR, fault)],
                              block.done_steps)
        if keep:
            for topic, rows in block.rows.items():
                parts[topic].append(rows)
        samples += len(block.rows.get(schemas.STATE_TOPIC, ()))
        events += block.events
        if on_block is not None:
            on_block(block)
    data = {t: np.vstack(p) if p else np.zeros((0, len(setup.channels[t]))) for t, p in parts.items()}
    return SimResult(setup, setup.channels, data, events, fault, samples)


# how far past its end stops a piston may be pushed (the stops are springs) before the
# simulated plant is outside what it models
END_STOP_PENETRATION_M = 2e-3


def plant_range_fault(rig: Rig, truth: np.ndarray) -> tuple[int, str] | None:
    """The first true state outside the plant's physical range (beyond the stroke and its
    stops, a chamber pressure not above zero, anything not finite), or None."""
    x, p_a, p_b = truth[:, TRUTH_FIELDS.index("x_m")], truth[:, TRUTH_FIELDS.index("p_a_pa")], \
        truth[:, TRUTH_FIELDS.index("p_b_pa")]
    half = rig.cylinder.stroke_m / 2.0 + END_STOP_PENETRATION_M
    bad = ~np.isfinite(truth).all(axis=1) | (np.abs(x) > half) | ~(p_a > 0.0) | ~(p_b > 0.0)
    hits = np.flatnonzero(bad)
    if hits.size == 0:
        return None
    i = int(hits[0])
    t = truth[i, 0]
    if not np.isfinite(truth[i]).all():
        why = "a state of the plant is not finite"
    elif abs(x[i]) > half:
        why = f"x = {x[i] * 1e3:.1f} mm, beyond the stroke of +-{rig.cylinder.stroke_m / 2 * 1e3:g} mm and its end stops"
    else:
        why = f"a chamber pressure fell to {min(p_a[i], p_b[i]):.3g} Pa (absolute)"
    return i, f"the plant left its physical range at t = {t:.3f} s: {why}"

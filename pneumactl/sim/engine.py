"""The fixed-step simulation engine.

The controller runs at the rig's control rate with zero-order hold; the plant is
integrated with fixed RK4 sub-steps at the scenario's sub-step rate.  Every step
goes through the same path a live rig does: plant truth -> sensor volts (noise,
ADC quantisation) -> recipe scaling -> filters -> controller -> valve commands
-> valve saturation and dynamics -> chamber openings -> plant.

The controller's law, the plant's integrator and its truth are compiled kernels of fixed
signatures (`control.base.CONTROL_SIG`, `plant.base.ADVANCE_SIG`, `TRUTH_SIG`); the block loop
that calls them is composed for each (law, plant) pair by `sim.compose`.

Results come in blocks of about one second of simulated time, so a log writer
can take them as they are made; `simulate` gathers them into arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Iterator

import numpy as np

from ..control.measurement import MeasurementPipeline
from ..control.registry import controller_spec
from ..log import schemas
from ..plant.base import Plant, build_plant
from ..plant.valve_set import ValveSet
from ..rig.recipe import Rig, load_rig
from ..rig.scaling import scaling_table
from .compose import block_functions
from .scenario import Scenario, check_fits_rig

# an offline run keeps every sample for its report: refuse one that would not fit
SIM_MEMORY_BUDGET_BYTES = 4 * 2**30
COMPILED_BLOCKS = True  # False: step controllers from Python (what a benchmark of other plants needs)

@dataclass
class SimulationSetup:
    rig: Rig
    scenario: Scenario
    controller: object
    plant: Plant
    valves: ValveSet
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
            "plant": {"model": self.plant.name, **self.plant.params},
            "control_dt_s": self.control_dt_s, "substeps": self.substeps,
        }


def plant_options(scenario: Scenario, x0_m: float) -> dict:
    """What a scenario says of the plant it runs (start, thermodynamics, environment)."""
    return {"x0_m": x0_m, "fixed_rod": scenario.fixed_rod, "friction": scenario.friction, **scenario.plant_options}


def build(scenario: Scenario, rig: Rig | str | None = None, substep_rate_hz: float | None = None) -> SimulationSetup:
    """Compose rig, plant, valves, sensors and controller for a scenario (rig: name, path or Rig)."""
    rig = load_rig(rig or scenario.rig) if not isinstance(rig, Rig) else rig
    check_fits_rig(scenario, rig)
    spec = controller_spec(scenario.controller)
    controller = spec.build(rig, scenario.controller_settings, scenario.reference, scenario)
    dt = 1.0 / rig.control_rate_hz
    rate = substep_rate_hz or scenario.substep_rate_hz
    substeps = max(1, int(round(rate * dt)))
    x0 = scenario.initial_position_m
    if x0 is None:
        x0 = controller.reference_at(0.0) if hasattr(controller, "reference_at") else 0.0
    plant = build_plant(rig, substeps, plant_options(scenario, x0))
    valves = ValveSet(rig, plant.chambers)
    setup = SimulationSetup(rig, scenario, controller, plant, valves, MeasurementPipeline(rig), dt,
                            int(math.floor(scenario.duration_s / dt + 0.5)), substeps)
    setup.channels = {schemas.STATE_TOPIC: setup.pipeline.fields,
                      **{topic: ("t_s", *names) for topic, names in controller.log_channels.items()},
                      schemas.TRUTH_TOPIC: plant.truth_fields}
    return setup


def check_memory(setup: SimulationSetup, bytes_per_step: int, what: str) -> None:
    """Refuse a run whose kept samples would not fit the budget (exit 2, before any work)."""
    held = setup.n_steps * bytes_per_step
    if held > SIM_MEMORY_BUDGET_BYTES:
        from ..errors import UsageError

        raise UsageError(f"a {setup.scenario.duration_s:g} s simulation at {setup.rig.control_rate_hz:g} Hz "
                         f"{what} about {held / 2**30:.1f} GiB (the limit is {SIM_MEMORY_BUDGET_BYTES / 2**30:g} GiB); "
                         "shorten scenario.duration")


def step_functions(plant: Plant, law=None):
    """The compiled block loop of this plant (and law): see `sim.compose`."""
    return block_functions(plant.advance_kernel, plant.truth_kernel, law)


def sensor_sources(rig: Rig, plant: Plant, names) -> np.ndarray:
    """For each sensor the truth column it reads (-1: a quantity this plant does not have, read as 0)."""
    return np.array([plant.sensor_source(rig.sensors[nm].measures) for nm in names], dtype=np.int64)


@dataclass
class Block:
    """About one second of samples: topic -> rows (first column t_s); events."""

    rows: dict[str, np.ndarray]
    events: list[tuple[float, int, str]]
    done_steps: int


def run_arrays(setup: SimulationSetup) -> dict[str, np.ndarray]:
    """The arrays a kept run is written into as it is made (`run_blocks(keep=...)`): the
    measurements (one row more than the run's steps: the last measurement), the law's terms
    and the truth, and each controller topic's rows."""
    n = setup.n_steps
    out = {"measurements": np.zeros((n + 1, len(setup.pipeline.fields))),
           "terms": np.zeros((n, len(setup.controller.term_names))),
           schemas.TRUTH_TOPIC: np.zeros((n, len(setup.plant.truth_fields)))}
    for topic, fields in setup.channels.items():
        if topic.startswith("/controller/"):
            out[topic] = np.zeros((n, len(fields)))
    return out


def run_blocks(setup: SimulationSetup, block_s: float = 1.0, keep: dict[str, np.ndarray] | None = None
               ) -> Iterator[Block]:
    """The run, block by block. ``keep`` (`run_arrays`): the blocks are written into those
    arrays and their rows are views of them (no copy per block, nothing to stack at the end);
    without it each block's rows are fresh arrays and memory stays that of one block."""
    rig, sc, ctrl, plant, pipe, valves = (setup.rig, setup.scenario, setup.controller, setup.plant, setup.pipeline,
                                          setup.valves)
    dt, n = setup.control_dt_s, setup.n_steps
    names = pipe.sensor_names
    table = scaling_table(rig, names)
    sources = sensor_sources(rig, plant, names)
    sensor_buf = np.zeros((3, len(names)))  # true values, volts, SI
    rng = np.random.default_rng(sc.seed)
    term_pos = {name: i for i, name in enumerate(ctrl.term_names)}
    area_term = term_pos.get("a_v_m2", -1)
    ideal = not sc.valve_saturation and area_term >= 0
    ctrl_topics = {topic: np.array([term_pos[f] for f in fields[1:]]) for topic, fields in setup.channels.items()
                   if topic.startswith("/controller/")}
    events = list(sc.events)
    ctrl.reset()
    pipe.reset()
    valves.reset(closed=True)  # the plant starts at rest with its chambers closed
    valves.prepare(plant.chamber_in)
    block_len = max(1, int(round(block_s / dt)))
    # one extra row: the measurement taken at the end of a block starts the next one
    if keep is None:
        meas_rows = np.zeros((block_len + 1, len(pipe.fields)))
        term_rows = np.zeros((block_len, len(ctrl.term_names)))
        truth_rows = np.zeros((block_len, len(plant.truth_fields)))
    else:
        meas_rows = keep["measurements"][:block_len + 1]
        term_rows, truth_rows = keep["terms"][:block_len], keep[schemas.TRUTH_TOPIC][:block_len]
    row = np.zeros(len(plant.truth_fields))
    base_mass = rig.load.moving_mass_kg
    s_vec, p_vec, n_sub, cin, scratch = plant.s, plant.p, plant.substeps, plant.chamber_in, plant.scratch
    command = valves.state[:, 0].copy()  # (replaced by the controller's first command)
    noise_scale = 1.0 if sc.sensor_noise else 0.0
    normals = rng.standard_normal((block_len + 1, len(names))) * noise_scale
    compiled = getattr(ctrl, "compiled", None) if COMPILED_BLOCKS else None
    blocks = step_functions(plant, compiled[0] if compiled is not None else None)
    blocks.measure(s_vec, p_vec, cin, sources, table, normals[block_len], sensor_buf[0], sensor_buf[1], sensor_buf[2],
                   pipe.slots, 0.0, pipe.state, pipe.params, dt, meas_rows[0], row)
    k = 0
    while k < n:
        m = min(block_len, n - k)
        if keep is not None:  # this block's rows of the run's arrays
            meas_rows = keep["measurements"][k:k + m + 1]
            term_rows, truth_rows = keep["terms"][k:k + m], keep[schemas.TRUTH_TOPIC][k:k + m]
        step_args = (valves.params, valves.state, valves.lut_u, valves.lut_a, cin, s_vec, p_vec, scratch, truth_rows,
                     term_rows, ctrl.terms, sources, table)
        normals = rng.standard_normal((m, len(names)))  # (drawn with the noise off too: one stream per seed)
        if not sc.sensor_noise:
            normals[:] = 0.0
        block_events = []
        j = 0
        while j < m:
            t = (k + j) * dt
            while events and events[0].t_s <= t + 1e-12:
                ev = events.pop(0)
                plant.set_mass(base_mass + ev.payload_mass_kg)
                plant.truth_kernel(t, s_vec, p_vec, cin, row)  # the truth row of t carries the new mass
                block_events.append((t, schemas.INFO, f"payload changed to {ev.payload_mass_kg:g} kg "
                                                      f"(moving mass {base_mass + ev.payload_mass_kg:g} kg)"))
            # run up to the next event (or the block's end) in one go
            stop = m
            if events:
                stop = min(m, max(j + 1, int(math.ceil(events[0].t_s / dt - 1e-9)) - k))
            if compiled is not None:
                kernel, cprm, cstate = compiled
                ctrl.t_s = blocks.run_steps(j, stop, k, ctrl.t_s, cprm, cstate, command, area_term, ideal, dt, n_sub,
                                            *step_args, normals, sensor_buf, pipe.slots, pipe.state, pipe.params,
                                            meas_rows, row)
            else:  # a controller without a compiled kernel: step by step from Python
                for jj in range(j, stop):
                    command[:] = np.asarray(ctrl.step(meas_rows[jj], dt), dtype=float).ravel()
                    blocks.actuate_and_measure(jj, command, area_term, ideal, (k + jj) * dt, dt, n_sub, *step_args,
                                               normals, sensor_buf, pipe.slots, pipe.state, pipe.params, meas_rows, row)
            j = stop
        t_col = meas_rows[:m, :1]
        if keep is None:
            rows = {schemas.STATE_TOPIC: meas_rows[:m].copy(), schemas.TRUTH_TOPIC: truth_rows[:m].copy()}
            for topic, idx in ctrl_topics.items():
                rows[topic] = np.hstack([t_col, term_rows[:m][:, idx]])
            meas_rows[0] = meas_rows[m]  # (the measurement of the block's end starts the next)
        else:
            rows = {schemas.STATE_TOPIC: meas_rows[:m], schemas.TRUTH_TOPIC: truth_rows[:m]}
            for topic, idx in ctrl_topics.items():
                rows[topic] = keep[topic][k:k + m]
                rows[topic][:, :1] = t_col
                np.take(term_rows[:m], idx, axis=1, out=rows[topic][:, 1:])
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
    arrays = run_arrays(setup) if keep else None
    samples = 0
    events = []
    fault = None
    blocks = run_blocks(setup, keep=arrays)
    while fault is None:
        try:
            block = next(blocks)
        except StopIteration:
            break
        except (ZeroDivisionError, FloatingPointError) as exc:  # raised inside the compiled plant
            done = samples * setup.control_dt_s
            fault = f"the plant left its physical range near t = {done:.3f} s (the model failed: {exc})"
            block = Block({}, [(done, schemas.ERROR, fault)], 0)
        else:
            found = plant_range_fault(setup, block.rows[schemas.TRUTH_TOPIC])
            if found is not None:  # keep the block up to the first sample outside the range
                i, fault = found
                block = Block({t: r[:i + 1] for t, r in block.rows.items()},
                              [*block.events, (float(block.rows[schemas.TRUTH_TOPIC][i, 0]), schemas.ERROR, fault)],
                              block.done_steps)
        samples += len(block.rows.get(schemas.STATE_TOPIC, ()))
        events += block.events
        if on_block is not None:
            on_block(block)
    if keep:  # what was simulated (a run that left its range ends early), each a view of its array
        data = {t: (arrays["measurements"] if t == schemas.STATE_TOPIC else arrays[t])[:samples]
                for t in setup.channels}
    else:
        data = {t: np.zeros((0, len(f))) for t, f in setup.channels.items()}
    return SimResult(setup, setup.channels, data, events, fault, samples)


def plant_range_fault(setup: SimulationSetup, truth: np.ndarray) -> tuple[int, str] | None:
    """The first true state outside the plant's physical range (beyond its stroke and stops, a
    chamber pressure not above zero, anything not finite), or None."""
    return setup.plant.range_check(truth) if setup.plant.range_check is not None else None

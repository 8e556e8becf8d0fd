"""A logged run replayed through a rig's simulated plant: the recorded valve commands in, the
plant's position and pressures out, compared with what the rig's sensors measured.

A run's step j holds the command decided on the measurement of t_j (`/controller/command` row
j, `/rig/state` row j); the valves hold it until t_(j+1), whose measurement is row j + 1. A live
run's `/loop/timing` says when each cycle really woke and how long it computed: the replay
then samples at the wake-up and keeps the old command on the valves while the law computed,
as the rig did. The
replay does the same with the plant (`plant.base`) and its valves (`plant.valve_set`), from the
measured state of the first row. `segment_s` restarts the plant from the measured state every
so often (multiple shooting): a slide is an integrator, so over a long open-loop replay a small
model error becomes a drift that hides everything else; `identify` fits on short segments,
`replay --mode open` shows the whole run from its first sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import BadInputFile, UsageError

# the measured quantities a replay compares, as /rig/state fields, and the plant state each sets
COMPARED = ("x_m", "y_m", "p_a_pa", "p_b_pa")
# (velocities: the slope of the measured position around the sample, not the rig's filtered,
# lagging one: a replay is offline, so it may look ahead)
STATE_FROM_MEASUREMENT = {
    "cylinder": {"x_m": "X", "p_a_pa": "P_A", "p_b_pa": "P_B", "d/dt x_m": "XDOT"},
    "wall": {"x_m": "X", "p_a_pa": "P_A", "p_b_pa": "P_B", "d/dt x_m": "XDOT"},
    "oscillator": {"x_m": "X", "p_a_pa": "P_A", "p_b_pa": "P_B", "d/dt x_m": "XDOT"},
    "hopper": {"x_m": "X", "y_m": "Y", "p_a_pa": "P_A", "p_b_pa": "P_B", "d/dt x_m": "XDOT", "d/dt y_m": "YDOT"},
}
STATE_MODULE = {"wall": "cylinder", "oscillator": "cylinder"}  # plants that are the cylinder's state with more around it
MEASURES = {"x_m": "x", "y_m": "y", "p_a_pa": "p_a", "p_b_pa": "p_b"}  # compared field -> the sensor's `measures`
NOISE_DOMINATED = 3.0  # a channel whose spread is within 3 x its noise: fit % not defined
SLOPE_HALF_WINDOW = 8  # samples each side of a restart for its velocity (+-8 ms at 1 kHz)
# A segment that starts while the rod creeps (faster than 3 x the slope's noise, not at rest, and
# slower than 2 x the plant's Stribeck velocity, friction steep in the speed) is left out of the
# fit: there a restart state's small error decides between sticking and sliding. Measured on a
# festo-slt16 identification cycle: the 12 of 200 restarts at 2-10 mm/s held 66 % of the fit's
# cost above the noise floor (postponing such restarts instead, up to 1 s, made it 10 x worse).
CREEP_NOISE_FACTOR = 3.0
CREEP_STRIBECK_FACTOR = 2.0
CREEP_STRIBECK_DEFAULT_M_S = 5e-3  # a plant friction without a Stribeck excess: a seal's typical


def _measured_state(rec: "Recording", field: str, k: int) -> float:
    """A measured field at sample k, or (``d/dt f``) the least-squares slope of f over +-8 samples."""
    if not field.startswith("d/dt "):
        return float(rec.measured[field][k])
    y = rec.measured[field[5:]]
    lo, hi = max(0, k - SLOPE_HALF_WINDOW), min(len(y), k + SLOPE_HALF_WINDOW + 1)
    t = rec.t_s[lo:hi] - rec.t_s[k]
    return float(np.polyfit(t, y[lo:hi], 1)[0]) if hi - lo >= 3 else 0.0


@dataclass
class Recording:
    """What a log holds for a replay: its rig's name, the scenario as run, the time base, each
    valve's commands (the rig's valve order) and the measured channels."""

    path: str
    rig_name: str
    scenario_text: str | None
    t_s: np.ndarray
    commands: np.ndarray  # (n, valves)
    measured: dict[str, np.ndarray]  # /rig/state field -> column
    substep_rate_hz: float
    control_rate_hz: float
    latency_s: np.ndarray | None = None  # a live run's: each cycle's command reached the valves this late
    wake_s: np.ndarray | None = None  # a live run's wake-up error of each cycle (/loop/timing)

    @property
    def read_s(self) -> np.ndarray:
        """When each measurement was taken: the cycle's time (offline), or, live, its wake-up."""
        return self.t_s if self.wake_s is None else self.t_s + self.wake_s

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0]) if len(self.t_s) > 1 else 0.0


def load_recording(path: str | Path, rig) -> Recording:
    """The commands and measurements of a log of ``rig`` (exit 65 for a damaged or foreign file,
    exit 2 for a log of another rig or one without the valve commands)."""
    from ..log.reader import read_log

    log = read_log(path)
    meta = log.metadata.get("pneumactl.run", {})
    if not meta:
        raise BadInputFile(f"{path}: not a pneumactl run log (no pneumactl.run metadata)")
    if meta.get("rig") != rig.name:
        raise UsageError(f"{path}: a log of rig {meta.get('rig')!r}, not {rig.name} (give --rig {meta.get('rig')})")
    state, command = log.channels.get("/rig/state"), log.channels.get("/controller/command")
    if state is None or command is None or len(state.rows) < 3:
        raise UsageError(f"{path}: no recorded valve commands and sensor readings to replay")
    n = min(len(state.rows), len(command.rows))
    columns = []
    for vb in rig.valves:
        name = vb.command_field
        if name not in command.fields and len(rig.valves) == 1 and "u_v" in command.fields:
            name = "u_v"  # mrac and smc-force name their one valve's volts u_v
        if name not in command.fields:
            raise UsageError(f"{path}: /controller/command has no {vb.command_field} (valve {vb.name}): nothing to replay")
        columns.append(command.rows[:n, command.fields.index(name)])
    measured = {f: state.rows[:n, i] for i, f in enumerate(state.fields)}
    scenario = log.attachments.get("scenario.toml")
    timing = log.channels.get("/loop/timing")  # a live run: when each cycle really read, and how long it computed
    wake = latency = None
    if timing is not None and len(timing.rows) >= n and {"wake_error_s", "compute_s"} <= set(timing.fields):
        wake = timing.rows[:n, timing.fields.index("wake_error_s")]
        latency = timing.rows[:n, timing.fields.index("compute_s")]
    return Recording(str(path), rig.name, scenario.decode() if scenario else None, state.rows[:n, 0],
                     np.column_stack(columns), measured, float(meta.get("substep_rate_hz", 5000.0)),
                     float(meta.get("control_rate_hz", rig.control_rate_hz)), latency, wake)


def recorded_scenario(rec: Recording, overrides=()):
    """The scenario the run had, from the copy its log attached (None: none, or one this version
    cannot read)."""
    if not rec.scenario_text:
        return None
    import tempfile

    from ..errors import PneumactlError
    from ..sim.scenario import load_scenario

    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "scenario.toml"
        f.write_text(rec.scenario_text)
        try:
            return load_scenario(f, list(overrides))
        except PneumactlError:
            return None


def _plant_options(rec: Recording) -> dict:
    """The plant options the run had (fixed rod, a wall, ...), from the scenario it attached."""
    from ..sim.engine import plant_options

    sc = recorded_scenario(rec)
    return plant_options(sc, 0.0) if sc is not None else {}


def rerun(rec: Recording, rig, log_path: Path, overrides=()):
    """The run's controller, reference, seed and events re-run on ``rig`` (its attached scenario,
    as long as the run lasted, with ``overrides``), logged to ``log_path``: the run's outcome, or
    None when the log has no scenario this version can read."""
    from ..sim.run import run_simulation

    sc = recorded_scenario(rec, [f"scenario.duration_s={rec.duration_s + 1.0 / rec.control_rate_hz!r}", *overrides])
    return None if sc is None else run_simulation(sc, rig, log_path, keep=False)


def closed_loop(rec: Recording, rig, log_path: Path) -> dict[str, np.ndarray]:
    """The run re-run on the model (`rerun`), logged to ``log_path``; its measured channels."""
    from ..log.reader import read_log

    outcome = rerun(rec, rig, log_path)
    if outcome is None:
        raise UsageError(f"{rec.path}: its scenario is not attached (or not readable): --mode closed cannot re-run it")
    if outcome.exit_status not in ("success", "completed"):
        raise UsageError(f"--mode closed: the model's run ended early ({outcome.exit_status}: {outcome.reason})")
    state = read_log(log_path).channels["/rig/state"]
    n = min(len(state.rows), len(rec.t_s))
    return {f: state.rows[:n, state.fields.index(f)] for f in COMPARED
            if f in state.fields and f in rec.measured and np.ptp(rec.measured[f]) > 0.0}  # (a cylinder logs y_m = 0)


SIDE_BY_SIDE_SKIP = ("general.", ".band_pct", ".window_s", ".plant_value", ".error_against_plant", "samples")


def report_side_by_side(rig_report: dict, model_report: dict) -> list[dict]:
    """Every number both `analyze` reports hold (not the log's bookkeeping): rig, model, difference."""
    def flat(o, prefix=""):
        if isinstance(o, dict):
            for k, v in o.items():
                yield from flat(v, f"{prefix}.{k}" if prefix else k)
        elif isinstance(o, (int, float)) and not isinstance(o, bool) and np.isfinite(o):
            yield prefix, float(o)

    a, b = dict(flat(rig_report)), dict(flat(model_report))
    return [{"metric": k, "rig": a[k], "model": b[k], "difference": b[k] - a[k]} for k in a
            if k in b and not any(s in k for s in SIDE_BY_SIDE_SKIP)]


def sensor_span(rig, field: str) -> tuple[float, float]:
    """The SI span the sensor of a compared field can report: its transducer's output span within
    its ADC's range (a 0-10 bar gauge reads atmospheric in a vacuum, `rig.scaling`)."""
    for s in rig.sensors.values():
        if s.measures == MEASURES.get(field):
            lo_v = max(min(s.volts_low_v, s.volts_high_v), s.adc_low_v)
            hi_v = min(max(s.volts_low_v, s.volts_high_v), s.adc_high_v - s.lsb_v)
            a, b = s.to_si(lo_v), s.to_si(hi_v)
            return min(a, b), max(a, b)
    return -np.inf, np.inf


def sensor_noise_si(rig, measures: str) -> float:
    """A sensor's noise in SI: its rms noise and its ADC's quantisation (LSB / sqrt 12)."""
    for s in rig.sensors.values():
        if s.measures == measures:
            return float(np.hypot(s.noise_rms_v, s.lsb_v / np.sqrt(12.0)) * abs(s.si_per_volt))
    return 1.0


def slope_noise_si(rig, rec: "Recording", measures: str) -> float:
    """The noise of the least-squares slope over +-SLOPE_HALF_WINDOW samples of a sensor."""
    m = 2 * SLOPE_HALF_WINDOW + 1
    return sensor_noise_si(rig, measures) / (np.sqrt(m * (m * m - 1) / 12.0) / rec.control_rate_hz)


def creeping(rec: Recording, rig) -> np.ndarray:
    """Per sample: does the rod creep there (CREEP_*)? From the +-8-sample slope of x."""
    x = rec.measured.get("x_m")
    if x is None or len(x) < 2 * SLOPE_HALF_WINDOW + 1:
        return np.zeros(len(rec.t_s), dtype=bool)
    i = np.arange(-SLOPE_HALF_WINDOW, SLOPE_HALF_WINDOW + 1, dtype=float)
    dt = float(np.median(np.diff(rec.t_s)))
    v = np.zeros(len(x))
    v[SLOPE_HALF_WINDOW:-SLOPE_HALF_WINDOW] = np.correlate(x, i / (np.sum(i * i) * dt), mode="valid")
    fr = rig.plant_friction
    v_s = fr.stribeck_velocity_m_s if fr.stribeck_n > 0 and np.isfinite(fr.stribeck_velocity_m_s) else CREEP_STRIBECK_DEFAULT_M_S
    lo, hi = CREEP_NOISE_FACTOR * slope_noise_si(rig, rec, "x"), CREEP_STRIBECK_FACTOR * v_s
    out = (np.abs(v) > lo) & (np.abs(v) < hi)
    out[:SLOPE_HALF_WINDOW] = out[len(x) - SLOPE_HALF_WINDOW:] = False  # (no full window at the ends: not judged)
    return out


def restart_samples(rec: Recording, segment_s: float | None) -> np.ndarray:
    """The samples at which a replay on ``segment_s`` segments restarts the plant (the first
    sample, then the first sample at least ``segment_s`` after the last restart)."""
    t = rec.read_s
    if not segment_s:
        return np.zeros(1, dtype=int)
    out, t_start = [0], t[0]
    for k in range(1, len(t)):
        if t[k] - t_start >= segment_s - 1e-9:
            out.append(k)
            t_start = t[k]
    return np.array(out)


def restart_fields(rec: Recording, rig) -> list[str]:
    """The measured quantities (or ``d/dt`` of them) a restart sets the plant's state from, in order."""
    mapping = STATE_FROM_MEASUREMENT.get(rig.plant)
    if mapping is None:
        raise UsageError(f"replay and identify know the cylinder, wall, oscillator and hopper plants, not {rig.plant}")
    return [f for f in mapping if f.split(" ")[-1] in rec.measured]


def simulate(rec: Recording, rig, segment_s: float | None = None, options: dict | None = None,
             restart_offsets: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The plant's compared quantities at each measured time, the recorded commands in.
    ``restart_offsets`` (restarts x `restart_fields`, SI) are added to the measured state at each
    restart: `identify` fits them, since a measured state carries its sensor's noise. With them,
    a restart is the measured state plus its offset alone: they then hold the sensors' offsets
    too (a sensor offset that also moved every restart would be nearly the sum of the restart
    offsets, and the trust region crawled: 200 evaluations on two 3 s logs, not converged)."""
    from ..plant import base
    from ..plant.valve_set import ValveSet
    from ..sim.compose import replay_function

    fields_set = restart_fields(rec, rig)
    opts = dict(_plant_options(rec) if options is None else options)
    substeps = max(1, int(round(rec.substep_rate_hz / rec.control_rate_hz)))
    plant = base.build_plant(rig, substeps, opts)
    module = base.plant_module(STATE_MODULE.get(rig.plant, rig.plant))
    index = [getattr(module, STATE_FROM_MEASUREMENT[rig.plant][f]) for f in fields_set]
    valves = ValveSet(rig, plant.chambers)
    valves.prepare(plant.chamber_in)
    valves.reset(closed=True)
    fields = [f for f in COMPARED if f in rec.measured and plant.truth_index(f) >= 0]
    cols = [plant.truth_index(f) for f in fields]
    # a sensor's own offset ([simulated_plant] sensor_offset_*): it reads truth + offset, so a
    # restart's true state is the measured one less it, and the simulated reading has it on top
    sensor = {f: rig.simulated_plant.sensor_offset(MEASURES[f]) for f in COMPARED}
    sensor.update({f"d/dt {f}": 0.0 for f in COMPARED})
    read_offset = np.array([sensor[f] for f in fields])
    starts, measured = _restart_states(rec, segment_s, tuple(fields_set))
    restart = measured + (restart_offsets if restart_offsets is not None else -np.array([sensor[f] for f in fields_set]))
    out = np.empty((len(rec.t_s), len(fields)))
    steps = replay_function(plant.advance_kernel, plant.truth_kernel)  # the loop below, compiled with the plant's kernels
    steps(np.ascontiguousarray(rec.commands, dtype=float), np.ascontiguousarray(rec.read_s, dtype=float),
          np.zeros(0) if rec.latency_s is None else np.ascontiguousarray(rec.latency_s, dtype=float),
          starts, np.ascontiguousarray(restart, dtype=float), np.array(index, dtype=np.int64),
          np.array(cols, dtype=np.int64), read_offset, valves.params, valves.state, valves.lut_u, valves.lut_a,
          plant.chamber_in, plant.s, plant.p, plant.scratch, plant.substeps, np.zeros(len(plant.truth_fields)), out)
    # which is, step by step (`sim.compose._REPLAY`):
    #   for k in range(n):
    #       at a restart (multiple shooting): the plant's state = the measured one + its restart offset
    #           (or less the sensor's offset without them)
    #       out[k] = the plant's truth at the measurement's time [cols] + the sensors' offsets
    #       each valve command is held to the next sample (zero-order hold); a live log's previous
    #           command acts first, for the cycle's compute latency, while the law computes
    return {f: np.clip(out[:, i], *sensor_span(rig, f)) for i, f in enumerate(fields)}  # what the sensor can show


def _restart_states(rec: Recording, segment_s: float | None, fields: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The restart samples and the measured state at each (restarts x fields): the same on every
    simulation of a fit, so worked out once per recording (a slope's polyfit at each of 200
    restarts cost as much as a tenth of the replay itself)."""
    cache = rec.__dict__.setdefault("_restarts", {})
    key = (segment_s, fields)
    if key not in cache:
        starts = restart_samples(rec, segment_s).astype(np.int64)
        cache[key] = starts, np.array([[_measured_state(rec, f, int(k)) for f in fields] for k in starts]).reshape(
            len(starts), len(fields))
    return cache[key]


def channel_fit(measured: np.ndarray, simulated: np.ndarray, dt_s: float) -> dict:
    """rms and max error, the NRMSE fit % (100 (1 - |y - y^| / |y - mean y|), MATLAB's `compare`)
    and the lag [s] at the cross-correlation peak."""
    err = simulated - measured
    spread = np.linalg.norm(measured - measured.mean())
    noise = np.std(np.diff(measured)) / np.sqrt(2.0)  # white sensor noise shows in successive differences
    # a channel that barely moves (a fixed rod's x, a held pressure) has no fit % worth the name
    still = np.std(measured) <= NOISE_DOMINATED * noise
    fit = 100.0 * (1.0 - np.linalg.norm(err) / spread) if spread > 0 and not still else float("nan")
    a, b = measured - measured.mean(), simulated - simulated.mean()
    window = min(len(a) - 1, int(round(0.1 / dt_s)))  # +-100 ms
    lags = np.arange(-window, window + 1)
    corr = [np.dot(a[max(0, -L):len(a) - max(0, L)], b[max(0, L):len(b) - max(0, -L)]) for L in lags]
    return {"rms": float(np.sqrt(np.mean(err**2))), "max": float(np.max(np.abs(err))), "fit_percent": float(fit),
            "lag_s": float(lags[int(np.argmax(corr))] * dt_s)}


def compare(rec: Recording, simulated: dict[str, np.ndarray]) -> dict[str, dict]:
    dt = float(np.median(np.diff(rec.t_s)))
    return {f: channel_fit(rec.measured[f], y, dt) for f, y in simulated.items()}

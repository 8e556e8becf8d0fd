"""A parametric bootstrap of `identify`: intervals from the spread of refits to logs the fitted
model itself would have made (`identify --bootstrap N`).

The Jacobian's intervals (`fit.sandwich_covariance`) hold to first order in the noise. The
restart offsets, fitted per segment, are nuisance values whose errors reach the plant's values
nonlinearly through stick-slip friction. That is the incidental-parameter problem.
On festo-slt16 the estimates then spread 1.2-2.2 x the reported sigma over noise seeds
(docs/identify.md). A bootstrap measures that spread on the log at hand.

Each replicate takes the fitted model's replay of every log: its plant values, and each segment
restarted at the fitted restart state, so it is the fit's own prediction of the log. It reads
that through the rig's sensors (their rms noise, their ADC's steps; rig.scaling). The whole fit
is then run again on it, from the same start values. The reported interval is +-1.96 x the
larger of the Jacobian's sigma and the replicates' standard deviation. With few replicates that
deviation is itself uncertain; the Jacobian's sigma is the floor.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .replay import MEASURES, Recording


def sensor_reading(rig, field: str, values: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """What the rig's sensor of ``field`` reports for these values: the recipe's scaling to volts,
    the transducer's output span, its rms noise, the ADC's range and steps, back to SI
    (`rig.scaling.true_to_volts`, vectorised). The values carry any sensor offset already."""
    sensor = next((s for s in rig.sensors.values() if s.measures == MEASURES[field]), None)
    if sensor is None:
        return values.copy()
    volts = sensor.to_volts(values)
    volts = np.clip(volts, min(sensor.volts_low_v, sensor.volts_high_v), max(sensor.volts_low_v, sensor.volts_high_v))
    volts = volts + sensor.noise_rms_v * rng.standard_normal(len(values))
    volts = np.clip(volts, sensor.adc_low_v, sensor.adc_high_v - sensor.lsb_v)
    volts = sensor.adc_low_v + np.floor((volts - sensor.adc_low_v) / sensor.lsb_v + 0.5) * sensor.lsb_v
    return sensor.to_si(volts)


def replicate(rec: Recording, rig, predicted: dict[str, np.ndarray], rng: np.random.Generator) -> Recording:
    """A copy of ``rec`` whose compared channels are the model's prediction read through the sensors."""
    measured = dict(rec.measured)
    for f, y in predicted.items():
        measured[f] = sensor_reading(rig, f, y, rng)
    return dataclasses.replace(rec, measured=measured, path=f"{rec.path} (bootstrap)")


def closed_loop_replicate(rec: Recording, rig_fit, path, rng: np.random.Generator) -> Recording | None:
    """The log's run made again on the fitted model (``rig_fit``): its attached scenario, as long as
    the run lasted, with a fresh sensor-noise seed, so its controller closes the loop through noise
    of its own and its commands follow it, as a real log's do (`--bootstrap-mode closed`). None
    when the log has no readable scenario or the run ends early (the replay replicate then)."""
    from .replay import load_recording, rerun

    outcome = rerun(rec, rig_fit, path, [f"scenario.seed={int(rng.integers(1, 2**31 - 1))}"])
    if outcome is None or outcome.exit_status not in ("success", "completed"):
        return None
    out = load_recording(path, rig_fit)
    return dataclasses.replace(out, path=f"{rec.path} (closed-loop bootstrap)")


def spread(values: list[np.ndarray]) -> np.ndarray:
    """Each parameter's standard deviation over the replicates (NaN with fewer than two)."""
    v = np.array(values, dtype=float)
    return np.std(v, axis=0, ddof=1) if len(v) > 1 else np.full(v.shape[1] if v.ndim == 2 else 0, np.nan)

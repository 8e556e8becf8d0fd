"""Sensor scaling of a rig recipe: SI <-> volts, and what an ADC makes of a voltage.

Each sensor maps its quantity to volts through the recipe's linear scaling (a transducer's
output saturates at the ends of its span, e.g. a 0-10 bar gauge reads 0 V in a vacuum), adds
Gaussian noise of the recipe's rms, is clipped to the ADC input range and
quantised to the ADC's resolution.  The driver side (`volts_to_si`) is the same
conversion a hardware driver uses.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit

# per-sensor scaling columns
(VOLTS_LOW, VALUE_LOW, SI_PER_VOLT, ADC_LOW, ADC_HIGH, LSB, NOISE_RMS, OUT_LOW, OUT_HIGH, TRUE_OFFSET,
 N_SCALE) = range(11)


def scaling_table(rig, names) -> np.ndarray:
    """Each sensor's row. TRUE_OFFSET is the simulated sensor's own error ([simulated_plant]
    sensor_offset_*): the transducer reads it on top of the truth, and no driver knows it."""
    table = np.zeros((len(names), N_SCALE))
    for i, name in enumerate(names):
        s = rig.sensors[name]
        table[i] = (s.volts_low_v, s.value_low, s.si_per_volt, s.adc_low_v, s.adc_high_v, s.lsb_v, s.noise_rms_v,
                    min(s.volts_low_v, s.volts_high_v), max(s.volts_low_v, s.volts_high_v),
                    rig.simulated_plant.sensor_offset(s.measures))
    return table


@njit(cache=True)
def true_to_volts(values, table, normals, out):
    """Volts the ADC reports for true SI values, with noise and quantisation."""
    for i in range(values.shape[0]):
        v = table[i, VOLTS_LOW] + (values[i] + table[i, TRUE_OFFSET] - table[i, VALUE_LOW]) / table[i, SI_PER_VOLT]
        v = min(max(v, table[i, OUT_LOW]), table[i, OUT_HIGH])  # the transducer saturates at its output span
        v += table[i, NOISE_RMS] * normals[i]
        v = min(max(v, table[i, ADC_LOW]), table[i, ADC_HIGH] - table[i, LSB])
        code = np.floor((v - table[i, ADC_LOW]) / table[i, LSB] + 0.5)
        out[i] = table[i, ADC_LOW] + code * table[i, LSB]


@njit(cache=True)
def volts_to_si(volts, table, out):
    """The recipe's linear scaling, volts -> SI (what every driver does)."""
    for i in range(volts.shape[0]):
        out[i] = table[i, VALUE_LOW] + (volts[i] - table[i, VOLTS_LOW]) * table[i, SI_PER_VOLT]

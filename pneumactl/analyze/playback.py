"""The playback report (ch. II A3, Fig. 2-16): how closely a replay carried out the X position
and the Z force of the teach run it replays.

The replay logs what it replays, low-passed without lag at the playback's recording cutoff:
/controller/reference holds the taught position x_d (the teach log's x_m), the taught push
F_push (what pushed the Z slide when taught: the teach log's Z set-point and the operator's
load-cell force) and the set-point F_dz its Z loop was given (F_push; the Z set-point alone
with law = "paper"). The Z force of the replay is its actuator force from the Z chambers'
pressures (Eq. 3, ch. II). It is compared with F_push (the task's force) and with F_dz (the
loop's tracking); the taught force's rms is taken beyond the Z slide's weight, which both runs
carry and which would otherwise make any error look small.
"""

from __future__ import annotations

import numpy as np


def _rms(v: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(v))))


def playback_report(t: np.ndarray, x: np.ndarray, x_d: np.ndarray, f_az: np.ndarray, f_push: np.ndarray,
                    f_dz: np.ndarray, weight_n: float) -> dict | None:
    n = min(len(t), len(x), len(x_d), len(f_az), len(f_push), len(f_dz))
    if n < 3:
        return None
    t, x, x_d, f_az, f_push, f_dz = t[:n], x[:n], x_d[:n], f_az[:n], f_push[:n], f_dz[:n]
    e_x, e_z = x - x_d, f_az - f_push
    taught_rms = _rms(f_push - weight_n)
    return {
        "duration_s": float(t[-1] - t[0]),
        "x_rms_error_m": _rms(e_x),
        "x_max_error_m": float(np.max(np.abs(e_x))),
        "x_taught_range_m": float(np.ptp(x_d)),
        "z_force_rms_error_n": _rms(e_z),
        "z_force_max_error_n": float(np.max(np.abs(e_z))),
        "z_force_taught_rms_n": taught_rms,
        "z_force_rms_error_ratio": _rms(e_z) / taught_rms if taught_rms > 0 else None,
        "z_setpoint_rms_error_n": _rms(f_az - f_dz),
        "z_weight_n": float(weight_n),
    }

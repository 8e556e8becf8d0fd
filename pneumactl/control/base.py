"""The controller contract shared by simulation and live runs.

A controller is an object with `reset()` and `step(meas, dt_s) -> command`:
``meas`` is the measurement vector of `control.measurement.MEAS_FIELDS` (sensor
values after scaling and filtering, never plant truth), ``dt_s`` the time since
the previous step, and the command is one voltage per valve of the rig, in the
order of the recipe's [[valve]] tables.  After each step `terms` holds its
internal quantities (references, estimates, sliding variable), named by
`term_names`, and `log_channels` says which of them go to which log channel.
A controller never reads a clock or touches a device.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class Controller(Protocol):
    name: str
    term_names: tuple[str, ...]
    log_channels: dict[str, tuple[str, ...]]
    terms: np.ndarray

    def reset(self) -> None: ...

    def step(self, meas: np.ndarray, dt_s: float) -> np.ndarray: ...

    def describe(self) -> dict[str, float | str]: ...

"""The controller contract shared by simulation and live runs.

A controller is an object with `reset()` and `step(meas, dt_s) -> command`:
``meas`` is the measurement vector of `control.measurement.MEAS_FIELDS` (sensor
values after scaling and filtering, never plant truth), ``dt_s`` the time since
the previous step, and the command is one value per valve of the rig, in the
order of the recipe's [[valve]] tables: volts for a proportional valve, -1 / 0 / +1
(exhaust / seal / charge) for a solenoid.  After each step `terms` holds its
internal quantities (references, estimates, sliding variable), named by
`term_names`, and `log_channels` says which of them go to which log channel.
A controller never reads a clock or touches a device.

For the simulation engine a controller also offers ``compiled = (kernel, prm, state)``:
its law as a compiled function of `CONTROL_SIG`, which its own `step` calls too, so the
engine can run whole blocks without returning to Python -- and without a central switch
over the laws (`sim.compose` builds the block loop around the kernel it names).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .._jit import njit, types

_F8, _VEC = types.float64, types.float64[::1]
# kernel(t, dt, meas, prm, state, terms, command)
CONTROL_SIG = types.void(_F8, _F8, _VEC, _VEC, _VEC, _VEC, _VEC)


class Controller(Protocol):
    name: str
    term_names: tuple[str, ...]
    log_channels: dict[str, tuple[str, ...]]
    terms: np.ndarray

    def reset(self) -> None: ...

    def step(self, meas: np.ndarray, dt_s: float) -> np.ndarray: ...

    def describe(self) -> dict[str, float | str]: ...


class KernelController:
    """What a controller whose whole law is one kernel of `CONTROL_SIG` needs around it: set
    ``_kernel``, ``_prm``, ``_state``, ``_command``, ``terms`` and ``settings`` in __init__."""

    name: str
    t_s: float = 0.0

    @property
    def compiled(self) -> tuple:
        """(kernel, prm, state) for the simulation engine's compiled blocks."""
        return self._kernel, self._prm, self._state

    def reset(self) -> None:
        self.t_s = 0.0
        self.terms[:] = 0.0

    def step(self, meas: np.ndarray, dt_s: float) -> np.ndarray:
        self._kernel(self.t_s, dt_s, np.ascontiguousarray(meas, dtype=float), self._prm, self._state, self.terms,
                     self._command)
        self.t_s += dt_s
        return self._command

    def describe(self) -> dict:
        return {"controller": self.name, **self.settings}


def pack(*parts: np.ndarray) -> np.ndarray:
    """Several parameter arrays as one flat vector for a kernel: [n, start_0 ... start_n, data]."""
    n = len(parts)
    head = n + 2
    starts = np.cumsum([head] + [len(p) for p in parts])
    return np.concatenate([[float(n)], starts.astype(float), *[np.asarray(p, dtype=float).ravel() for p in parts]])


@njit(cache=True)
def part(flat, i):
    """Part i of a `pack`ed vector (a view)."""
    return flat[int(flat[1 + i]):int(flat[2 + i])]


def check_drives(controller_name: str, rig, *, valves: int | None = None, connection: str | None = None,
                 proportional: bool = False, plants: tuple[str, ...] | None = None) -> None:
    """A controller that cannot drive a rig is a usage error with the reason (exit 2)."""
    from ..errors import UsageError

    why = None
    if plants is not None and rig.plant not in plants:
        why = f"it drives the {' or '.join(plants)} plant, {rig.name} is a {rig.plant}"
    elif valves is not None and len(rig.valves) != valves:
        why = f"it commands {valves} valve(s), {rig.name} has {len(rig.valves)}"
    elif connection is not None and any(vb.connection != connection for vb in rig.valves):
        why = f"it needs a {connection} valve, {rig.name} has {', '.join(vb.connection for vb in rig.valves)}"
    elif proportional and any(vb.is_solenoid for vb in rig.valves):
        why = f"it needs proportional valves, {rig.name} has on/off solenoids"
    if why:
        raise UsageError(f"controller {controller_name} cannot drive rig {rig.name}: {why}")

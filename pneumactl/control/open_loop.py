"""Open-loop valve commands from the scenario: steps and ramps in time, per valve.

What a lab runs to characterise a rig (valve steps, a pressure build-up, a drop test), and
what lets the physics be tested with no control law in the way. A scenario's [[command]]
tables each say a valve ("*": every valve), a time, and either ``volts`` or an ``opening``
from -1 to 1: for a proportional valve the fraction of the way from its null to its far end
(+: towards max_voltage), for a solenoid its sign (-1 exhaust, 0 seal, +1 charge). A command
holds until the next (a step), or the next is reached along a straight line (``ramp = true``).
Every valve starts closed: a spool at its null voltage, a solenoid sealed.
"""

from __future__ import annotations

import numpy as np

from .._jit import kernel
from .base import CONTROL_SIG, KernelController, pack, part


@kernel(CONTROL_SIG)
def open_loop_kernel(t, dt, meas, prm, state, terms, command):
    """prm packs, per valve: times [s], values, ramp flags (1: reach this value along a line
    from the previous one); then each valve's kind (1: solenoid)."""
    n = int(prm[0]) // 3
    kinds = part(prm, 3 * n)
    for v in range(n):
        times, values, ramps = part(prm, 3 * v), part(prm, 3 * v + 1), part(prm, 3 * v + 2)
        i = np.searchsorted(times, t, side="right") - 1
        value = values[max(i, 0)]
        if 0 <= i < times.shape[0] - 1 and ramps[i + 1] > 0.5:
            frac = (t - times[i]) / (times[i + 1] - times[i])
            value = values[i] + (values[i + 1] - values[i]) * frac
        if kinds[v] > 0.5:
            value = float(np.sign(value))
        command[v] = value
        terms[v] = value


def _command_value(vb, c: dict) -> float:
    if c["volts"] is not None:
        if vb.is_solenoid:
            from ..errors import UsageError

            raise UsageError(f"[[command]] at {c['t_s']:g} s: valve {vb.name} is a solenoid, give it an opening")
        return float(c["volts"])
    o = float(c["opening"])
    if vb.is_solenoid:
        return float(np.sign(o))
    v = vb.valve
    null = v.null_voltage_v
    return null + o * ((v.max_voltage_v - null) if o >= 0 else (null - v.min_voltage_v))


class OpenLoop(KernelController):
    """Plays the scenario's per-valve schedule; one term per valve (its command)."""

    name = "open-loop"

    def __init__(self, rig, commands: tuple[dict, ...]):
        from ..errors import UsageError

        names = [vb.name for vb in rig.valves]
        for c in commands:
            if c["valve"] != "*" and c["valve"] not in names:
                raise UsageError(f"[[command]] at {c['t_s']:g} s: rig {rig.name} has no valve {c['valve']!r} "
                                 f"(it has {', '.join(names)})")
        parts, kinds = [], []
        self.schedule = {}
        for vb in rig.valves:
            mine = [c for c in commands if c["valve"] in ("*", vb.name)]
            times, values, ramps = [0.0], [0.0 if vb.is_solenoid else vb.valve.null_voltage_v], [0.0]
            for c in mine:
                if len(times) > 1 and c["t_s"] <= times[-1]:  # (the tables come in time order)
                    raise UsageError(f"[[command]]: two commands for valve {vb.name} at {c['t_s']:g} s")
                if c["t_s"] == 0.0 and len(times) == 1:
                    values[0] = _command_value(vb, c)
                    continue
                times.append(c["t_s"])
                values.append(_command_value(vb, c))
                ramps.append(1.0 if c["ramp"] else 0.0)
            parts += [np.array(times), np.array(values), np.array(ramps)]
            kinds.append(1.0 if vb.is_solenoid else 0.0)
            self.schedule[vb.name] = list(zip(times, values, ramps))
        self._prm = pack(*parts, np.array(kinds))
        self.term_names = tuple(vb.command_field for vb in rig.valves)
        self.log_channels = {"/controller/command": self.term_names}
        self.terms = np.zeros(len(self.term_names))
        self._state = np.zeros(1)
        self._command = np.zeros(len(self.term_names))
        self._kernel = open_loop_kernel
        self.t_s = 0.0

    def describe(self) -> dict:
        return {"controller": self.name, "schedule": {k: [list(p) for p in v] for k, v in self.schedule.items()}}


# --- the law's declaration (control/spec.py) ----------------------------------------------------
from ..rig.schema import Section  # noqa: E402
from .spec import ControllerSpec  # noqa: E402


def _build(rig, s, ref: dict, scenario=None):
    return OpenLoop(rig, scenario.commands if scenario is not None else ())


SPEC = ControllerSpec("open-loop", "per-valve steps and ramps from the scenario's [[command]] tables (rig "
                      "characterisation)", None, Section((), required=False), _build, default_scenario="valve-steps",
                      plays_commands=True)

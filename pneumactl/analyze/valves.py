"""A run's valves by role, from its log's run metadata (the rig recipe's [[valve]] tables as the run
saw them): what reports and plots read instead of fixed field names, so a rig whose valves have
other names gets the same sections."""

from __future__ import annotations

import json
from dataclasses import dataclass

from ..log import schemas

# the command fields of every valve, as log-reader patterns: a proportional valve's volts, a solenoid's state
COMMAND_PATTERNS = ("u_*_v", "s_*")


@dataclass(frozen=True)
class ValveRole:
    name: str
    connection: str  # 4-way, 3-way-a, 3-way-b
    axis: str  # x, or z on the 2-DOF arm
    solenoid: bool
    safe_voltage_v: float | None

    @property
    def field(self) -> str:
        """Its field in /controller/command (`rig.recipe.ValveBinding.command_field`)."""
        return f"s_{self.name}" if self.solenoid else f"u_{self.name}_v"


def valve_roles(log) -> list[ValveRole]:
    """The valves of the rig the log was run on, in the recipe's order (none for a foreign log)."""
    try:
        rig = json.loads(log.metadata.get(schemas.RUN_METADATA, {}).get("parameters", "{}")).get("rig", {})
    except (TypeError, ValueError, AttributeError):
        return []
    if not isinstance(rig, dict):
        return []
    out = []
    while f"valve[{len(out)}].name" in rig:
        table = {k.split(".", 1)[1]: v for k, v in rig.items() if k.startswith(f"valve[{len(out)}].")}
        safe = table.get("safe_voltage")
        out.append(ValveRole(str(table["name"]), str(table.get("connection", "")), str(table.get("axis", "x")),
                             table.get("charge_line") is not None, float(safe) if safe is not None else None))
    return out

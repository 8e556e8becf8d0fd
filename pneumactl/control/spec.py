"""What a control law declares about itself, in its own module as ``SPEC``: its name, a summary,
the schema of its [controller] settings (with units, through `rig.schema`), its default scenario
and how it is built from a rig. `control.registry` finds every ``SPEC`` of `pneumactl.control`
and of the installed packages' entry-point group `pneumactl.controllers`.

A law's builder receives its settings as one typed object (a frozen dataclass made from the
schema: ``settings.kp``, SI values, None for an optional setting left out), not a dict.
"""

from __future__ import annotations

import functools
import keyword
from dataclasses import dataclass, make_dataclass
from typing import Any, Callable

from ..rig.schema import C, Section


def _attribute(name: str) -> str:
    return name + "_" if keyword.iskeyword(name) else name


@dataclass(frozen=True)
class ControllerSpec:
    name: str
    summary: str
    reference_quantity: str | None  # "position", "force", "pressure", or None (nothing to track)
    settings: Section
    make: Callable  # (rig, settings: the typed settings, reference dict, scenario) -> Controller
    default_scenario: str = ""  # the paper's headline experiment for it (`pneumactl sim NAME`)
    plays_commands: bool = False  # it plays the scenario's [[command]] tables (open loop)
    presses_on_a_wall: bool = False  # its experiment is a contact: the scenario's wall must be in reach
    tracks_pressures: bool = False  # inner loops track chamber-pressure set-points: the pressure-tracking report applies

    @functools.cached_property
    def settings_type(self) -> type:
        """A frozen dataclass with one field per setting of the schema (a Python keyword gets a
        trailing underscore: the pressure loops' `lambda` is `settings.lambda_`)."""
        camel = "".join(w.capitalize() for w in self.name.replace("-", "_").split("_"))
        return make_dataclass(f"{camel}Settings", [(_attribute(f.name), Any, None) for f in self.settings.fields],
                              frozen=True)

    def typed(self, values: dict) -> Any:
        known = {f.name for f in self.settings.fields}
        return self.settings_type(**{_attribute(k): v for k, v in values.items() if k in known})

    def build(self, rig, settings: dict, reference: dict | None = None, scenario=None):
        """The controller for a rig from a scenario's [controller] values (SI, as `load_scenario` reads them)."""
        return self.make(rig, self.typed(settings), reference or {}, scenario)


LAW_SETTING = C("law", ["pneumactl", "paper"], required=False)  # "paper": the literal law (pneumactl paper check)


def refuse(text: str):
    from ..errors import UsageError

    raise UsageError(text)


def chamber_pressure_in_reach(rig, key: str, value_pa: float | None, low_pa: float | None = None,
                              high_pa: float | None = None, what: str = "") -> None:
    """A pressure a chamber must hold: between atmosphere and the supply (absolute), or it can never be made."""
    low = rig.air.p_atm_pa if low_pa is None else low_pa
    high = rig.air.p_supply_pa if high_pa is None else high_pa
    if value_pa is not None and not low <= value_pa <= high:
        refuse(f"controller.{key} = {value_pa / 1e3:g} kPa abs{what}: outside what rig {rig.name}'s valves can "
               f"make ({low / 1e3:g} ... {high / 1e3:g} kPa abs)")

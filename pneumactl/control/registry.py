"""The controllers a scenario or `pneumactl sim/run CONTROLLER` can name: every ``SPEC`` a module
of `pneumactl.control` declares (control/spec.py), and every one an installed package offers
through the entry-point group `pneumactl.controllers` (an entry point names its ``SPEC``, e.g.
``my-law = "my_package.my_law:SPEC"``). Adding a law is a module of its own, nothing else."""

from __future__ import annotations

import functools
import importlib
import pkgutil
from collections.abc import Mapping

from .spec import ControllerSpec

ENTRY_POINT_GROUP = "pneumactl.controllers"
# the order the shipped laws are listed in (the paper's); laws found beyond them follow by name
LISTED_FIRST = ("mrac", "force-smc", "teach", "playback", "open-loop", "hop-energetic", "hop-solenoid", "hop-raibert",
                "oscillator", "sigmoid-contact", "passive-force", "pressure-smc", "impedance")


@functools.lru_cache(maxsize=1)
def _found() -> dict[str, ControllerSpec]:
    from importlib.metadata import entry_points

    from ..errors import UsageError

    specs: list[ControllerSpec] = []
    package = importlib.import_module(__package__)
    for module in pkgutil.iter_modules(package.__path__):
        spec = getattr(importlib.import_module(f"{__package__}.{module.name}"), "SPEC", None)
        if isinstance(spec, ControllerSpec):
            specs.append(spec)
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        try:
            spec = ep.load()
        except Exception as exc:  # an installed plug-in that cannot load names itself
            raise UsageError(f"controller plug-in {ep.name} ({ep.value}) cannot be loaded: {exc}") from None
        if not isinstance(spec, ControllerSpec):
            raise UsageError(f"controller plug-in {ep.name} ({ep.value}) is not a ControllerSpec")
        specs.append(spec)
    by_name: dict[str, ControllerSpec] = {}
    for spec in specs:
        if spec.name in by_name and by_name[spec.name] is not spec:
            raise UsageError(f"two controllers are named {spec.name!r}")
        by_name[spec.name] = spec
    order = {name: i for i, name in enumerate(LISTED_FIRST)}
    return dict(sorted(by_name.items(), key=lambda kv: (order.get(kv[0], len(order)), kv[0])))


class _Controllers(Mapping):
    """name -> ControllerSpec, found on first use (the law modules import numba)."""

    def __getitem__(self, name: str) -> ControllerSpec:
        return _found()[name]

    def __iter__(self):
        return iter(_found())

    def __len__(self) -> int:
        return len(_found())


CONTROLLERS: Mapping[str, ControllerSpec] = _Controllers()


def controller_spec(name: str) -> ControllerSpec:
    from ..errors import UsageError

    if name not in CONTROLLERS:
        raise UsageError(f"unknown controller {name!r} (known: {', '.join(CONTROLLERS)})")
    return CONTROLLERS[name]


def default_scenario(name: str) -> str:
    """The scenario `pneumactl sim NAME` runs without --scenario ("" when the law names none)."""
    return CONTROLLERS[name].default_scenario if name in CONTROLLERS else ""

"""Which driver(s) serve a rig: the embedded `sim`, one vendor for all channels, or the
recipe's own [daq] choice (analog in and out may come from different boards)."""

from __future__ import annotations

from ..errors import UsageError

VENDORS = ("nidaqmx", "uldaq", "labjack")
CHOICES = ("sim", "recipe", *VENDORS)


def vendor_driver(name: str, rig, sensors: tuple[str, ...], valves: tuple[str, ...], paced: bool):
    if name == "nidaqmx":
        from .nidaqmx_driver import NidaqmxDriver

        return NidaqmxDriver(rig, sensors, valves)
    if name == "uldaq":
        from .uldaq_driver import UldaqDriver

        return UldaqDriver(rig, sensors, valves, paced=paced)
    if name == "labjack":
        from .labjack_driver import LabjackDriver

        return LabjackDriver(rig, sensors, valves)
    plugin = plugin_driver(name)
    if plugin is not None:
        return plugin(rig, sensors, valves, paced=paced)
    raise UsageError(f"unknown driver {name!r} (choose from {', '.join(CHOICES)})")


ENTRY_POINT_GROUP = "pneumactl.drivers"  # an installed package's driver: `name = "package.module:DriverClass"`


def plugin_driver(name: str):
    """A driver class an installed package offers under this name (its constructor takes the rig, the
    sensor and valve names it serves and `paced`, like the vendors' drivers of hw/), or None."""
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name == name:
            try:
                return ep.load()
            except Exception as exc:
                raise UsageError(f"driver plug-in {name} ({ep.value}) cannot be loaded: {exc}") from None
    return None


def make_driver(choice: str, rig, *, x0_m: float = 0.0, seed: int = 0, at_rest: bool = False,
                plant_options: dict | None = None):
    """``plant_options``: how the sim driver's plant starts (a scenario's [initial], [environment],
    [hand]); a hardware rig starts where it is."""
    if choice not in CHOICES:
        plugin = plugin_driver(choice)
        if plugin is None:
            raise UsageError(f"unknown driver {choice!r} (choose from {', '.join(CHOICES)})")
        return plugin(rig, tuple(rig.sensors), tuple(vb.name for vb in rig.valves), paced=True)
    if choice == "sim":
        from .sim import SimDriver

        return SimDriver(rig, x0_m=x0_m, seed=seed, at_rest=at_rest, plant_options=plant_options)
    sensors = tuple(rig.sensors)
    valves = tuple(vb.name for vb in rig.valves)
    if choice in VENDORS:
        return vendor_driver(choice, rig, sensors, valves, paced=True)
    # the recipe's choice: inputs pace the loop, outputs may be on another board
    ai = rig.daq.get("analog_input_driver")
    outs = {vb.driver for vb in rig.valves}
    if len(outs) != 1:
        raise UsageError(f"rig {rig.name}: valves on several drivers ({', '.join(sorted(outs))}) are not supported")
    (ao,) = outs
    if ai == ao:
        return vendor_driver(ai, rig, sensors, valves, paced=True)
    from .composite import CompositeDriver

    return CompositeDriver(vendor_driver(ai, rig, sensors, (), paced=True),
                           vendor_driver(ao, rig, (), valves, paced=False))

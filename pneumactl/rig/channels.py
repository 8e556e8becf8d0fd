"""Channel names each DAQ driver accepts, checked when a recipe is loaded and again when a
driver other than the recipe's own is chosen for a run (`--driver labjack` on a rig wired
for NI would otherwise send NI names to LJM).

The names are the vendors' own:
- NI-DAQmx physical channels: ``Dev1/ai0``, ``Dev1/ao0``, ``Dev1/port0/line3`` (one DO
  line per channel; ``PXI1Slot2/ai0``, ``cDAQ1Mod1/ai0`` alike);
- Measurement Computing (uldaq): ``board<N>/ai<k>``, ``board<N>/ao<k>``, digital lines
  ``board<N>/port<P>/line<k>`` (P: the index in the board's list of digital ports), the board
  being the index in uldaq's device inventory;
- LabJack LJM register names: ``AIN<k>`` in, ``DAC<k>`` / ``TDAC<k>`` out, digital lines
  ``FIO<k>``, ``EIO<k>``, ``CIO<k>``, ``MIO<k>``;
- the embedded ``sim`` rig takes any name (it labels, it does not address).
"""

from __future__ import annotations

import re

_NI_DEVICE = r"[A-Za-z][A-Za-z0-9_]*"
PATTERNS: dict[str, dict[str, tuple[str, str]]] = {
    # driver -> role -> (regex, what a user should write)
    "nidaqmx": {"ai": (rf"{_NI_DEVICE}/ai\d+", "Dev1/ai0"), "ao": (rf"{_NI_DEVICE}/ao\d+", "Dev1/ao0"),
                "line": (rf"{_NI_DEVICE}/port\d+/line\d+", "Dev1/port0/line0")},
    "uldaq": {"ai": (r"board\d+/ai\d+", "board0/ai0"), "ao": (r"board\d+/ao\d+", "board0/ao0"),
              "line": (r"board\d+/port\d+/line\d+", "board0/port0/line0")},
    "labjack": {"ai": (r"AIN\d+", "AIN0"), "ao": (r"T?DAC\d+", "DAC0"), "line": (r"(FIO|EIO|CIO|MIO)\d+", "FIO0")},
}
ROLE_TEXT = {"ai": "an analog input", "ao": "an analog output", "line": "a digital output line"}


def channel_problem(driver: str, role: str, name: object) -> str | None:
    """Why ``name`` is not a ``role`` channel ("ai", "ao", "line") of ``driver``; None if it is."""
    if driver == "sim":
        return None
    roles = PATTERNS.get(driver)
    if roles is None:
        return f"unknown driver {driver!r} (known: sim, {', '.join(PATTERNS)})"
    if role not in roles:
        return f"the {driver} driver has no {ROLE_TEXT[role]} channels (solenoid valves need digital lines)"
    pattern, example = roles[role]
    if not isinstance(name, str) or not re.fullmatch(pattern, name):
        return f"{name!r} is not {ROLE_TEXT[role]} channel name of {driver} (expected e.g. {example!r})"
    return None


def rig_channel_keys(rig, sensors=None, valves=None):
    """(recipe key, driver named in the recipe, role, channel) of every channel of a rig."""
    for name, s in rig.sensors.items():
        if sensors is None or name in sensors:
            yield f"sensors.{name}.channel", s.driver, "ai", s.channel
    for i, vb in enumerate(rig.valves):
        if valves is not None and vb.name not in valves:
            continue
        if vb.safe_state is None:
            yield f"valve[{i}].channel", vb.driver, "ao", vb.channel
        else:
            yield f"valve[{i}].charge_line", vb.driver, "line", vb.charge_line
            yield f"valve[{i}].exhaust_line", vb.driver, "line", vb.exhaust_line


def check_rig_channels_for(driver: str, rig, sensors=None, valves=None) -> None:
    """Every channel a driver will serve must be one of its names: a usage error naming the
    recipe key otherwise (the recipe is fine for its own drivers; the choice is not)."""
    from ..errors import UsageError

    for key, _own, role, channel in rig_channel_keys(rig, sensors, valves):
        problem = channel_problem(driver, role, channel)
        if problem:
            raise UsageError(f"--driver {driver} cannot serve rig {rig.name}: {rig.path}: {key}: {problem}")

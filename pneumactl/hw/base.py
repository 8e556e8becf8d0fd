"""The driver contract every rig I/O path implements, the simulated rig included.

Lifecycle (after ros2_control's configure -> activate -> deactivate):

    open()          configure: claim the device, create channels from the recipe
    start(period)   activate: start the sample clock or the pacer
    wait() -> Cycle block until the next control cycle (hardware clock or pacer)
    read()  -> volts, one per input channel, in `inputs` order
    write(commands) one per output, in `outputs` order: volts for a proportional
                    valve, a SolenoidState for an on/off valve
    safe()          every output to its safe value (the recipe's closed voltage or
                    solenoid state); callable at any time, any number of times
    close()         release the device (after safe())

Drivers deal in volts: scaling to SI is the recipe's, done once above the driver.
A driver never decides control; the live loop never touches a vendor API.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..errors import EXIT_UNAVAILABLE, PneumactlError


class HardwareUnavailable(PneumactlError):
    """A vendor package, native library or device is missing (exit code 69)."""

    exit_code = EXIT_UNAVAILABLE


class DriverFault(PneumactlError):
    """The device failed during a run (exit code 1)."""


@dataclass
class Cycle:
    t_s: float  # time of this cycle since start()
    late: bool  # the cycle began after its deadline (beyond the tolerance)
    missed: int  # whole periods skipped before it


@dataclass(frozen=True)
class ChannelInfo:
    name: str  # the recipe's sensor or valve name
    direction: str  # "in" or "out"
    channel: str  # device channel ("Dev1/ai0", "board0/ao0", "AIN0", a pair of DO lines)
    unit: str  # "V" or "state"
    range_v: tuple[float, float]


class Driver(Protocol):
    name: str
    inputs: tuple[str, ...]  # sensor names
    outputs: tuple[str, ...]  # valve names

    def describe(self) -> list[ChannelInfo]: ...

    def open(self) -> None: ...

    def start(self, period_s: float) -> None: ...

    def wait(self) -> Cycle: ...

    def read(self) -> np.ndarray: ...

    def write(self, commands) -> None: ...

    def safe(self) -> None: ...

    def close(self) -> None: ...


def vendor_import(module: str, extra: str):
    """Import a vendor package lazily; a missing one is exit code 69 with the fix in one line."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise HardwareUnavailable(f"the {module} package is not installed ({exc.msg}): "
                                  f"pip install 'pneumactl[{extra}]'") from None
    except OSError as exc:  # a package whose native library is missing
        raise HardwareUnavailable(f"{module} cannot load its native library: {exc}") from None


def describe_rig_channels(rig, sensors: tuple[str, ...], valves: tuple[str, ...]) -> list[ChannelInfo]:
    out = [ChannelInfo(n, "in", rig.sensors[n].channel, "V", (rig.sensors[n].adc_low_v, rig.sensors[n].adc_high_v))
           for n in sensors]
    for vb in rig.valves:
        if vb.name not in valves:
            continue
        if vb.safe_state is None:
            out.append(ChannelInfo(vb.name, "out", vb.channel, "V", (vb.valve.min_voltage_v, vb.valve.max_voltage_v)))
        else:
            out.append(ChannelInfo(vb.name, "out", f"{vb.charge_line},{vb.exhaust_line}", "state", (0.0, 1.0)))
    return out

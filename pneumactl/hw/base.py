"""The driver contract every rig I/O path implements, the simulated rig included.

Lifecycle (after ros2_control's configure -> activate -> deactivate):

    open()          configure: claim the device, create channels from the recipe
    start(period)   activate: start the sample clock or the pacer
    wait() -> Cycle block until the next control cycle (hardware clock or pacer)
    read()  -> volts, one per input channel, in `inputs` order
    write(commands) one per output, in `outputs` order: volts for a proportional
                    valve, a SolenoidState for an on/off valve
    safe() -> SafeOutcome
                    every output to its safe value (the recipe's closed voltage or
                    solenoid state), each output independently of the others;
                    callable at any time, any number of times; never raises: what
                    the device refused is in the outcome, with what still guards it
    close() -> list[str]
                    release the device (after safe()); never raises; returns notes
                    worth logging (a watchdog left to expire, a refused release)

Drivers deal in volts: scaling to SI is the recipe's, done once above the driver.
A driver never decides control; the live loop never touches a vendor API.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ..errors import EXIT_UNAVAILABLE, PneumactlError


class HardwareUnavailable(PneumactlError):
    """A vendor package, native library or device is missing (exit code 69)."""

    exit_code = EXIT_UNAVAILABLE


class DriverFault(PneumactlError):
    """The device failed during a run (exit code 1)."""


class DeviceLost(DriverFault):
    """The device went away during a run: unplugged, powered off, its link lost (exit code 69)."""

    exit_code = EXIT_UNAVAILABLE


@dataclass
class SafeOutcome:
    """What one safe() achieved: per output, confirmed by the device or not (and why not)."""

    confirmed: list[str] = field(default_factory=list)  # outputs whose safe write the device accepted
    refused: list[str] = field(default_factory=list)  # "main: write refused by Dev1 (-201003 ...)"
    guard: str = ""  # what still puts the refused outputs safe ("relying on the hardware watchdog, 50 ms")
    device_lost: bool = False  # a refusal said the device is gone

    @property
    def ok(self) -> bool:
        return not self.refused

    def merge(self, other: "SafeOutcome") -> "SafeOutcome":
        return SafeOutcome(self.confirmed + other.confirmed, self.refused + other.refused,
                           "; ".join(g for g in (self.guard, other.guard) if g),
                           self.device_lost or other.device_lost)

    def text(self) -> str:
        """The "outputs safe" event of the stop path: what was confirmed; else what was refused,
        what still guards it, and what was confirmed all the same."""
        if self.ok:
            return "outputs safe: " + (", ".join(self.confirmed) if self.confirmed else "no outputs")
        text = "outputs NOT confirmed safe: " + "; ".join(self.refused) + "; " + (
            self.guard or "nothing else puts them safe: check the rig by hand")
        return text + (f"; confirmed safe: {', '.join(self.confirmed)}" if self.confirmed else "")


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

    def safe(self) -> SafeOutcome: ...

    def close(self) -> list[str]: ...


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


def safe_label(vb) -> str:
    """How the "outputs safe" event names one output at its safe value."""
    return f"{vb.name} at {vb.safe_voltage_v:g} V" if vb.safe_state is None else f"{vb.name} {vb.safe_state.name.lower()}"


def put_safe(driver) -> SafeOutcome:
    """driver.safe(), for the stop path: whatever the driver does, an outcome and no exception."""
    try:
        out = driver.safe()
    except Exception as exc:  # a driver that breaks its contract: still one line, still logged
        return SafeOutcome(refused=[f"safe() failed: {one_line(exc)}"])
    return out if isinstance(out, SafeOutcome) else SafeOutcome(confirmed=["outputs"])


def close_quietly(driver) -> list[str]:
    """driver.close(), for the stop path: its notes, and no exception."""
    try:
        notes = driver.close()
    except Exception as exc:
        return [f"closing the driver failed: {one_line(exc)}"]
    return list(notes or [])


def one_line(exc: BaseException) -> str:
    """Vendor messages run to a dozen lines (task name, status code); the first says what."""
    text = str(exc).strip()
    return (text.splitlines()[0] if text else "") or type(exc).__name__

"""Measurement Computing boards through `uldaq` (extra: pneumactl[mcc]), e.g. the
PCIM-DDA06/16 analog-output board of the ch. II rig.

uldaq offers no hardware-timed single-point mode, so a board that paces the loop
uses the sleep-then-spin pacer; as an output-only board beside another input
board it is written once per cycle.  Channels are "board<N>/ao<k>" / "board<N>/ai<k>".
"""

from __future__ import annotations

import numpy as np

from .base import Cycle, HardwareUnavailable, describe_rig_channels, vendor_import
from .pacing import SleepSpinPacer


def _parse(channel: str) -> tuple[int, str, int]:
    board, ch = channel.split("/")
    kind = "ao" if ch.startswith("ao") else "ai"
    return int(board.removeprefix("board")), kind, int(ch[2:])


class UldaqDriver:
    name = "uldaq"

    def __init__(self, rig, sensors: tuple[str, ...], valves: tuple[str, ...], paced: bool = True):
        self.rig, self.inputs, self.outputs = rig, tuple(sensors), tuple(valves)
        self.bindings = [vb for vb in rig.valves if vb.name in self.outputs]
        if any(vb.safe_state is not None for vb in self.bindings):
            raise HardwareUnavailable("the uldaq driver drives proportional valves only (no solenoid lines)")
        self.paced = paced
        self.pacer = SleepSpinPacer()
        self.device = self.ai = self.ao = None

    def describe(self):
        return describe_rig_channels(self.rig, self.inputs, self.outputs)

    def open(self) -> None:
        ul = self.ul = vendor_import("uldaq", "mcc")
        try:
            devices = ul.get_daq_device_inventory(ul.InterfaceType.ANY)
            boards = {_parse(c)[0] for c in [self.rig.sensors[n].channel for n in self.inputs]
                      + [vb.channel for vb in self.bindings]}
            if len(boards) != 1:
                raise HardwareUnavailable(f"uldaq: one board per driver, the recipe uses {sorted(boards)}")
            (board,) = boards
            if board >= len(devices):
                raise HardwareUnavailable(f"uldaq: board {board} not found ({len(devices)} device(s) present)")
            self.device = ul.DaqDevice(devices[board])
            self.device.connect()
            self.ai = self.device.get_ai_device() if self.inputs else None
            self.ao = self.device.get_ao_device() if self.bindings else None
        except HardwareUnavailable:
            raise
        except Exception as exc:  # ULException: no library, no device
            raise HardwareUnavailable(f"uldaq: cannot open the device: {exc}") from None
        self.safe()

    def start(self, period_s: float) -> None:
        self.pacer.start(period_s)

    def wait(self) -> Cycle:
        return self.pacer.wait()

    def read(self) -> np.ndarray:
        ul = self.ul
        return np.array([self.ai.a_in(_parse(self.rig.sensors[n].channel)[2], ul.AiInputMode.SINGLE_ENDED,
                                      ul.Range.BIP10VOLTS, ul.AInFlag.DEFAULT) for n in self.inputs])

    def write(self, commands) -> None:
        ul = self.ul
        for vb, c in zip(self.bindings, commands):
            self.ao.a_out(_parse(vb.channel)[2], ul.Range.UNI10VOLTS, ul.AOutFlag.DEFAULT, float(vb.valve.saturate(c)))

    def safe(self) -> None:
        if self.ao is None:
            return
        ul = self.ul
        for vb in self.bindings:
            self.ao.a_out(_parse(vb.channel)[2], ul.Range.UNI10VOLTS, ul.AOutFlag.DEFAULT, vb.safe_voltage_v)

    def close(self) -> None:
        if self.device is None:
            return
        try:
            self.safe()
        finally:
            try:
                self.device.disconnect()
            finally:
                self.device.release()
                self.device = self.ai = self.ao = None

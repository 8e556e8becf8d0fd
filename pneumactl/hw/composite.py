"""Inputs on one board, outputs on another (the ch. II rig: NI PCI-6031E in,
Measurement Computing PCIM-DDA06/16 out).  The input driver paces the loop."""

from __future__ import annotations


class CompositeDriver:
    def __init__(self, inputs_driver, outputs_driver):
        self.i, self.o = inputs_driver, outputs_driver
        self.name = f"{inputs_driver.name}+{outputs_driver.name}"
        self.inputs, self.outputs = inputs_driver.inputs, outputs_driver.outputs

    @property
    def watchdog(self) -> str:
        return getattr(self.o, "watchdog", "none (the output driver does not say)")

    def describe(self):
        return self.i.describe() + self.o.describe()

    def open(self) -> None:
        self.o.open()  # outputs first, so they are safe before anything is read (open() writes them safe)
        try:
            self.i.open()
        except BaseException:
            self.o.close()
            raise

    def start(self, period_s: float) -> None:
        self.o.start(period_s)
        self.i.start(period_s)

    def wait(self):
        return self.i.wait()

    def read(self):
        return self.i.read()

    def write(self, commands) -> None:
        self.o.write(commands)

    def safe(self):
        return self.o.safe()

    def close(self) -> list[str]:
        """Each board released on its own: a failure on one does not keep the other open."""
        from .base import close_quietly

        return close_quietly(self.o) + close_quietly(self.i)

"""Live-loop timing on the `sim` driver, measured side by side in one run.

    python -m pneumactl.bench.loop [--seconds 20]

Runs `mrac` at 1 kHz through the sim driver twice — the other core idle, then busy
with a spinning process — and prints the loop period error (|period - 1 ms|)
p50 / p99 / p99.9 / max and the late-cycle rate; then trips an interlock (a sensor
dropout) several times and prints the time from the trip to the safe command.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..control.registry import controller_spec
from ..hw.sim import SimDriver, SimFault
from ..rig.recipe import load_rig
from ..run.loop import StopRequest, run_live
from ..sim.scenario import load_scenario


def one_run(seconds: float, d: Path, faults=(), name="run.mcap"):
    rig = load_rig("festo-slt16")
    sc = load_scenario("step-60mm")
    ctrl = controller_spec("mrac").build(rig, sc.controller_settings, sc.reference)
    drv = SimDriver(rig, x0_m=ctrl.reference_at(0.0), seed=1, faults=list(faults))
    out = run_live(rig, sc, ctrl, drv, d / name, seconds, StopRequest())
    return out, drv


def stats(outcome, dt=1e-3) -> str:
    t = outcome.timing
    err = np.abs(t[1:, 1] - dt) * 1e6
    late = outcome.late_cycles
    n = outcome.samples
    return (f"p50 {np.percentile(err, 50):6.1f} us  p99 {np.percentile(err, 99):6.1f} us  "
            f"p99.9 {np.percentile(err, 99.9):7.1f} us  max {err.max():8.1f} us  late {late} of {n} cycles "
            f"({late / n * 100:.3f} %)  compute p99 {np.percentile(t[:, 3], 99) * 1e6:.0f} us")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--trips", type=int, default=7)
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        one_run(0.5, d, name="warm.mcap")  # load the compiled kernels
        idle, _ = one_run(a.seconds, d, name="idle.mcap")
        busy_proc = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        try:
            busy, _ = one_run(a.seconds, d, name="busy.mcap")
        finally:
            busy_proc.kill()
        latencies, delays = [], []
        for i in range(a.trips):
            out, drv = one_run(1.0, d, [SimFault("nan", 0.3, "position")], name=f"trip{i}.mcap")
            latencies.append(out.trip_latency_s)
            delays.append(drv.last_written[-1][0] - 0.3)
    print(f"1 kHz loop on the sim driver, {a.seconds:g} s each (period error = |period - 1 ms|):")
    print(f"  other core idle: {stats(idle)}")
    print(f"  other core busy: {stats(busy)}")
    print(f"interlock trip (position sensor dropout), {a.trips} runs: detection -> safe command written "
          f"median {statistics.median(latencies) * 1e6:.0f} us, max {max(latencies) * 1e6:.0f} us; "
          f"fault onset -> safe command median {statistics.median(delays) * 1e3:.2f} ms, "
          f"max {max(delays) * 1e3:.2f} ms (target: within 2 cycles = 2 ms)")


if __name__ == "__main__":
    main()

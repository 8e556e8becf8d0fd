"""Live-loop timing on the `sim` driver, measured side by side in one run.

    python -m pneumactl.bench.loop [--seconds 20]

Runs `mrac` at 1 kHz through the sim driver with the other core idle, then busy
with a spinning process pinned to it, and prints the loop period error
(|period - 1 ms|) p50 / p99 / p99.9 / max and the late-cycle rate; then trips an
interlock (a sensor dropout) several times and prints the time from the trip to the
safe command.

Beside each loop figure it prints the machine's own floor: the same pacer, at the same
priority on the same core, with nothing to do.  The two alternate in short rounds so
that both see the same weather of a shared virtual machine; the ratio says what the
loop adds to what the machine does anyway.
"""

from __future__ import annotations

import argparse
import gc
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..control.registry import controller_spec
from ..hw.pacing import SleepSpinPacer
from ..hw.sim import SimDriver, SimFault
from ..rig.recipe import load_rig
from ..run.loop import StopRequest, realtime_priority, run_live
from ..run.loop_stats import LoopStats
from ..sim.scenario import load_scenario


def one_run(seconds: float, d: Path, faults=(), name="run.mcap"):
    rig = load_rig("festo-slt16")
    sc = load_scenario("step-60mm")
    ctrl = controller_spec("mrac").build(rig, sc.controller_settings, sc.reference, sc)
    drv = SimDriver(rig, x0_m=ctrl.reference_at(0.0), seed=1, faults=list(faults))
    out = run_live(rig, sc, ctrl, drv, d / name, seconds, StopRequest())
    return out, drv


def bare_pacer(seconds: float, dt=1e-3) -> np.ndarray:
    """Timing rows (t, period, ..., late, missed) of the pacer alone, set up as run_live sets up."""
    restore = realtime_priority()
    gc.disable()
    try:
        pacer, rows, t_prev = SleepSpinPacer(), [], None
        pacer.start(dt)
        while True:
            cycle = pacer.wait()
            now = time.perf_counter()
            if cycle.t_s >= seconds:
                break
            rows.append((cycle.t_s, now - t_prev if t_prev is not None else dt, 0.0, 0.0, float(cycle.late),
                         float(cycle.missed)))
            t_prev = now
    finally:
        gc.enable()
        restore()
    return np.array(rows)


def summarise(stats: LoopStats) -> dict:
    """In microseconds, from the same streaming statistics a live run keeps (histogram percentiles,
    within 1.2 %)."""
    late = stats.late + stats.missed  # as the interlocks count: late flags + missed periods
    return {"p50": stats.period_error_s(50) * 1e6, "p99": stats.period_error_s(99) * 1e6,
            "p999": stats.period_error_s(99.9) * 1e6, "max": stats.err_max_s * 1e6, "late": late, "n": stats.n,
            "compute_p99": stats.compute_s(99) * 1e6}


def pooled(parts: list[LoopStats], dt=1e-3) -> LoopStats:
    total = LoopStats(dt)
    for p in parts:
        total = total.merge(p)
    return total


def line(label: str, s: dict, compute=True) -> str:
    text = (f"  {label:<30s} p50 {s['p50']:6.1f} us  p99 {s['p99']:6.1f} us  p99.9 {s['p999']:7.1f} us  "
            f"max {s['max']:8.1f} us  late {s['late']} of {s['n']} ({s['late'] / s['n'] * 100:.3f} %)")
    return text + (f"  compute p99 {s['compute_p99']:.0f} us" if compute else "")


def alternate(seconds: float, rounds: int, d: Path, tag: str) -> tuple[dict, dict]:
    """`rounds` pairs of (bare pacer, full loop), seconds/rounds each; the rows of each pooled."""
    floor, loop, stops = [], [], []
    for i in range(rounds):
        bare = LoopStats(1e-3)
        bare.add(bare_pacer(seconds / rounds))
        floor.append(bare)
        out, _ = one_run(seconds / rounds, d, name=f"{tag}{i}.mcap")
        loop.append(out.loop)
        if out.exit_status != "success":  # e.g. the recipe's 25-consecutive-late-cycles interlock
            stops.append(f"round {i + 1} stopped at {out.samples} cycles: {out.reason}")
    loop_stats = summarise(pooled(loop))
    loop_stats["stops"] = stops
    return summarise(pooled(floor)), loop_stats


def _spinner() -> subprocess.Popen:
    """A busy process on every core but the loop's (the loop takes the last one)."""
    cpus = sorted(os.sched_getaffinity(0))
    others = set(cpus[:-1]) or set(cpus)
    return subprocess.Popen([sys.executable, "-c", "while True: pass"],
                            preexec_fn=lambda: os.sched_setaffinity(0, others))


def run(seconds: float, rounds: int, trips: int):
    """(idle floor, idle loop, busy floor, busy loop, trip latencies [s], fault-to-safe delays [s])."""
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        one_run(0.5, d, name="warm.mcap")  # load the compiled kernels
        idle_floor, idle = alternate(seconds, rounds, d, "idle")
        busy_proc = _spinner()
        try:
            busy_floor, busy = alternate(seconds, rounds, d, "busy")
        finally:
            busy_proc.kill()
        latencies, delays = [], []
        for i in range(trips):
            out, drv = one_run(1.0, d, [SimFault("nan", 0.3, "position")], name=f"trip{i}.mcap")
            latencies.append(out.trip_latency_s)
            delays.append(drv.last_written[-1][0] - 0.3)
    return idle_floor, idle, busy_floor, busy, latencies, delays


def measure(tiny: bool = False) -> list:
    """The table rows of this benchmark (`python -m pneumactl.bench`); tiny: fractions of a second."""
    from .table import Row

    idle_floor, idle, busy_floor, busy, latencies, delays = run(*((0.4, 1, 1) if tiny else (20.0, 4, 7)))
    rows = []
    for cond, floor, loop in (("idle", idle_floor, idle), ("busy", busy_floor, busy)):
        rows.append(Row("loop", f"1 kHz mrac loop on the sim driver, other core {cond}: period error p99", loop["p99"],
                        "us", "", "bare pacer p99, us", floor["p99"]))
        rows.append(Row("loop", f"late cycles, other core {cond}", loop["late"] / loop["n"] * 100, "%"))
    rows.append(Row("loop", "interlock trip: fault onset to safe command, max", max(delays) * 1e3, "ms", "<= 2"))
    rows.append(Row("loop", "interlock trip: detection to safe write, median", statistics.median(latencies) * 1e6, "us"))
    return rows


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--trips", type=int, default=7)
    ap.add_argument("--rounds", type=int, default=4, help="alternations of bare pacer and loop per condition")
    a = ap.parse_args(argv)
    idle_floor, idle, busy_floor, busy, latencies, delays = run(a.seconds, a.rounds, a.trips)
    print(f"1 kHz on the sim driver, {a.seconds:g} s per row in {a.rounds} alternating rounds "
          f"(period error = |period - 1 ms|; late = > 20 % of a period after the deadline, or missed):")
    for cond, floor, loop in (("idle", idle_floor, idle), ("busy", busy_floor, busy)):
        print(line(f"other core {cond}, bare pacer", floor, compute=False))
        print(line(f"other core {cond}, mrac loop", loop))
        for stop in loop.get("stops", []):
            print(f"  {'':30s} {stop}")
        print(f"  {'':30s} loop / bare pacer: p99 x{loop['p99'] / max(floor['p99'], 1e-9):.2f}, "
              f"late x{(loop['late'] / loop['n']) / max(floor['late'] / floor['n'], 1e-9):.2f}")
    print(f"interlock trip (position sensor dropout), {a.trips} runs: detection -> safe command written "
          f"median {statistics.median(latencies) * 1e6:.0f} us, max {max(latencies) * 1e6:.0f} us; "
          f"fault onset -> safe command median {statistics.median(delays) * 1e3:.2f} ms, "
          f"max {max(delays) * 1e3:.2f} ms (target: within 2 cycles = 2 ms)")


if __name__ == "__main__":
    main()

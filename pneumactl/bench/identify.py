"""Identification and replay speed, against the issue's targets, measured in one run.

    python -m pneumactl.bench.identify [--repeats 3]

Prints medians:
* `identify` of friction + valve + volume (6 parameters) from one 20 s log of festo-slt16 whose
  plant differs from the recipe (target: within 60 s on 2 cores), and what it recovered;
* `replay --mode open` of a 10-minute log (target: within 10 s), as a multiple of real time.
The logs are simulated first (not timed).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

TRUTH = {"viscous_n_s_m": 17.0, "coulomb_pos_n": 4.8, "coulomb_neg_n": 2.1, "valve_flow_scale": 0.85,
         "dead_volume_a_cm3": 3.6, "dead_volume_b_cm3": 1.2}


def _truth_rig():
    from ..rig.recipe import load_rig

    return load_rig("festo-slt16", ['simulated_plant.friction_model="stribeck-asymmetric"',
                                    "simulated_plant.stribeck_n=1.0", "simulated_plant.stribeck_velocity_mm_s=5",
                                    *(f"simulated_plant.{k}={v}" for k, v in TRUTH.items())])


def _log(folder: Path, scenario: str, seconds: float) -> Path:
    from ..sim.run import run_simulation
    from ..sim.scenario import load_scenario

    path = folder / f"{scenario}-{seconds:g}s.mcap"
    run_simulation(load_scenario(scenario, [f"scenario.duration_s={seconds}"]), _truth_rig(), path, keep=False)
    return path


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    from ..identify.fit import identify
    from ..identify.replay import load_recording, simulate
    from ..rig.recipe import load_rig

    rig = load_rig("festo-slt16")
    with tempfile.TemporaryDirectory() as d:
        short, long = _log(Path(d), "step-60mm", 20.0), _log(Path(d), "sine-0.5hz", 600.0)
        rec_short, rec_long = load_recording(short, rig), load_recording(long, rig)
        simulate(rec_short, rig, 0.5)  # compile and warm
        fit_s, replay_s, result = [], [], None
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            result = identify("festo-slt16", [rec_short], ["friction", "valve", "volume"])
            fit_s.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            simulate(rec_long, rig, None)
            replay_s.append(time.perf_counter() - t0)
    fit_med, replay_med = statistics.median(fit_s), statistics.median(replay_s)
    print("task                                   median     target    ratio to target")
    print(f"identify friction+valve+volume, 20 s   {fit_med:7.1f} s   60 s      {fit_med / 60:.2f}"
          f"   ({result.evaluations} simulations)")
    print(f"replay --mode open, 10-minute log      {replay_med:7.1f} s   10 s      {replay_med / 10:.2f}"
          f"   ({600 / replay_med:.0f}x real time)")
    print("recovered (truth -> identified, 95 % interval):")
    inside = 0
    for n, v, h in zip(result.names, result.value, result.half_width_95):
        hit = abs(v - TRUTH[n]) <= h
        inside += hit
        print(f"  {n:28s} {TRUTH[n]:8.4g} -> {v:8.4g}  ({(v / TRUTH[n] - 1) * 100:+.1f} %)  +-{h:.3g}"
              f"  {'truth inside' if hit else 'truth OUTSIDE'}")
    print(f"truth inside its 95 % interval: {inside}/{len(result.names)}")


if __name__ == "__main__":
    main()

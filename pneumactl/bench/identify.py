"""Identification and replay speed, against the issue's targets, measured in one run.

    python -m pneumactl.bench.identify [--repeats 3]
    python -m pneumactl.bench.identify --coverage 3   # interval coverage over rigs and noise seeds
    python -m pneumactl.bench.identify --coverage 3 --first-seed 7 --bootstrap 6 --bootstrap-mode both
    python -m pneumactl.bench.identify --long-logs 3  # the same on 20 s step / excitation logs
    python -m pneumactl.bench.identify --tune         # tune on an identified overlay vs on the recipe
    python -m pneumactl.bench.identify --bias         # the coverage cases without sensor noise

Prints medians:
* `identify` of friction + valve + volume (7 parameters: the null offset with the flow) from one 20 s log of festo-slt16 whose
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
         "valve_null_offset_mv": 30.0, "dead_volume_a_cm3": 3.6, "dead_volume_b_cm3": 1.2}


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


STRIBECK = ['simulated_plant.friction_model="stribeck-asymmetric"', "simulated_plant.stribeck_n=1.0",
            "simulated_plant.stribeck_velocity_mm_s=5"]
COVERAGE_CASES = {  # rig: (logs as (scenario, seconds), groups, the plant's truth, overrides held at the truth)
    "festo-slt16": ((("step-60mm", 5.0), ("sine-1hz", 5.0)), ("friction", "valve", "volume"), TRUTH, STRIBECK),
    "festo-slt20-3way": ((("impedance-sine-1.5hz", 4.0), ("pressure-10hz", 4.0)), ("friction", "valve", "volume", "spool"),
                         {"viscous_n_s_m": 26.0, "coulomb_pos_n": 3.5, "coulomb_neg_n": 6.5, "valve_flow_scale": 1.15,
                          "valve_null_offset_mv": -25.0, "dead_volume_a_cm3": 5.0, "dead_volume_b_cm3": 1.5, "spool_time_constant_ms": 4.5}, []),
    "bimba-hopper-proportional": ((("hop-case-2", 4.0),), ("friction", "volume", "leak", "valve"),
                                  {"viscous_n_s_m": 3.6, "coulomb_pos_n": 0.9, "dead_volume_a_cm3": 11.0,
                                   "dead_volume_b_cm3": 5.0, "leak_a_l_s_bar": 0.003, "leak_b_l_s_bar": 0.0015,
                                   "leak_across_piston_l_s_bar": 0.0008, "valve_flow_scale": 0.9,
                                   "valve_null_offset_mv": 20.0},
                                  ["simulated_plant.coulomb_neg_n=0.9"]),
}


def _case_fit(rig_name: str, folder: Path, seed: int, scenario_overrides=(), bootstrap: int = 0,
              bootstrap_mode: str = "both"):
    """One coverage case (COVERAGE_CASES): its logs simulated on the true plant with this noise
    seed, fitted from the recipe (the fit's friction model holding the truth's, so the model class
    contains the truth). Returns the fit and every fitted value as the true rig holds it."""
    from ..identify.fit import identify, start_values
    from ..identify.replay import load_recording
    from ..rig.recipe import load_rig
    from ..sim.run import run_simulation
    from ..sim.scenario import load_scenario

    logs, groups, truth, held = COVERAGE_CASES[rig_name]
    true_rig = load_rig(rig_name, [*held, *(f"simulated_plant.{k}={v}" for k, v in truth.items())])
    rig = load_rig(rig_name)
    recipe = start_values(rig)
    base = [*held, *(f"simulated_plant.{k}={recipe[k]!r}" for k in ("viscous_n_s_m", "coulomb_pos_n", "coulomb_neg_n"))]
    recs = []
    for scenario, seconds in logs:
        path = folder / f"{rig_name}-{scenario}-{seed}.mcap"
        run_simulation(load_scenario(scenario, [f"scenario.duration_s={seconds}", f"scenario.seed={seed}",
                                                *scenario_overrides]), true_rig, path, keep=False)
        recs.append(load_recording(path, rig))
    return (identify(rig_name, recs, list(groups), base_overrides=base, bootstrap=bootstrap, bootstrap_seed=seed,
                     bootstrap_mode=bootstrap_mode),
            start_values(true_rig))


def bias_without_noise() -> None:
    """The coverage cases' logs with the sensors' noise off (their ADC steps kept): what the fit
    gets wrong with no noise to blame, beside the interval it reports."""
    with tempfile.TemporaryDirectory() as d:
        for rig_name in COVERAGE_CASES:
            result, truth = _case_fit(rig_name, Path(d), 1, ["plant.sensor_noise=false"])
            print(f"{rig_name}, sensor noise off: cost {result.cost_after / result.noise_floor_cost:.3g} x the noise floor")
            for n, v, h in zip(result.names, result.value, result.half_width_95):
                print(f"  {n:28s} error {100 * (v / truth[n] - 1):+7.3f} %  reported 95 % half-width "
                      f"{100 * h / abs(truth[n]):6.3f} %")


def coverage(seeds: int, bootstrap: int = 0, rigs=None, bootstrap_mode: str = "both", first_seed: int = 1) -> None:
    """How often the truth lies inside the reported 95 % interval, over the cases and noise seeds
    ``first_seed`` on, and the seed-to-seed spread of each estimate beside the interval's half-width
    (``bootstrap``: the intervals of `identify --bootstrap`, and beside them the Jacobian's alone;
    with ``bootstrap_mode="both"`` also each kind of replicate's alone, all from the same fits)."""
    import numpy as np

    rules = ["jacobian"] + ([*(("replay", "closed") if bootstrap_mode == "both" else ()), bootstrap_mode]
                            if bootstrap else [])
    inside = dict.fromkeys(rules, 0)
    total = 0
    with tempfile.TemporaryDirectory() as d:
        for rig_name in rigs or COVERAGE_CASES:
            errors: dict[str, list[float]] = {}
            halves: dict[str, list[float]] = {}
            for seed in range(first_seed, first_seed + seeds):
                t0 = time.perf_counter()
                result, truth = _case_fit(rig_name, Path(d), seed, bootstrap=bootstrap, bootstrap_mode=bootstrap_mode)
                sd = {"jacobian": result.sd_jacobian, **result.sd_bootstrap_by_mode}
                z = []
                for i, (n, v, h) in enumerate(zip(result.names, result.value, result.half_width_95)):
                    errors.setdefault(n, []).append(v / truth[n] - 1.0)
                    halves.setdefault(n, []).append(h / abs(truth[n]))
                    for rule in rules:  # each kind alone as identify would report it: the larger of its and the Jacobian's
                        if rule == bootstrap_mode and bootstrap:
                            half = h  # what identify reported
                        else:
                            alone = sd.get(rule, sd["jacobian"])[i]
                            half = 1.96 * (max(sd["jacobian"][i], alone) if np.isfinite(alone) else sd["jacobian"][i])
                        inside[rule] += abs(v - truth[n]) <= half
                    z.append((v - truth[n]) / (h / 1.96))
                    total += 1
                print(f"  {rig_name} seed {seed}: {time.perf_counter() - t0:.0f} s; error / reported sigma "
                      + " ".join(f"{x:+.2f}" for x in z), flush=True)
                if bootstrap:
                    for rule in sd:
                        if rule != "jacobian":
                            print(f"    {rule} refits' sd / Jacobian sd "
                                  + " ".join(f"{x:.2f}" for x in sd[rule] / result.sd_jacobian), flush=True)
            print(f"{rig_name} (seeds {first_seed}-{first_seed + seeds - 1}): error of the estimate, its spread over "
                  "seeds, and the reported 95 % half-width")
            for n, e in errors.items():
                spread = statistics.stdev(e) if len(e) > 1 else float("nan")
                print(f"  {n:28s} mean {statistics.mean(e) * 100:+6.2f} %  sd {spread * 100:5.2f} %  "
                      f"half-width {statistics.median(halves[n]) * 100:5.2f} %  inside {sum(abs(a) <= b for a, b in zip(e, halves[n]))}/{len(e)}")
    for rule in rules:
        label = "the Jacobian's intervals alone" if rule == "jacobian" else f"--bootstrap {bootstrap} --bootstrap-mode {rule}"
        print(f"truth inside its 95 % interval, {label}: {inside[rule]}/{total} ({100.0 * inside[rule] / total:.0f} %)")
    print("(the issue asks for 90 %)")


def coverage_long(seeds: int) -> None:
    """The benchmark's 20 s festo-slt16 fit on `step-60mm` and on `identify-excitation` logs, one
    per noise seed: how often each truth lies inside its interval, and the fit's cost against the
    noise floor."""
    from ..identify.fit import identify
    from ..identify.replay import load_recording
    from ..rig.recipe import load_rig
    from ..sim.run import run_simulation
    from ..sim.scenario import load_scenario

    rig = load_rig("festo-slt16")
    with tempfile.TemporaryDirectory() as d:
        for scenario in ("step-60mm", "identify-excitation"):
            inside = total = 0
            for seed in range(1, seeds + 1):
                path = Path(d) / f"{scenario}-{seed}.mcap"
                run_simulation(load_scenario(scenario, ["scenario.duration_s=20", f"scenario.seed={seed}"]), _truth_rig(),
                               path, keep=False)
                t0 = time.perf_counter()
                result = identify("festo-slt16", [load_recording(path, rig)], ["friction", "valve", "volume"])
                hits = [abs(v - TRUTH[n]) <= h for n, v, h in zip(result.names, result.value, result.half_width_95)]
                inside, total = inside + sum(hits), total + len(hits)
                print(f"{scenario} seed {seed}: {sum(hits)}/{len(hits)} inside, cost {result.cost_after / result.noise_floor_cost:.3f}"
                      f" x the noise floor, {result.segments_left_out}/{result.segments} segments left out (creep), "
                      f"{time.perf_counter() - t0:.0f} s")
            print(f"{scenario}, 20 s: truth inside its 95 % interval {inside}/{total}")


# tune's step specification (ch. II sec. 5: a 10-90 % rise of 200 ms +-25 %, no more than 5 % overshoot)
TUNE_ARGS = ["--scenario", "step-60mm", "--set", "scenario.duration_s=3.5", "--set", "controller.kp=50",
             "--set", "controller.kv=5", "--param", "controller.kp=50:2000:log", "--param", "controller.kv=5:200:log",
             "--param", "controller.eta=1:50:log", "--param", "controller.gamma_coulomb_pos=50:2000:log",
             "--objective", "max_steady_state_error_m", "--generations", "6", "--population", "4"]
TUNE_REQUIRE = {"min_rise_time_s": (">=", 0.15), "max_rise_time_s": ("<=", 0.25), "max_overshoot_pct": ("<=", 5.0)}
# the lab's rig: festo-slt16's plant with a slower valve, larger dead volumes and more friction than the recipe says
TUNE_TRUTH = {"friction_model": '"asymmetric"', "valve_flow_scale": 0.6, "dead_volume_a_cm3": 6.0, "dead_volume_b_cm3": 6.0, "viscous_n_s_m": 24.0,
              "coulomb_pos_n": 5.5, "coulomb_neg_n": 4.5}


def tune_on_overlay() -> None:
    """identify -> tune on the overlay -> run on the rig, against tune on the recipe -> run on
    the rig: does the step specification hold on the rig with each set of gains? Every step is
    a `pneumactl` command, as a user would type it."""
    import json
    import subprocess
    import sys

    def cli(*args) -> dict:
        out = subprocess.run([sys.executable, "-m", "pneumactl", *map(str, args), "--json"], capture_output=True, text=True)
        if out.returncode != 0:
            raise SystemExit(f"pneumactl {' '.join(map(str, args))}: exit {out.returncode}: {out.stderr.strip()}")
        return json.loads(out.stdout)

    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        truth = d / "truth.toml"  # the rig itself: the sim driver's plant
        truth.write_text("[simulated_plant]\n" + "".join(f"{k} = {v}\n" for k, v in TUNE_TRUTH.items()))
        logs = []
        for scenario in ("step-60mm", "sine-1hz"):
            logs.append(d / f"{scenario}.mcap")
            cli("run", "mrac", "--scenario", scenario, "--duration", "5", "--overlay", truth, "-o", logs[-1])
        cli("identify", *logs, "--fit", "friction,valve,volume", "--write", d / "identified.toml")
        requires = [a for m, (op, v) in TUNE_REQUIRE.items() for a in ("--require", f"{m}{op}{v:g}")]
        print("gains tuned on    metric               tune predicted  on the rig   requirement  verdict on the rig")
        for label, overlay in (("the recipe", []), ("the overlay", ["--overlay", d / "identified.toml"])):
            tuned = d / f"tuned-{label.split()[-1]}.toml"
            predicted = cli("tune", "mrac", "--rig", "festo-slt16", *TUNE_ARGS, *requires, *overlay, "--write", tuned)
            predicted = predicted["best"]["metrics"]
            run = cli("sim", "mrac", "--scenario", tuned, "--overlay", truth, "-o", d / f"{tuned.stem}.mcap")
            steps = run["report"]["steps"]
            got = {"min_rise_time_s": min(s["rise_time_s"] for s in steps),
                   "max_rise_time_s": max(s["rise_time_s"] for s in steps),
                   "max_overshoot_pct": max(s["overshoot_pct"] for s in steps)}
            for m, (op, v) in TUNE_REQUIRE.items():
                ok = got[m] >= v if op == ">=" else got[m] <= v
                print(f"{label:17s} {m:20s} {predicted[m]:10.4g}    {got[m]:10.4g}   {op} {v:<8g}  {'meets' if ok else 'MISSES'}")


def measure(tiny: bool = False) -> list:
    """The table rows of this benchmark (`python -m pneumactl.bench`); tiny: a 2 s log, friction only."""
    from ..identify.fit import identify
    from ..identify.replay import load_recording, simulate
    from ..rig.recipe import load_rig
    from .table import Row

    rig = load_rig("festo-slt16")
    fit_log_s, replay_log_s, groups, repeats = (2.0, 5.0, ["friction"], 1) if tiny else \
        (20.0, 600.0, ["friction", "valve", "volume"], 3)
    with tempfile.TemporaryDirectory() as d:
        short, long = _log(Path(d), "step-60mm", fit_log_s), _log(Path(d), "sine-0.5hz", replay_log_s)
        rec_short, rec_long = load_recording(short, rig), load_recording(long, rig)
        simulate(rec_short, rig, 0.5)  # compile and warm
        fit_s, replay_s = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            result = identify("festo-slt16", [rec_short], groups)
            fit_s.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            simulate(rec_long, rig, None)
            replay_s.append(time.perf_counter() - t0)
    inside = sum(abs(v - TRUTH[n]) <= h for n, v, h in zip(result.names, result.value, result.half_width_95))
    fit, replay = statistics.median(fit_s), statistics.median(replay_s)
    return [Row("identify", f"identify {'+'.join(groups)} of a {fit_log_s:g} s log", fit, "s",
                "<= 60" if not tiny else "", f"{result.evaluations} simulations"),
            Row("identify", f"replay --mode open of a {replay_log_s:g} s log", replay_log_s / replay, "x real time",
                ">= 60" if not tiny else ""),
            Row("identify", "truth inside its 95 % interval", 100.0 * inside / len(result.names), "%")]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--coverage", type=int, metavar="SEEDS", default=0,
                        help="Instead: the interval coverage over the test rigs and this many noise seeds.")
    parser.add_argument("--bootstrap", type=int, metavar="N", default=0,
                        help="With --coverage: the intervals of identify --bootstrap N.")
    parser.add_argument("--bootstrap-mode", default="both", choices=("replay", "closed", "both"),
                        help="With --bootstrap: the refits' replicates (both: each kind's coverage reported too).")
    parser.add_argument("--first-seed", type=int, default=1, help="With --coverage: the first noise seed.")
    parser.add_argument("--rigs", default="", help="With --coverage: only these rigs (comma-separated).")
    parser.add_argument("--long-logs", type=int, metavar="SEEDS", default=0,
                        help="Instead: coverage of the 20 s festo-slt16 fit, step and excitation logs, this many seeds.")
    parser.add_argument("--bias", action="store_true",
                        help="Instead: the coverage cases fitted on logs without sensor noise (the method's own error).")
    parser.add_argument("--tune", action="store_true",
                        help="Instead: gains tuned on an identified overlay vs on the recipe, run on the rig.")
    args = parser.parse_args(argv)
    if args.bias:
        bias_without_noise()
        return
    if args.tune:
        tune_on_overlay()
        return
    if args.coverage:
        coverage(args.coverage, args.bootstrap, [r for r in args.rigs.split(",") if r] or None, args.bootstrap_mode,
                 args.first_seed)
        return
    if args.long_logs:
        coverage_long(args.long_logs)
        return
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

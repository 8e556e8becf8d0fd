"""Benchmark of `pneumactl sweep` (issue 14): the 1000-sample robustness sweep of 5 s MRAC runs
over Coulomb friction and payload, on the local process pool and on a Dask cluster started by
hand (`dask scheduler` and two `dask worker` processes, as a user would), side by side in one
run, with a per-sample comparison of their results.

    python -m pneumactl.bench.study [--samples 1000] [--repeats 3] [--no-dask]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

VARY = ["friction.coulomb_pos_n=uniform:2:8", "load.payload_mass_kg=uniform:0:1"]
REQUIRE = ["max_steady_state_error_m<=0.0001"]


def _sweep(samples: int, executor):
    from ..study.evaluate import Job, evaluate
    from ..study.spec import Requirement, Vary
    from ..study.sweep import run_sweep

    job = Job("mrac", "step-60mm", None, ("scenario.duration_s=5",))
    evaluate(job, {})  # the kernels compiled or loaded once, as the CLI does
    t0 = time.perf_counter()
    result = run_sweep(job, [Vary.parse(v) for v in VARY], samples, 1, [Requirement.parse(r) for r in REQUIRE],
                       executor)
    return time.perf_counter() - t0, result


def _records(result):
    cols = [c for c in result.table.columns if c != "failure"]
    return result.table[cols].to_dict("records")


def _start_dask(folder: Path):
    """`dask scheduler` and two single-threaded `dask worker` processes, on the loopback."""
    info = folder / "scheduler.json"
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    procs = [subprocess.Popen([*dask, "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(info)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    for _ in range(60):
        if info.exists() and info.stat().st_size:
            break
        time.sleep(0.25)
    address = json.loads(info.read_text())["address"]
    for _ in range(2):
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers", "1",
                                       "--nthreads", "1", "--no-dashboard"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    from distributed import Client

    client = Client(address)
    client.wait_for_workers(2, timeout=60)
    return address, client, procs


def _evaluation_and_simulation_s(samples: int) -> tuple[float, float]:
    """Median seconds of one sweep evaluation (recipes loaded with the sample's values, plant built,
    simulated, metrics) and of its simulation alone, in this process, alternating."""
    from ..rig.recipe import load_rig
    from ..sim.engine import build, simulate
    from ..sim.scenario import load_scenario
    from ..study.evaluate import Job, evaluate

    job = Job("mrac", "step-60mm", None, ("scenario.duration_s=5",))
    values = {"friction.coulomb_pos_n": 5.0, "load.payload_mass_kg": 0.5}
    evaluate(job, values)
    sc = load_scenario("step-60mm", ["scenario.duration_s=5"])
    rig = load_rig("festo-slt16", ["friction.coulomb_pos_n=5.0", "load.payload_mass_kg=0.5"])
    evals, sims = [], []
    for _ in range(samples):
        t0 = time.perf_counter()
        evaluate(job, values)
        evals.append(time.perf_counter() - t0)
        setup = build(sc, rig)
        t0 = time.perf_counter()
        simulate(setup)
        sims.append(time.perf_counter() - t0)
    return statistics.median(evals), statistics.median(sims)


def measure(tiny: bool = False) -> list:
    """The table rows of this benchmark (`python -m pneumactl.bench`); tiny: 8 samples, no Dask."""
    from ..study.execute import LocalExecutor
    from .table import Row

    samples, repeats = (8, 1) if tiny else (1000, 3)
    walls = []
    for _ in range(repeats):
        pool = LocalExecutor()
        try:
            wall, _ = _sweep(samples, pool)
        finally:
            pool.close()
        walls.append(wall)
    wall = statistics.median(walls)
    t_eval, t_sim = _evaluation_and_simulation_s(3 if tiny else 30)
    return [Row("study", f"sweep of {samples} x 5 s MRAC runs, local pool of {pool.workers}", wall, "s",
                "<= 30" if samples == 1000 else ""),
            Row("study", "overhead per evaluation: all but the simulation (recipes, plant, metrics), in-process",
                (t_eval / t_sim - 1.0) * 100, "% of the simulation", "<= 20", "the simulation alone, ms", t_sim * 1e3),
            Row("study", "the pool's use of its cores: in-process evaluations over its core-seconds",
                samples * t_eval / (wall * pool.workers) * 100, "%")]


def main() -> None:
    a = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    a.add_argument("--samples", type=int, default=1000)
    a.add_argument("--repeats", type=int, default=3)
    a.add_argument("--no-dask", action="store_true")
    args = a.parse_args()
    from ..study.execute import DaskExecutor, LocalExecutor

    local_times, local = [], None
    for _ in range(args.repeats):
        pool = LocalExecutor()
        try:
            wall, local = _sweep(args.samples, pool)
        finally:
            pool.close()
        local_times.append(wall)
    s = local.summary
    p95 = s["metrics"]["max_steady_state_error_m"]["p95"]
    t_local = statistics.median(local_times)
    print(f"sweep of {args.samples} x 5 s MRAC runs on step-60mm, local pool ({pool.workers} processes): "
          f"median {t_local:.1f} s of {args.repeats} (target <= 60 s); p95 steady-state error {p95 * 1e3:.4f} mm, "
          f"failure rate {s['failure_rate'] * 100:.1f} % against {REQUIRE[0]}")
    if args.no_dask:
        return
    with tempfile.TemporaryDirectory() as d:
        address, client, procs = _start_dask(Path(d))
        try:
            dask_times, remote = [], None
            for _ in range(args.repeats):
                ex = DaskExecutor(address, client=client)
                wall, remote = _sweep(args.samples, ex)
                dask_times.append(wall)
        finally:
            client.close()
            for p in procs[::-1]:
                p.terminate()
            for p in procs:
                p.wait(timeout=30)
    t_dask = statistics.median(dask_times)
    same = _records(remote) == _records(local)
    print(f"the same sweep on a Dask scheduler and 2 workers started by hand: median {t_dask:.1f} s "
          f"({t_dask / t_local:.2f}x the local pool); per-sample results identical to the local pool: {same}")


if __name__ == "__main__":
    main()

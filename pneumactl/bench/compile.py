"""The first run after an install: what compiling the kernels costs (issue 24).

    python -m pneumactl.bench.compile [--kernels 25]

A fresh install has an empty kernel cache. So, in new processes:
* `pneumactl sim mrac --scenario step-60mm` cut to 10 ms on a fresh NUMBA_CACHE_DIR: the time a
  user of `pip install .` waits for the first control steps. Beside it the same command again on
  the cache that run filled (the anchor: what is not compiling);
* the same on a fresh user cache (XDG_CACHE_HOME) of a copy of the package with its kernels built
  in (`python -m pneumactl._shipped_kernels`, what a packager runs before `pip wheel`): the first
  run after installing such a wheel;
* the same first run in-process, kernel by kernel, from numba's compile events. Each kernel's
  own time is its compile less its callees' (nested compiles), so the column adds up.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

from .table import Row

FIRST_RUN = ["sim", "mrac", "--scenario", "step-60mm", "--set", "scenario.duration_s=0.01"]


def _cli_seconds(cache_dir: str | None, log: str, home_cache: str | None = None, site: str | None = None) -> float:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update({"NUMBA_CACHE_DIR": cache_dir} if cache_dir else {"XDG_CACHE_HOME": home_cache})
    if site:
        env["PYTHONPATH"] = site
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "pneumactl", *FIRST_RUN, "-o", log, "--force"], env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tempfile.gettempdir())
    return time.perf_counter() - t0


def first_run(cache_dir: str | None = None) -> tuple[float, float]:
    """(seconds of the first run on an empty cache, seconds of the next on the cache it filled)."""
    with tempfile.TemporaryDirectory() as d:
        cache = cache_dir or os.path.join(d, "kernels")
        log = os.path.join(d, "first.mcap")
        return _cli_seconds(cache, log), _cli_seconds(cache, log)


def first_run_with_built_kernels() -> tuple[float, float]:
    """(seconds of the first run on a fresh user cache of a package copy with its kernels built in;
    the next on that cache)."""
    from pathlib import Path

    from .._shipped_kernels import built_copy

    with tempfile.TemporaryDirectory() as d:
        site = built_copy(Path(d) / "site")
        home, log = os.path.join(d, "home-cache"), os.path.join(d, "first.mcap")
        return _cli_seconds(None, log, home, str(site)), _cli_seconds(None, log, home, str(site))


def _profile_child() -> None:
    """Run in a process whose NUMBA_CACHE_DIR is empty: print the compile events as JSON."""
    from .. import _jit  # noqa: F401, I001  (before numba: the compile target the package chooses)
    from numba.core import event

    records = []

    class Timer(event.Listener):
        def __init__(self):
            self.stack = []

        def on_start(self, ev):
            py = ev.data["dispatcher"].py_func
            self.stack.append([f"{py.__module__}.{py.__name__}", time.perf_counter(), 0.0])

        def on_end(self, ev):
            name, t0, nested = self.stack.pop()
            took = time.perf_counter() - t0
            if self.stack:
                self.stack[-1][2] += took
            records.append((name, took - nested))

    event.register("numba:compile", Timer())
    t0 = time.perf_counter()
    from ..sim.engine import build, simulate
    from ..sim.scenario import load_scenario

    simulate(build(load_scenario("step-60mm", ["scenario.duration_s=0.01"])))
    own: dict[str, float] = {}
    for name, s in records:
        if name.startswith("pneumactl._composed."):
            name = "(the composed block loop) " + name.rsplit(".", 1)[-1]
        own[name] = own.get(name, 0.0) + s
    print(json.dumps({"total_s": time.perf_counter() - t0, "kernels": own}))


def kernel_costs(cache_dir: str | None = None) -> dict:
    with tempfile.TemporaryDirectory() as d:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir or d}
        out = subprocess.run([sys.executable, "-m", "pneumactl.bench.compile", "--child"], env=env, check=True,
                             capture_output=True, text=True, cwd=tempfile.gettempdir())
    return json.loads(out.stdout.strip().splitlines()[-1])


def measure(tiny: bool = False) -> list[Row]:
    """The benchmark table's rows. tiny: on the kernel cache already filled (the code path, not a
    first run: compiling alone takes the seconds measured)."""
    warm = os.environ.get("NUMBA_CACHE_DIR") if tiny else None
    if tiny and warm is None:
        from .. import _jit  # noqa: F401  (chooses the cache folder)

        warm = os.environ["NUMBA_CACHE_DIR"]
    cold, again = first_run(warm)
    rows = [Row("compile", "first `pneumactl sim mrac` after an install (empty kernel cache), 10 ms run",
                cold, "s", "<= 5", "the same run on the filled cache, s", round(again, 2))]
    if not tiny:  # (building the kernels in takes 15 s; tests/test_shipped_kernels.py runs that path)
        built, built_again = first_run_with_built_kernels()
        rows.append(Row("compile", "the same after installing a wheel with its kernels built in "
                        "(python -m pneumactl._shipped_kernels)", built, "s", "", "the same run again, s",
                        round(built_again, 2)))
    return rows + [Row("compile", "its kernels' compilation, in-process", kernel_costs(warm)["total_s"], "s")]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--kernels", type=int, default=25, help="how many of the costliest kernels to list")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        _profile_child()
        return
    cold, again = first_run()
    print(f"first `pneumactl {' '.join(FIRST_RUN)}` on an empty kernel cache: {cold:.2f} s; "
          f"again on the cache it filled: {again:.2f} s")
    built, built_again = first_run_with_built_kernels()
    print(f"the same after installing a wheel with its kernels built in (python -m pneumactl._shipped_kernels): "
          f"{built:.2f} s; again: {built_again:.2f} s")
    costs = kernel_costs()
    total = sum(costs["kernels"].values())
    print(f"in-process, the same first run: {costs['total_s']:.2f} s, of which compiling {total:.2f} s "
          f"({len(costs['kernels'])} kernels); each kernel's own compile time, its callees' excluded:")
    for name, s in sorted(costs["kernels"].items(), key=lambda kv: -kv[1])[:a.kernels]:
        print(f"  {s:6.2f} s  {name}")


if __name__ == "__main__":
    main()

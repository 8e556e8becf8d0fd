"""The one place that imports numba: compiled kernels are cached in a folder keyed to a
hash of the package's kernel sources.

numba invalidates a cached function when its own file changes, not when a function it
calls (in another file) does, nor a module constant it froze in. So the folder is keyed to
every file that holds a kernel and every package module those import at their top level
(where a kernel's globals come from): any change there recompiles everything once, so a
stale kernel can never run, and a change elsewhere (the CLI, a report) recompiles nothing.
Set NUMBA_CACHE_DIR to choose the folder yourself. A folder this module chooses starts with the
kernels a packager built into the wheel (`_shipped_kernels`), where there are any and they are this
host's.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

# a module-level relative import (an indented one runs inside a Python function: no kernel sees it)
_TOP_LEVEL_IMPORT = re.compile(rb"^from (\.+)([\w.]*) import ([^\n(]*(?:\([^)]*\))?)", re.M)


_COMPILED = re.compile(rb"njit|^@kernel\(", re.M)


def _imported(root: Path, path: Path, source: bytes) -> list[Path]:
    out = []
    for dots, module, names in _TOP_LEVEL_IMPORT.findall(source):
        base = path.parent
        for _ in range(len(dots) - 1):
            base = base.parent
        target = base.joinpath(*module.decode().split(".")) if module else base
        candidates = [target.with_suffix(".py"), target / "__init__.py"]
        # `from ..physics import kernels`: each name may be a module of that package
        candidates += [target / f"{n}.py" for n in re.split(r"[,\s()]+", names.decode()) if n and n != "as"]
        out += [c for c in candidates if c.is_file() and root in c.parents]
    return out


def kernel_sources(root: Path) -> list[Path]:
    """The files a compiled kernel can depend on: each file with a kernel, and the package
    modules they import at module level, transitively."""
    # (`@kernel(...)` is njit too: a law's file that has only it must count, or the engine's composed
    # loop, which inlines the law, would keep running the law as it was compiled before an edit)
    pending = [p for p in root.rglob("*.py") if _COMPILED.search(p.read_bytes())]
    seen: set[Path] = set()
    while pending:
        path = pending.pop()
        if path in seen:
            continue
        seen.add(path)
        pending += _imported(root, path, path.read_bytes())
    return sorted(seen)


def cache_key(root: Path) -> str:
    digest = hashlib.sha1()
    for path in kernel_sources(root):
        digest.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()[:16]


def _cache_dir() -> str | None:
    """Choose the kernel cache folder unless the user did; returns its key when this chose it."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    home = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    key = cache_key(Path(__file__).resolve().parent)
    os.environ["NUMBA_CACHE_DIR"] = str(home / "pneumactl" / "numba" / key)
    return key


# x86-64-v3 (Haswell's AVX2, FMA, BMI): every x86 machine of the last decade; Linux's /proc/cpuinfo names
_X86_64_V3 = {"avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "abm", "movbe", "xsave"}


def _portable_target() -> None:
    """Compile for x86-64-v3, not for this machine's own CPU, where the machine has it. With
    fastmath, LLVM's code for the host's CPU (its tuning, AVX-512) rounds differently from
    another's at 1e-16, and a run whose dynamics amplify that (impact-40n's undamped contact
    ringing) then ends with another number: its valve swing was 0.857016 on a znver3 host and
    0.85672 on the machine that made docs/fidelity.md. Pinned, both give 0.85672. On that znver3
    host the pinned code was faster too: the arm 391-393 x real time against 210-221 x, the
    cylinder 355-365 x against 242-243 x (bench.sim --plants-only, alternated). Set
    NUMBA_CPU_NAME yourself to compile for your own CPU."""
    if os.environ.get("NUMBA_CPU_NAME") or os.environ.get("NUMBA_CPU_FEATURES"):
        return
    try:
        flags = next((line.split(":", 1)[1].split() for line in Path("/proc/cpuinfo").read_text().splitlines()
                      if line.startswith("flags")), [])
    except OSError:
        return  # not Linux: the host's own CPU
    if _X86_64_V3 <= set(flags):
        os.environ["NUMBA_CPU_NAME"] = "x86-64-v3"
        os.environ["NUMBA_CPU_FEATURES"] = ""  # only what the name implies: no AVX-512 from the host


_chosen_key = _cache_dir()
_portable_target()
if _chosen_key is not None:  # the kernels built into the wheel, if any, into the folder chosen for them
    from ._shipped_kernels import seed

    seed(Path(os.environ["NUMBA_CACHE_DIR"]), _chosen_key)

from numba import njit, types  # noqa: E402  (after the cache folder is chosen)
from numba.core import event  # noqa: E402


class _SayCompilingOnce(event.Listener):
    """numba fires `numba:compile` only when a kernel is really compiled (not on a cache hit):
    say so once per process on stderr, so the first command after an install or upgrade, or the
    first on a plant and law not run before, does not look hung. Kernels compile per (plant, law)
    pair as they are first used, so a later command on another pair says it again, truthfully."""

    said = False

    def on_start(self, ev) -> None:
        if not _SayCompilingOnce.said:
            _SayCompilingOnce.said = True
            import sys

            # measured (2-core machine, empty cache, `python -m pneumactl.bench.compile`): 9-10 s for the
            # first plant and law, 4-5 s for each new pair
            sys.stderr.write("pneumactl: compiling the simulation kernels this plant and controller have not "
                             "used yet (about 10 s for the first, 5 s for each new pair; cached for later runs)\n")
            sys.stderr.flush()

    def on_end(self, ev) -> None:
        pass


event.register("numba:compile", _SayCompilingOnce())


def kernel(signature, **options):
    """njit for a kernel of one of the contracts' signatures (`control.base.CONTROL_SIG`,
    `plant.base.ADVANCE_SIG`, `TRUTH_SIG`), compiled when first called rather than when its
    module is imported. Given the signature, numba compiles at import; the registry imports
    every law's module to find its SPEC, so the first `sim mrac` after an install compiled all
    twelve laws: 18.4 s on an empty cache, 9.3 s when each compiles on first call (`bench.compile`). The callers pass exactly the
    contract's types, so each kernel still compiles once, to that signature (`contract`;
    tests/test_kernel_contracts.py holds every law and plant to it). The engine's block loop
    inlines them (inline="always": its arrays then cross no call boundary each step; the hopper
    436 -> 457 x real time, the cylinder 385 -> 391); a Python caller (a live run) gets the
    kernel compiled on its own."""

    def wrap(fn):
        dispatcher = njit(cache=True, inline="always", **options)(fn)
        dispatcher.contract = signature
        return dispatcher

    return wrap


__all__ = ["kernel", "njit", "types"]

"""The one place that imports numba: compiled kernels are cached in a folder keyed to a
hash of this package's sources.

numba invalidates a cached function when its own file changes, not when a function it
calls (in another file) does; keying the folder to all sources makes any change to any
kernel recompile everything once, so a stale kernel can never run.  Set
NUMBA_CACHE_DIR to choose the folder yourself.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def _cache_dir() -> None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    digest = hashlib.sha1()
    for path in sorted(Path(__file__).resolve().parent.rglob("*.py")):
        digest.update(path.read_bytes())
    home = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    os.environ["NUMBA_CACHE_DIR"] = str(home / "pneumactl" / "numba" / digest.hexdigest()[:16])


_cache_dir()

from numba import njit, types  # noqa: E402  (after the cache folder is chosen)
from numba.core import event  # noqa: E402


class _SayCompilingOnce(event.Listener):
    """numba fires `numba:compile` only when a kernel is really compiled (not on a cache hit):
    say so once on stderr, so the first command after an install or upgrade does not look hung."""

    said = False

    def on_start(self, ev) -> None:
        if not _SayCompilingOnce.said:
            _SayCompilingOnce.said = True
            import sys

            sys.stderr.write("pneumactl: compiling the simulation kernels for this version "
                             "(once, about 10 s; later runs load them from the cache)\n")
            sys.stderr.flush()

    def on_end(self, ev) -> None:
        pass


event.register("numba:compile", _SayCompilingOnce())

__all__ = ["njit", "types"]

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

from numba import njit  # noqa: E402  (after the cache folder is chosen)

__all__ = ["njit"]

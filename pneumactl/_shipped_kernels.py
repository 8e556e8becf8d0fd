"""Kernels compiled into the wheel: the first run after installing it does not wait for numba.

Compiling the kernels of the first commands (`sim mrac`, the README's `run mrac`) takes about 10 s
(docs/benchmarks.md: numba's per-function pipeline over some 40 small kernels, not LLVM's
optimisation). A lab that installs pneumactl on several machines of one kind can build them once,
into the package, before it builds its wheel:

    python -m pneumactl._shipped_kernels && pip wheel .

That writes `pneumactl/_kernels.tar.gz`, numba's own cache files for those commands (a build
artifact: ignored by git, taken into the wheel by `pyproject.toml`), and the first import of an
install that has it unpacks it into the user's kernel cache (`seed`). numba checks a cached kernel
against its source file's content (sha256) and its bytecode, never a path or a time, but it files
the cache under a hash of the source folder's absolute path; so the archive holds each folder
under its path inside the package, and `seed` files it where numba will look on this install. It
applies only where everything that shapes the machine code is the build's: the package's kernel
sources (`_jit.cache_key`), numba's version, Python's, and the CPU target (`_jit._portable_target`).
Anywhere else it is ignored, and the kernels compile as they do without it.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
ARCHIVE = ROOT / "_kernels.tar.gz"
MANIFEST = "manifest.json"
COMPOSED = "@composed"  # the engine's generated block loops live in the cache folder itself (sim/compose.py)
SEEDED = ".shipped-kernels-seeded"
# what the first commands a user types compile (the README's main job, and `sim`'s first run)
COMMANDS = (
    ("sim", "mrac", "--scenario", "step-60mm", "--set", "scenario.duration_s=0.01", "-o", "first-sim.mcap"),
    ("run", "mrac", "--rig", "festo-slt16", "--duration", "0.05", "-o", "first-run.mcap"),
)


def target() -> dict:
    """What must match for a compiled kernel to be this host's (after `_jit` chose the CPU target)."""
    import platform

    import numba

    return {"numba": numba.__version__, "python": sys.implementation.cache_tag, "machine": platform.machine(),
            "cpu": os.environ.get("NUMBA_CPU_NAME", ""), "cpu_features": os.environ.get("NUMBA_CPU_FEATURES", "")}


def _subpath(folder: Path) -> str:
    """numba's name for the cache folder of the kernels whose sources are in ``folder``."""
    from numba.core.caching import _CacheLocator

    return _CacheLocator.get_suitable_cache_subpath(str(folder / "x.py"))


def _folders(cache_dir: Path) -> dict[str, Path]:
    """Each place in the archive -> the source folder it stands for on this install."""
    out = {COMPOSED: cache_dir / "composed"}
    for d in [ROOT, *sorted(p for p in ROOT.rglob("*") if p.is_dir() and p.name != "__pycache__")]:
        out[d.relative_to(ROOT).as_posix() or "."] = d
    return out


def seed(cache_dir: Path, key: str, archive: Path = ARCHIVE) -> int:
    """Unpack the archived kernels into ``cache_dir`` (numba's cache folder, keyed to ``key``) once;
    returns how many kernels' indexes were placed. An index already there is kept, with its data."""
    marker = cache_dir / SEEDED
    if marker.exists() or not archive.is_file():
        return 0
    import tarfile  # (here, not at the top: an install without the archive, or seeded, pays one stat)

    placed = 0
    try:
        with tarfile.open(archive, "r:gz") as tar:
            manifest = json.loads(tar.extractfile(MANIFEST).read())
            if manifest.get("key") == key and manifest.get("target") == target():
                placed = _unpack(tar, cache_dir)
        cache_dir.mkdir(parents=True, exist_ok=True)
        marker.write_text(json.dumps({"placed": placed}))
    except (OSError, KeyError, ValueError, tarfile.TarError, ImportError, AttributeError):
        return 0  # an unreadable archive or cache folder: the kernels compile as they would without it
    return placed


def _unpack(tar, cache_dir: Path) -> int:
    folders = _folders(cache_dir)
    groups: dict[tuple[str, str], list] = {}  # (place, index stem) -> the index and its data
    for member in tar.getmembers():
        if not member.isfile() or member.name == MANIFEST:
            continue
        place, name = member.name.rsplit("/", 1)
        stem = name[:-len(".nbi")] if name.endswith(".nbi") else name.rsplit(".", 2)[0]
        groups.setdefault((place, stem), []).append(member)
    placed = 0
    for (place, stem), members in groups.items():
        if place not in folders:
            continue
        where = cache_dir / _subpath(folders[place])
        if (where / f"{stem}.nbi").exists():
            continue  # this install compiled it already: its index and data stay as they are
        where.mkdir(parents=True, exist_ok=True)
        for m in sorted(members, key=lambda m: m.name.endswith(".nbi")):  # the index last: data it names exist
            name = m.name.rsplit("/", 1)[1]
            tmp = where / f".{name}.{os.getpid()}.tmp"
            tmp.write_bytes(tar.extractfile(m).read())
            os.replace(tmp, where / name)  # atomic: parallel processes may seed at once
        placed += 1
    return placed


def build() -> Path:
    """Compile COMMANDS on an empty cache and write the archive into this package's folder."""
    import io
    import subprocess
    import tarfile
    import tempfile

    from ._jit import cache_key

    key = cache_key(ROOT)
    with tempfile.TemporaryDirectory() as work:
        cache = Path(work) / "kernels"
        env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "PYTHONPATH": str(ROOT.parent)}
        for command in COMMANDS:
            subprocess.run([sys.executable, "-m", "pneumactl", *command], env=env, cwd=work, check=True,
                           stdout=subprocess.DEVNULL)
        names = {_subpath(folder): place for place, folder in _folders(cache).items()}
        buffer = io.BytesIO()
        with tarfile.open(fileobj=buffer, mode="w:gz", compresslevel=9) as tar:
            manifest = json.dumps({"key": key, "target": target(), "commands": [" ".join(c) for c in COMMANDS]},
                                  indent=1).encode()
            _add(tar, MANIFEST, manifest)
            for sub in sorted(p for p in cache.iterdir() if p.is_dir() and p.name in names):
                for f in sorted(sub.iterdir()):
                    if f.suffix in (".nbi", ".nbc"):
                        _add(tar, f"{names[sub.name]}/{f.name}", f.read_bytes())
        ARCHIVE.write_bytes(buffer.getvalue())
    return ARCHIVE


def built_copy(site: Path) -> Path:
    """A copy of this package under ``site`` (a folder for PYTHONPATH) with its kernels built in, as
    a wheel built after `build` installs it; for the tests and `bench.compile`."""
    import shutil
    import subprocess

    shutil.copytree(ROOT, site / "pneumactl", ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc",
                                                                             ARCHIVE.name))
    if not (site / "pneumactl" / "recipes").is_dir():  # a checkout: the wheel takes them in (pyproject.toml)
        shutil.copytree(ROOT.parent / "recipes", site / "pneumactl" / "recipes")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    subprocess.run([sys.executable, "-m", "pneumactl._shipped_kernels"], env={**env, "PYTHONPATH": str(site)},
                   cwd=site, check=True, capture_output=True, timeout=600)
    return site


def _add(tar, name: str, data: bytes) -> None:
    import io
    import tarfile

    info = tarfile.TarInfo(name)
    info.size, info.mtime, info.mode = len(data), 0, 0o644
    tar.addfile(info, io.BytesIO(data))


if __name__ == "__main__":
    from . import _jit  # noqa: F401  (the CPU target, before numba: target() reads it)

    path = build()
    print(f"{path}: {path.stat().st_size / 1e6:.1f} MB")

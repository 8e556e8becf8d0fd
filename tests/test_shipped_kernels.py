"""Issue 24: the first run after an install does not wait for numba. The package ships the first
commands' kernels compiled (`pneumactl/_kernels.tar.gz`); a fresh user cache starts with them
where they are this host's, and never where the sources or the target differ."""

import json
import os
import subprocess
import sys
import tarfile
from pathlib import Path

import pytest

import pneumactl
from pneumactl import _shipped_kernels as shipped
from pneumactl._jit import cache_key

ROOT = Path(pneumactl.__file__).resolve().parent
REPO = ROOT.parent
REBUILD = "rebuild them: python -m pneumactl._shipped_kernels"


def _manifest() -> dict:
    with tarfile.open(shipped.ARCHIVE, "r:gz") as tar:
        return json.loads(tar.extractfile(shipped.MANIFEST).read())


def test_the_shipped_kernels_are_the_current_sources():
    """A kernel edit moves the cache key; the archive then applies nowhere until rebuilt."""
    assert _manifest()["key"] == cache_key(ROOT), f"the shipped kernels are of other kernel sources: {REBUILD}"


def _host_matches() -> bool:
    return _manifest()["target"] == shipped.target()


def _fresh_env(home: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    return {**env, "XDG_CACHE_HOME": str(home), "PYTHONPATH": str(REPO)}


# (the live `run` keeps the recipe's late-cycle limit: it runs with no other test beside it, as the live tests do)
@pytest.mark.parametrize("command", [shipped.COMMANDS[0], pytest.param(shipped.COMMANDS[1], marks=pytest.mark.realtime)],
                         ids=["sim", "run"])
def test_the_first_command_after_an_install_compiles_nothing(tmp_path, command):
    """numba fires its compile event, and pneumactl says "compiling", only for a kernel it really
    compiles (`_jit._SayCompilingOnce`; test_user_output.py holds it to saying so on a compile): on a
    fresh user cache none is. (Checked to fail: an archive without the block loop compiles it here.)"""
    if not _host_matches():
        pytest.skip(f"the shipped kernels are for {_manifest()['target']}, this host is {shipped.target()}")
    run = subprocess.run([sys.executable, "-m", "pneumactl", *command], capture_output=True, text=True,
                         env=_fresh_env(tmp_path / "home-cache"), cwd=tmp_path, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "compiling the simulation kernels" not in run.stderr, f"a shipped kernel was compiled again: {REBUILD}"


def test_other_sources_get_nothing_from_the_archive(tmp_path):
    cache = tmp_path / "cache"
    assert shipped.seed(cache, "0123456789abcdef") == 0
    assert [p.name for p in cache.iterdir()] == [shipped.SEEDED]  # only the note that it was looked at
    assert shipped.seed(cache, _manifest()["key"]) == 0  # looked at once per folder


def test_a_kernel_this_install_compiled_is_kept(tmp_path):
    if not _host_matches():
        pytest.skip("the shipped kernels are for another host")
    key = _manifest()["key"]
    with tarfile.open(shipped.ARCHIVE, "r:gz") as tar:
        place, name = next(m.name for m in tar.getmembers() if m.name.endswith(".nbi")).rsplit("/", 1)
    cache = tmp_path / "cache"
    where = cache / shipped._subpath(shipped._folders(cache)[place])
    where.mkdir(parents=True)
    (where / name).write_bytes(b"this install's own index")
    placed = shipped.seed(cache, key)
    assert placed > 0
    assert (where / name).read_bytes() == b"this install's own index"
    assert len(list(cache.rglob("*.nbi"))) == placed + 1

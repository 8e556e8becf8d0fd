"""Issue 24: kernels compiled into the wheel (`python -m pneumactl._shipped_kernels`, a packager's
step): the first run after installing it compiles nothing, where numba, Python, the CPU target and
the kernel sources are the build's, and the archive is never used where they are not."""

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

# building the archive compiles for about 15 s on both cores, and one case is a live run that keeps the
# rig's late-cycle limit: the module runs with no other test beside it (tests/conftest.py)
pytestmark = pytest.mark.realtime


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    """A copy of the package with its kernels built in, as a packager makes it before `pip wheel`."""
    return shipped.built_copy(tmp_path_factory.mktemp("built"))


def _manifest(site: Path) -> dict:
    with tarfile.open(site / "pneumactl" / shipped.ARCHIVE.name, "r:gz") as tar:
        return json.loads(tar.extractfile(shipped.MANIFEST).read())


def test_the_archive_is_keyed_to_these_sources_and_files_each_kernel_by_its_folder(built):
    assert _manifest(built)["key"] == cache_key(ROOT)  # (the copy's sources are these)
    with tarfile.open(built / "pneumactl" / shipped.ARCHIVE.name, "r:gz") as tar:
        places = {m.name.rsplit("/", 1)[0] for m in tar.getmembers() if m.name.endswith(".nbi")}
    # the engine's generated loop, the plant's and the law's kernels, each under its place in the package
    assert {shipped.COMPOSED, "plant", "control", "physics"} <= places


def _fresh(home: Path, site: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    return {**env, "XDG_CACHE_HOME": str(home), "PYTHONPATH": str(site)}


@pytest.mark.parametrize("command", shipped.COMMANDS, ids=["sim", "run"])
def test_the_first_command_after_installing_it_compiles_nothing(built, tmp_path, command):
    """numba fires its compile event, and pneumactl says "compiling", only for a kernel it really
    compiles (`_jit._SayCompilingOnce`): on a fresh user cache of the built package none is, and the
    same command on an empty cache of the user's choosing does compile (so the check can fail)."""
    run = subprocess.run([sys.executable, "-m", "pneumactl", *command], capture_output=True, text=True,
                         env=_fresh(tmp_path / "home-cache", built), cwd=tmp_path, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "compiling the simulation kernels" not in run.stderr
    if command[0] == "sim":  # (the live run's kernels are a subset's: one compile check is enough)
        bare = subprocess.run([sys.executable, "-m", "pneumactl", *command[:-1], "bare.mcap"], capture_output=True,
                              text=True, env={**_fresh(tmp_path / "home", built), "NUMBA_CACHE_DIR": str(tmp_path / "empty")},
                              cwd=tmp_path, timeout=300)  # (a folder the user chose: never seeded)
        assert bare.returncode == 0 and "compiling the simulation kernels" in bare.stderr


def test_other_sources_get_nothing_from_the_archive(built, tmp_path):
    archive = built / "pneumactl" / shipped.ARCHIVE.name
    cache = tmp_path / "cache"
    assert shipped.seed(cache, "0123456789abcdef", archive) == 0
    assert [p.name for p in cache.iterdir()] == [shipped.SEEDED]  # only the note that it was looked at
    assert shipped.seed(cache, _manifest(built)["key"], archive) == 0  # looked at once per folder


def test_a_kernel_this_install_compiled_is_kept(built, tmp_path):
    archive = built / "pneumactl" / shipped.ARCHIVE.name
    with tarfile.open(archive, "r:gz") as tar:
        place, name = next(m.name for m in tar.getmembers() if m.name.endswith(".nbi")).rsplit("/", 1)
    cache = tmp_path / "cache"
    where = cache / shipped._subpath(shipped._folders(cache)[place])
    where.mkdir(parents=True)
    (where / name).write_bytes(b"this install's own index")
    placed = shipped.seed(cache, _manifest(built)["key"], archive)
    assert placed > 0
    assert (where / name).read_bytes() == b"this install's own index"
    assert len(list(cache.rglob("*.nbi"))) == placed + 1


def test_without_the_archive_nothing_is_seeded(tmp_path):
    assert shipped.seed(tmp_path / "cache", cache_key(ROOT), tmp_path / "none.tar.gz") == 0
    assert not (tmp_path / "cache").exists()

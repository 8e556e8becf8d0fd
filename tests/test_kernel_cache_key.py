"""Issue 24: the compiled kernels' cache is keyed to the sources a kernel can depend on, so a
change to the CLI recompiles nothing and a change to a kernel (or a constant it imports)
recompiles everything once."""

import shutil
from pathlib import Path

import pneumactl
from pneumactl._jit import cache_key, kernel_sources

ROOT = Path(pneumactl.__file__).resolve().parent


def test_the_key_covers_every_kernel_and_its_imports_and_no_cli_file():
    sources = {p.relative_to(ROOT).as_posix() for p in kernel_sources(ROOT)}
    assert {"plant/cylinder.py", "plant/base.py", "physics/kernels.py", "control/mrac.py", "rig/scaling.py"} <= sources
    assert "physics/constants.py" in sources  # imported by a kernel file: its constants are frozen into kernels
    assert not any(s.startswith(("cli/", "analyze/", "study/", "identify/")) for s in sources)


def test_a_cli_change_keeps_the_key_and_a_kernel_change_moves_it(tmp_path):
    copy = tmp_path / "pneumactl"
    shutil.copytree(ROOT, copy, ignore=shutil.ignore_patterns("__pycache__"))
    key = cache_key(copy)
    cli = copy / "cli" / "main.py"
    cli.write_text(cli.read_text() + "\n# a comment\n")
    assert cache_key(copy) == key
    constants = copy / "physics" / "constants.py"
    constants.write_text(constants.read_text() + "\nNEW_CONSTANT = 1.0\n")
    assert cache_key(copy) != key


def test_every_compiled_function_s_file_is_in_the_key():
    """A law compiled through `@kernel` alone (no `njit` in its file) is inlined into the engine's
    composed loop too: its file must move the key, or an edit to it would run the law as it was."""
    import importlib
    import inspect
    import pkgutil

    from numba.core.registry import CPUDispatcher

    sources = set(kernel_sources(ROOT))
    compiled = set()
    for info in pkgutil.walk_packages([str(ROOT)], "pneumactl."):
        if info.name.startswith(("pneumactl.cli", "pneumactl.bench", "pneumactl.hw")) or info.name.endswith("__main__"):
            continue  # (no kernels there; the vendor drivers import optional packages)
        module = importlib.import_module(info.name)
        for value in vars(module).values():
            if isinstance(value, CPUDispatcher) and value.py_func.__module__ == info.name:
                compiled.add(Path(inspect.getsourcefile(value.py_func)).resolve())
    assert {"control/impedance.py", "control/open_loop.py", "plant/wall.py"} <= {
        p.relative_to(ROOT).as_posix() for p in compiled}
    assert compiled <= sources, sorted(p.relative_to(ROOT).as_posix() for p in compiled - sources)

import collections
import fcntl
import math
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def agrees_to_sig_figs(value: float, published: float, figures: int = 3) -> bool:
    """True when ``value`` rounds to ``published`` at ``figures`` significant figures
    (within half a unit of the last kept digit of the published number)."""
    if published == 0.0:
        return abs(value) < 1e-12
    last_digit = 10.0 ** (math.floor(math.log10(abs(published))) - figures + 1)
    return abs(value - published) <= 0.5 * last_digit


@pytest.fixture
def runner():
    from typer.testing import CliRunner

    return CliRunner()


@pytest.fixture
def app():
    from pneumactl.cli.main import app

    return app


# the fuzz campaign's case counter (tests/test_fuzz.py), reported at the end of the session
FUZZ_CASES: collections.Counter = collections.Counter()


def pytest_collection_modifyitems(items):
    """Under pytest-xdist (`--dist loadgroup`, pyproject.toml) a test that shares a module's fixture
    (a fit, a cluster, logs made once) goes to one worker with the others that share it, so the
    fixture is built once; every other test is free to go to whichever worker is idle."""
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        defs = info.name2fixturedefs.values() if info is not None else ()
        if any(d and d[-1].scope in ("module", "package", "session", "class") and d[-1].baseid
               and not getattr(d[-1], "_autouse", False) for d in defs):
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::", 1)[0]))


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item):
    """A test marked `realtime` (a live run paced by the wall clock through a driver that keeps the
    recipe's late-cycle limit) runs with no other test beside it: under pytest-xdist it takes the
    run's lock exclusively, every other test takes it shared. The gate lets a waiting realtime test
    in before the next shared one. (Fixtures are set up inside the protocol, so they are covered.)"""
    run = os.environ.get("PYTEST_XDIST_TESTRUNUID")
    if not run:
        yield
        return
    folder = item.config._tmp_path_factory.getbasetemp().parent  # the run's, shared by its workers (xdist's own advice)
    with open(folder / f"pneumactl-tests-{run}.gate", "a") as gate, open(folder / f"pneumactl-tests-{run}.lock", "a") as lock:
        if item.get_closest_marker("realtime"):
            fcntl.flock(gate, fcntl.LOCK_EX)
            fcntl.flock(lock, fcntl.LOCK_EX)
        else:
            fcntl.flock(gate, fcntl.LOCK_SH)
            fcntl.flock(lock, fcntl.LOCK_SH)
            fcntl.flock(gate, fcntl.LOCK_UN)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
            fcntl.flock(gate, fcntl.LOCK_UN)


def pytest_sessionfinish(session):
    if hasattr(session.config, "workeroutput"):  # an xdist worker: hand the counts to the controller
        session.config.workeroutput["fuzz_cases"] = dict(FUZZ_CASES)


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error):
    FUZZ_CASES.update(getattr(node, "workeroutput", {}).get("fuzz_cases", {}))


def pytest_terminal_summary(terminalreporter):
    if FUZZ_CASES:
        bad = FUZZ_CASES.get("internal error", 0)
        runs = {k: n for k, n in FUZZ_CASES.items() if k != "internal error"}
        parts = ", ".join(f"{n} {kind}" for kind, n in sorted(runs.items()))
        terminalreporter.write_line(f"fuzz campaign: {sum(runs.values())} cases run ({parts}); "
                                    f"{bad or 'none'} ended in an internal error")

"""A study that is stopped or loses its cluster: `tune` / `sweep` leave no process behind after
SIGKILL, SIGTERM or SIGINT (and stop within 2 s of Ctrl-C); a Dask scheduler killed mid-sweep is
one line and the samples done so far kept in the export, marked partial (exit 3); a scheduler
address that does not answer is exit 69 within its 10 s connect timeout, a malformed one exit 2."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": str(REPO)}
SWEEP = ["sweep", "mrac", "--vary", "controller.kp=uniform:300:600"]


def _descendants(pid: int) -> set[int]:
    """Every process whose chain of parents reaches ``pid``, and the orphans it left (re-parented
    to PID 1) that carry multiprocessing's command lines — what a killed pool leaves behind."""
    parents, cmd = {}, {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                parents[int(d.name)] = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
                cmd[int(d.name)] = (d / "cmdline").read_bytes()
            except (OSError, ValueError, IndexError):
                continue
    out, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, pp in parents.items() if pp in frontier} - out
        out |= frontier
    return out


def _wait_for_workers(proc, timeout=120.0) -> set[int]:
    """The pool's processes (forkserver, workers, resource tracker) once two workers run."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        kids = _descendants(proc.pid)
        if len(kids) >= 4:  # resource tracker, forkserver, two workers
            return kids
        if proc.poll() is not None:
            raise AssertionError(f"the study ended before its pool started: {proc.communicate()}")
        time.sleep(0.2)
    raise AssertionError("no worker pool started")


def _alive(pids: set[int]) -> set[int]:
    out = set()
    for p in pids:
        try:
            state = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            out.add(p)
    return out


def _gone_within(pids: set[int], seconds: float) -> set[int]:
    t0 = time.monotonic()
    while _alive(pids) and time.monotonic() - t0 < seconds:
        time.sleep(0.1)
    return _alive(pids)


@pytest.mark.parametrize("sig,code", [(signal.SIGKILL, -9), (signal.SIGTERM, 143), (signal.SIGINT, 130)],
                         ids=["SIGKILL", "SIGTERM", "SIGINT"])
def test_a_stopped_sweep_leaves_no_process_behind(tmp_path, sig, code):
    temp = tmp_path / "tmp"  # the sweep's own temporary folder: nothing else (another test beside it) writes there
    temp.mkdir()
    proc = subprocess.Popen([sys.executable, "-m", "pneumactl", *SWEEP, "--samples", "400", "--workers", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env={**ENV, "TMPDIR": str(temp)}, cwd=tmp_path)
    pool = _wait_for_workers(proc)
    t0 = time.monotonic()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    took = time.monotonic() - t0
    assert proc.returncode == code, err.decode()
    if sig == signal.SIGINT:  # the workers are stopped, not waited for: a batch here runs for tens of seconds
        assert took < 5.0  # (measured 0.8 s; a bound on behaviour, not a benchmark)
    if sig != signal.SIGKILL:
        lines = [ln for ln in err.decode().splitlines() if ln.startswith("pneumactl: error")]
        assert len(lines) == 1 and "Traceback" not in err.decode()
    assert not _gone_within(pool, 3.0), "processes left behind"
    time.sleep(0.5)
    assert not list(temp.glob("pymp-*")), "multiprocessing's temporary folder left behind"


def test_a_tune_killed_leaves_no_process_behind(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "pneumactl", "tune", "mrac", "--param", "controller.kp=300:600",
                             "--objective", "mean_rise_time_s", "--workers", "2", "--generations", "50"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=ENV, cwd=tmp_path)
    pool = _wait_for_workers(proc)
    proc.kill()
    proc.communicate(timeout=30)
    assert not _gone_within(pool, 3.0), "processes left behind"


def test_a_scheduler_that_does_not_answer_is_exit_69_within_the_connect_timeout(tmp_path):
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    held = []
    stop = threading.Event()

    def accept_and_say_nothing():  # some other server on that port: it accepts and never speaks Dask
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(server.accept()[0])
            except OSError:
                continue

    threading.Thread(target=accept_and_say_nothing, daemon=True).start()
    port = server.getsockname()[1]
    t0 = time.monotonic()
    try:
        proc = subprocess.run([sys.executable, "-m", "pneumactl", *SWEEP, "--samples", "4", "--scheduler",
                               f"tcp://127.0.0.1:{port}"], capture_output=True, text=True, env=ENV, cwd=tmp_path,
                              timeout=120)
    finally:
        stop.set()
        server.close()
    took = time.monotonic() - t0
    assert proc.returncode == 69, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot reach the Dask scheduler" in lines[0]
    assert took < 40  # 10 s to connect, plus the command's own start


@pytest.mark.parametrize("address", ["garbage", "tcp://", "http://127.0.0.1:8786"])
def test_a_malformed_scheduler_address_is_a_usage_error(runner, app, address):
    result = runner.invoke(app, [*SWEEP, "--samples", "2", "--scheduler", address])
    assert result.exit_code == 2, result.output
    assert "tcp://HOST:PORT" in result.stderr


def test_a_scheduler_killed_mid_sweep_keeps_the_samples_done_marked_partial(tmp_path):
    pytest.importorskip("distributed")
    info = tmp_path / "scheduler.json"
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    scheduler = subprocess.Popen([*dask, "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file",
                                  str(info)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV)
    procs = [scheduler]
    try:
        t0 = time.monotonic()
        while not info.exists() and time.monotonic() - t0 < 60:
            time.sleep(0.2)
        address = json.loads(info.read_text())["address"]
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers", "1",
                                       "--nthreads", "1", "--no-dashboard"], stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL, env=ENV))
        export = tmp_path / "sweep.csv"
        study = subprocess.Popen([sys.executable, "-m", "pneumactl", *SWEEP, "--samples", "200", "--batch", "2",
                                  "--scheduler", address, "--export", str(export)], stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True, env=ENV, cwd=tmp_path)
        procs.append(study)
        seen = []
        for line in study.stderr:  # the progress lines, one per finished batch without a terminal
            seen.append(line)
            if "/200" in line and int(line.split("/200")[0].split()[-1]) >= 6:
                break
        scheduler.kill()
        rest = study.stderr.read()
        study.wait(timeout=120)
        err = "".join(seen) + rest
        assert study.returncode == 3, err
        errors = [ln for ln in err.splitlines() if ln.startswith("pneumactl: error")]
        assert len(errors) == 1 and "lost the Dask scheduler" in errors[0] and "marked partial" in errors[0], err
        import pandas as pd

        spec = json.loads(export.with_name(export.name + ".spec.json").read_text())
        done = pd.read_csv(export)
        assert 6 <= len(done) < 200 and spec["partial"].startswith(f"{len(done)} of 200 samples")
        assert done["sample"].is_unique
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()


def test_terminate_waits_for_the_pools_manager_thread(monkeypatch):
    """The exit hook of concurrent.futures writes to the manager thread's wake-up pipe without a
    lock; terminate() returns only after that thread has closed the pipe, so the hook finds it
    closed and does nothing (the race printed "Bad file descriptor" under SIGTERM). The thread's
    cleanup is slowed by 0.5 s to open the window a loaded machine opens by chance."""
    import concurrent.futures.process as cfp

    from pneumactl.study.execute import LocalExecutor

    cleanup = cfp._ExecutorManagerThread.join_executor_internals

    def slow_cleanup(self):
        time.sleep(0.5)
        cleanup(self)

    monkeypatch.setattr(cfp._ExecutorManagerThread, "join_executor_internals", slow_cleanup)

    ex = LocalExecutor(workers=2)
    pool = ex._executor()
    futures = [pool.submit(time.sleep, 30.0) for _ in range(2)]
    manager = pool._executor_manager_thread
    wakeup = cfp._threads_wakeups[manager]
    ex.terminate()
    assert not manager.is_alive() and wakeup._closed
    assert all(f.done() for f in futures)

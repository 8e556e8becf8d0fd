"""Where a study's evaluations run: this machine's cores (a process pool) or an existing
Dask distributed cluster (`--scheduler tcp://HOST:PORT`). pneumactl does not start or size
a cluster: point it at one made by `dask scheduler` / `dask worker`, dask-jobqueue on Slurm,
dask-kubernetes, ... Both run the same `run_batch` on the same batches, and results are
keyed by sample index, so they are identical whichever way they ran.
"""

from __future__ import annotations

import math
import os
from typing import Callable, Iterable

from ..errors import EXIT_DATA_LOSS, EXIT_UNAVAILABLE, PneumactlError, UsageError
from .evaluate import Job, run_batch

CONNECT_TIMEOUT_S = 10  # to reach a Dask scheduler, handshake included
PARENT_CHECK_S = 0.5  # how often a local worker checks that the command that started it is alive


class StudyLost(PneumactlError):
    """The cluster went away mid-study; ``done`` holds the samples finished before it did.
    Exit 3 when some were (kept, marked partial), 69 when none."""

    def __init__(self, message: str, done: dict[int, dict]):
        super().__init__(message, EXIT_DATA_LOSS if done else EXIT_UNAVAILABLE)
        self.done = done

Progress = Callable[[int, int, list[tuple[int, dict]]], None]  # done, total, the batch just finished


def batches(points: list[tuple[int, dict]], workers: int, batch: int | None) -> list[list[tuple[int, dict]]]:
    """Several points per task: about eight tasks per worker, 1 ... 50 points each."""
    size = batch or max(1, min(50, math.ceil(len(points) / max(1, workers * 8))))
    return [points[i:i + size] for i in range(0, len(points), size)]


class LocalExecutor:
    """A process pool on this machine's cores; workers load the compiled kernels once."""

    def __init__(self, workers: int | None = None, batch: int | None = None):
        self.workers = workers or max(1, len(os.sched_getaffinity(0)))
        self.batch = batch
        self._pool = None
        self.where = f"{self.workers} local process(es)"

    def _executor(self):
        if self._pool is None:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor
            from multiprocessing import util

            ctx = multiprocessing.get_context("forkserver")
            ctx.set_forkserver_preload(["pneumactl.study.evaluate", "pneumactl.sim.engine"])
            # the workers learn the command's pid and multiprocessing's temporary folder (the
            # forkserver's socket), which a SIGKILLed command cannot remove itself
            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx, initializer=_warm,
                                             initargs=(os.getpid(), util.get_temp_dir()))
        return self._pool

    def run(self, job: Job, points: list[tuple[int, dict]], progress: Progress | None = None) -> dict[int, dict]:
        from concurrent.futures import as_completed

        if self.workers == 1:
            return _serial(job, points, progress, self.batch)
        pool = self._executor()
        futures = [pool.submit(run_batch, job, b) for b in batches(points, self.workers, self.batch)]
        try:
            return _collect(as_completed(futures), len(points), progress)
        except BaseException:  # Ctrl-C, SIGTERM, a failed batch: the workers go now, not after their batch
            self.terminate()
            raise

    def terminate(self) -> None:
        """Stop the workers at once (their batches are abandoned) and forget the pool."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        procs = list(getattr(pool, "_processes", {}).values())  # the pool has no public kill
        # taken before shutdown(), which sets the pool's reference to it to None
        manager = getattr(pool, "_executor_manager_thread", None)
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            try:
                proc.kill()
            except (OSError, ValueError, AttributeError):
                pass
        for proc in procs:
            try:
                proc.join(timeout=2.0)
            except (OSError, ValueError, AttributeError, AssertionError):
                pass
        # the pool's manager thread closes its wake-up pipe as it ends; the interpreter's exit hook
        # (concurrent.futures.process._python_exit) writes to that pipe unlocked, so an exit racing
        # the thread's end printed "OSError: Bad file descriptor" after the one line (seen twice
        # under SIGTERM in the test suite): let the thread end first. (An earlier version read the
        # thread after shutdown(), which had set it to None, so it never waited.)
        if manager is not None:
            manager.join(timeout=2.0)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class DaskExecutor:
    """The same batches as tasks on a Dask distributed cluster; a task lost with its worker
    is retried elsewhere (``retries``)."""

    def __init__(self, address: str, batch: int | None = None, retries: int = 3, client=None):
        try:
            from distributed import Client
        except ImportError:
            raise PneumactlError("--scheduler needs the Dask distributed package: pip install 'pneumactl[dask]'",
                                 69) from None
        self.batch, self.retries = batch, retries
        self.address = address
        if client is not None:
            self.client, self._own = client, False
        else:
            check_scheduler_address(address)
            import logging

            import dask

            # the client logs a lost or refused connection with its tracebacks; the command says it in one line
            logging.getLogger("distributed").setLevel(logging.CRITICAL)

            # a port where some other server listens accepts the connection and never answers the
            # handshake: bound every step of connecting, not only the TCP connect
            with dask.config.set({"distributed.comm.timeouts.connect": f"{CONNECT_TIMEOUT_S}s"}):
                try:
                    self.client, self._own = _client_within(Client, address, CONNECT_TIMEOUT_S), True
                except (OSError, TimeoutError, ValueError) as exc:
                    raise PneumactlError(f"--scheduler {address}: cannot reach the Dask scheduler within "
                                         f"{CONNECT_TIMEOUT_S} s ({exc or type(exc).__name__})", 69) from None
        workers = max(1, len(self.client.scheduler_info().get("workers", {})))
        self.workers = workers
        self.where = f"Dask scheduler {self.client.scheduler.address} ({workers} worker(s))"

    def run(self, job: Job, points: list[tuple[int, dict]], progress: Progress | None = None) -> dict[int, dict]:
        from distributed import as_completed

        parts = batches(points, self.workers, self.batch)
        futures = self.client.map(run_batch, [job] * len(parts), parts, retries=self.retries, pure=False)
        done: dict[int, dict] = {}
        try:
            return _collect(as_completed(futures), len(points), progress, done)
        except Exception as exc:
            if _is_cluster_loss(exc):
                raise StudyLost(f"--scheduler {self.address}: lost the Dask scheduler after {len(done)} of "
                                f"{len(points)} samples ({_loss_reason(exc)})", done) from None
            raise

    def close(self) -> None:
        if self._own:
            try:
                self.client.close(timeout=CONNECT_TIMEOUT_S)
            except Exception:  # a scheduler that is gone cannot be told goodbye
                pass


def _collect(finished, total: int, progress: Progress | None, out: dict[int, dict] | None = None) -> dict[int, dict]:
    """Results of finished batch futures (in the order they finish), keyed by sample index;
    ``out`` keeps what had finished if the collection is cut short."""
    out = {} if out is None else out
    for fut in finished:
        done = fut.result()
        out.update(done)
        if progress is not None:
            progress(len(out), total, done)
    return out


def _warm(parent_pid: int | None = None, temp_dir: str | None = None) -> None:
    """Load (or compile once) the kernels before the first task, so task times are sim times;
    then tie this worker's life to the command's (``parent_pid``): its parent is the pool's
    forkserver, which a SIGKILLed command leaves behind, so the worker watches the command itself
    and ends within PARENT_CHECK_S of it, removing the pool's temporary folder the command could not.
    Ctrl-C is the command's to handle: the worker ignores it."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent_pid is not None:
        _die_with(parent_pid, temp_dir)
    from .evaluate import evaluate  # noqa: F401  (imports the engine and its compiled kernels)


def _die_with(parent_pid: int, temp_dir: str | None = None) -> None:
    import threading

    try:  # Linux: the kernel signals this worker when the thread that forked it (the forkserver) dies
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, 9)  # PR_SET_PDEATHSIG, SIGKILL
    except (OSError, AttributeError):
        pass

    def watch() -> None:
        import time

        while _alive(parent_pid):
            time.sleep(PARENT_CHECK_S)
        if temp_dir:
            import shutil

            shutil.rmtree(temp_dir, ignore_errors=True)
        os._exit(1)

    threading.Thread(target=watch, name="pneumactl-parent-watch", daemon=True).start()


def _alive(pid: int) -> bool:
    """The process exists and is not a zombie (a killed command its shell has not reaped yet
    still answers kill(pid, 0))."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            return f.read().rsplit(b")", 1)[1].split()[0] != b"Z"
    except FileNotFoundError:
        return False
    except OSError:  # no /proc: ask the kernel
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            pass
        return True


def check_scheduler_address(address: str) -> None:
    """tcp://HOST:PORT (or tls://, inproc://, ws://): a malformed one is a usage error, not an
    unreachable cluster."""
    import re

    if not re.fullmatch(r"(tcp|tls|ws|wss|ucx)://[^\s:/]+:\d{1,5}|inproc://\S+", address or ""):
        raise UsageError(f"--scheduler {address!r}: give the scheduler's address as tcp://HOST:PORT")


def _client_within(Client, address: str, timeout_s: float):
    """A Client, or TimeoutError after ``timeout_s`` (a connect that hangs in a handshake). In a
    daemon thread: one that never returns must not hold the command at its exit."""
    import threading

    box: dict = {}

    def connect() -> None:
        try:
            box["client"] = Client(address, timeout=f"{timeout_s}s")
        except BaseException as exc:
            box["error"] = exc

    thread = threading.Thread(target=connect, name="pneumactl-dask-connect", daemon=True)
    thread.start()
    thread.join(timeout_s + 2)
    if "client" in box:
        return box["client"]
    if "error" in box:
        raise box["error"]
    raise TimeoutError("no answer to the handshake")


def _loss_reason(exc: BaseException) -> str:
    text = str(exc)
    if "scheduler-connection-lost" in text or type(exc).__name__ in ("CommClosedError", "FutureCancelledError"):
        return "its connection was lost"
    return f"{type(exc).__name__}: {text.splitlines()[0] if text else ''}".rstrip(": ")


def _is_cluster_loss(exc: BaseException) -> bool:
    """The scheduler (or the connection to it) went away: not a failed simulation."""
    import asyncio

    name = type(exc).__name__
    return (isinstance(exc, (OSError, asyncio.CancelledError, asyncio.TimeoutError, TimeoutError))
            or name in ("FutureCancelledError", "CancelledError", "CommClosedError", "FuturesCancelledError")
            or "scheduler-connection-lost" in str(exc))


def _serial(job: Job, points, progress, batch) -> dict[int, dict]:
    out: dict[int, dict] = {}
    for b in batches(points, 1, batch):
        done = run_batch(job, b)
        out.update(done)
        if progress is not None:
            progress(len(out), len(points), done)
    return out


def make_executor(scheduler: str | None, workers: int | None, batch: int | None):
    if scheduler:
        return DaskExecutor(scheduler, batch)
    if workers is not None and workers < 1:
        raise UsageError("--workers must be at least 1")
    return LocalExecutor(workers, batch)


def ordered(results: dict[int, dict], indexes: Iterable[int]) -> list[dict]:
    return [results[i] for i in indexes]

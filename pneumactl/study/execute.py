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

from ..errors import PneumactlError, UsageError
from .evaluate import Job, run_batch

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

            ctx = multiprocessing.get_context("forkserver")
            ctx.set_forkserver_preload(["pneumactl.study.evaluate", "pneumactl.sim.engine"])
            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx, initializer=_warm)
        return self._pool

    def run(self, job: Job, points: list[tuple[int, dict]], progress: Progress | None = None) -> dict[int, dict]:
        from concurrent.futures import as_completed

        if self.workers == 1:
            return _serial(job, points, progress, self.batch)
        pool = self._executor()
        futures = [pool.submit(run_batch, job, b) for b in batches(points, self.workers, self.batch)]
        return _collect(as_completed(futures), len(points), progress)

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
        if client is not None:
            self.client, self._own = client, False
        else:
            try:
                self.client, self._own = Client(address, timeout="10s"), True
            except (OSError, TimeoutError, ValueError) as exc:
                raise PneumactlError(f"--scheduler {address}: cannot reach the Dask scheduler ({exc})", 69) from None
        workers = max(1, len(self.client.scheduler_info().get("workers", {})))
        self.workers = workers
        self.where = f"Dask scheduler {self.client.scheduler.address} ({workers} worker(s))"

    def run(self, job: Job, points: list[tuple[int, dict]], progress: Progress | None = None) -> dict[int, dict]:
        from distributed import as_completed

        parts = batches(points, self.workers, self.batch)
        futures = self.client.map(run_batch, [job] * len(parts), parts, retries=self.retries, pure=False)
        return _collect(as_completed(futures), len(points), progress)

    def close(self) -> None:
        if self._own:
            self.client.close()


def _collect(finished, total: int, progress: Progress | None) -> dict[int, dict]:
    """Results of finished batch futures (in the order they finish), keyed by sample index."""
    out: dict[int, dict] = {}
    for fut in finished:
        done = fut.result()
        out.update(done)
        if progress is not None:
            progress(len(out), total, done)
    return out


def _warm() -> None:
    """Load (or compile once) the kernels before the first task, so task times are sim times."""
    from .evaluate import evaluate  # noqa: F401  (imports the engine and its compiled kernels)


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

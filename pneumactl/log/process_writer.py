"""The run-log writer in a child process, for live runs.

Encoding a thousand messages a second in Python takes the GIL away from the
control loop for tens to hundreds of microseconds at a time; in a separate
process it cannot.  The loop only puts blocks of rows on a queue (pickled and
written to a pipe by the queue's feeder thread).  The child ignores SIGINT and
SIGTERM — the parent decides how the run ends — and if the parent dies without
closing, the child notices and finishes the file itself, so what was recorded
is kept.
"""

from __future__ import annotations

import multiprocessing
import os
import queue
import signal

from .writer import RunLogWriter


def _serve(q, path, run_metadata, attachments, start_time_ns, parent_pid) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    w = RunLogWriter(path, run_metadata, attachments, start_time_ns=start_time_ns)
    while True:
        try:
            item = q.get(timeout=0.5)
        except queue.Empty:
            if os.getppid() != parent_pid:  # the run process died without closing the log
                w.close({"exit_status": "fail", "reason": "the run process died; log closed by its writer",
                         "samples": -1, "late_cycles": -1})
                return
            continue
        kind = item[0]
        if kind == "channel":
            w.add_channel(*item[1:])
        elif kind == "rows":
            w.append(item[1], item[2])
        elif kind == "event":
            w.event(*item[1:])
        elif kind == "flush":
            w.flush()
        elif kind == "end":
            w.close(item[1])
            return


class ProcessLogWriter:
    """The RunLogWriter interface, served by a child process."""

    def __init__(self, path, run_metadata: dict, attachments=None, start_time_ns: int | None = None):
        import time

        ctx = multiprocessing.get_context("fork")
        self.path = path
        self._q = ctx.Queue()
        self._proc = ctx.Process(target=_serve, name="pneumactl-log-writer", daemon=True,
                                 args=(self._q, path, run_metadata, attachments,
                                       time.time_ns() if start_time_ns is None else start_time_ns, os.getpid()))
        self._proc.start()

    def add_channel(self, topic, fields, variant="") -> None:
        self._q.put(("channel", topic, tuple(fields), variant))

    def append(self, topic, rows) -> None:
        self._q.put(("rows", topic, rows.copy()))

    def event(self, t_s: float, level: int, message: str) -> None:
        self._q.put(("event", t_s, level, message))

    def flush(self) -> None:
        self._q.put(("flush",))

    def close(self, run_end: dict) -> None:
        self._q.put(("end", run_end))
        self._q.close()
        self._q.join_thread()
        self._proc.join(timeout=60)
        if self._proc.exitcode != 0:
            raise RuntimeError(f"the log writer process ended with exit code {self._proc.exitcode}")

"""The run-log writer in a child process, for live runs.

Encoding a thousand messages a second in Python takes the GIL away from the
control loop for tens to hundreds of microseconds at a time; in a separate
process it cannot.  The child is a plain `python -m pneumactl.log.process_writer`
(not a fork: after a fork every page the loop writes is copied on write, and in a
large process those faults stall the first cycles by hundreds of ms).  The loop
only puts items on a queue; a feeder thread pickles them onto the child's stdin.
The child ignores SIGINT and SIGTERM — the run decides how it ends — and if its
stdin closes before the end record (the run process died), it finishes the file
itself, so what was recorded is kept.
"""

from __future__ import annotations

import os
import pickle
import queue
import signal
import struct
import subprocess
import sys
import threading

_FRAME = struct.Struct("<Q")


class ProcessLogWriter:
    """The RunLogWriter interface, served by a child process."""

    def __init__(self, path, run_metadata: dict, attachments=None, start_time_ns: int | None = None):
        import time

        self.path = path
        self._proc = subprocess.Popen([sys.executable, "-m", "pneumactl.log.process_writer"], stdin=subprocess.PIPE,
                                      start_new_session=True)  # Ctrl-C in a terminal goes to the run, not the writer
        self._q: queue.Queue = queue.Queue()
        self._error: BaseException | None = None
        self._feeder = threading.Thread(target=self._feed, name="pneumactl-log-feeder", daemon=True)
        self._feeder.start()
        self._q.put(("open", str(path), run_metadata, attachments,
                     time.time_ns() if start_time_ns is None else start_time_ns))

    def _feed(self) -> None:
        out = self._proc.stdin
        try:
            while True:
                item = self._q.get()
                data = pickle.dumps(item, protocol=pickle.HIGHEST_PROTOCOL)
                out.write(_FRAME.pack(len(data)) + data)
                if item[0] == "end":
                    out.flush()
                    out.close()
                    return
                if self._q.empty():
                    out.flush()
        except BaseException as exc:  # surfaced by close()
            self._error = exc

    def add_channel(self, topic, fields, variant="") -> None:
        self._q.put(("channel", topic, tuple(fields), variant))

    def append(self, topic, rows) -> None:
        self._q.put(("rows", topic, rows.copy()))

    def append_block(self, rows_by_topic) -> None:
        self._q.put(("block", {t: r.copy() for t, r in rows_by_topic.items()}))

    def event(self, t_s: float, level: int, message: str) -> None:
        self._q.put(("event", t_s, level, message))

    def flush(self) -> None:
        self._q.put(("flush",))

    def alive(self) -> bool:
        """False once the child process has ended or the feeder could not reach it."""
        return self._error is None and self._proc.poll() is None

    def why_dead(self) -> str:
        code = self._proc.poll()
        if code is not None and code < 0:
            import signal as _signal

            return f"killed by {_signal.Signals(-code).name}"
        if code is not None:
            return f"exit code {code}"
        return f"feeding it failed: {self._error}"

    def abandon(self) -> None:
        """The child is gone: stop feeding it (what it wrote stays for `pneumactl log recover`)."""
        try:
            self._proc.stdin.close()
        except (OSError, ValueError):
            pass
        self._feeder.join(timeout=1.0)

    def close(self, run_end: dict) -> None:
        self._q.put(("end", run_end))
        self._feeder.join(timeout=60)
        code = self._proc.wait(timeout=60)
        if self._error is not None:
            raise RuntimeError(f"the log writer process failed: {self._error}")
        if code != 0:
            raise RuntimeError(f"the log writer process ended with exit code {code}")


def _serve(stream) -> None:
    from .writer import RunLogWriter

    writer = None
    while True:
        head = stream.read(_FRAME.size)
        if len(head) < _FRAME.size:
            break
        item = pickle.loads(stream.read(_FRAME.unpack(head)[0]))
        kind = item[0]
        if kind == "open":
            _, path, meta, attachments, start_ns = item
            writer = RunLogWriter(path, meta, attachments, start_time_ns=start_ns)
        elif kind == "channel":
            writer.add_channel(*item[1:])
        elif kind == "rows":
            writer.append(item[1], item[2])
        elif kind == "block":
            writer.append_block(item[1])
        elif kind == "event":
            writer.event(*item[1:])
        elif kind == "flush":
            writer.flush()
        elif kind == "end":
            writer.close(item[1])
            return
    if writer is not None:  # the run process went away without the end record
        writer.close({"exit_status": "fail", "reason": "the run process died; log closed by its writer",
                      "samples": None, "late_cycles": None,  # not known here
                      "run_finished": False})  # `analyze` reads this log as partial


if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        _serve(sys.stdin.buffer)
    except Exception as exc:  # one line for the person at the terminal; the run sees the writer die
        sys.stderr.write(f"pneumactl: error: the log writer stopped: {type(exc).__name__}: {exc}\n")
        os._exit(1)
    os._exit(0)

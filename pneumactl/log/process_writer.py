"""The run-log writer in a child process, for live runs.

Encoding a thousand messages a second in Python takes the GIL away from the
control loop for tens to hundreds of microseconds at a time; in a separate
process it cannot.  The child is a plain `python -m pneumactl.log.process_writer`
(not a fork: after a fork every page the loop writes is copied on write, and in a
large process those faults stall the first cycles by hundreds of ms).  The loop
only puts items on a queue; a feeder thread pickles them onto the child's stdin.
The child ignores SIGINT and SIGTERM — the run decides how it ends.

What the child received is never lost: if its stdin closes before the end record,
or a frame arrives cut short (the run process died mid-write), it finishes the file
itself (`run_finished = false`).  It tells the parent on its stdout when the file is
open, and, if it has to stop, why, in one line on its stderr; its exit code is 74
when the disk is full, so the run can end with "disk full: ..." and exit 74.
"""

from __future__ import annotations

import os
import pickle
import queue
import select
import signal
import struct
import subprocess
import sys
import threading

from ..errors import EXIT_IO_ERROR, DiskFull, PneumactlError
from .schemas import FATAL

_FRAME = struct.Struct("<Q")
READY = b"o"  # the child's stdout once the file is open and its header on disk
OPEN_TIMEOUT_S = 30.0  # the child imports numpy and mcap before it opens the file
CLOSE_TIMEOUT_S = 30.0
DIED = {"exit_status": "fail", "reason": "the run process died; log closed by its writer",
        "samples": None, "late_cycles": None,  # not known here
        "run_finished": False}  # `analyze` reads this log as partial


class WriterFailed(PneumactlError):
    """The log writer process could not start, stopped, or did not finish in time."""


class ProcessLogWriter:
    """The RunLogWriter interface, served by a child process."""

    def __init__(self, path, run_metadata: dict, attachments=None, start_time_ns: int | None = None):
        import time

        self.path = path
        self._proc = subprocess.Popen([sys.executable, "-m", "pneumactl.log.process_writer"], stdin=subprocess.PIPE,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                      start_new_session=True)  # Ctrl-C in a terminal goes to the run, not the writer
        self._q: queue.Queue = queue.Queue()
        self._error: BaseException | None = None
        self._said: str | None = None  # the child's last words (its stderr), once it has ended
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
        except BaseException as exc:  # the child is gone; alive() and failure() say so
            self._error = exc

    def wait_open(self, timeout_s: float = OPEN_TIMEOUT_S) -> None:
        """Until the child has the file open with its header on disk; else why not (DiskFull:
        the disk is full before the run starts)."""
        ready, _, _ = select.select([self._proc.stdout], [], [], timeout_s)
        if ready and os.read(self._proc.stdout.fileno(), 1) == READY:
            return
        if not ready:  # neither open nor dead: stuck
            self._proc.kill()
            self._proc.wait()
            raise WriterFailed(f"the log writer did not open {self.path} within {timeout_s:g} s")
        self._proc.wait()  # its stdout closed: it has ended, or is ending
        raise self.failure()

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

    def _last_words(self) -> str:
        if self._said is None and self._proc.poll() is not None:
            try:
                text = self._proc.stderr.read().decode(errors="replace").strip()
            except (OSError, ValueError):
                text = ""
            self._said = text.splitlines()[-1] if text else ""
        return self._said or ""

    def why_dead(self) -> str:
        code = self._proc.poll()
        said = self._last_words()
        if said:
            return said
        if code is not None and code < 0:
            return f"killed by {signal.Signals(-code).name}"
        if code is not None:
            return f"exit code {code}"
        return f"feeding it failed: {self._error}"

    def failure(self) -> PneumactlError:
        """Why the child stopped, as the error the run ends with (exit 74 for a full disk)."""
        if self._proc.poll() == EXIT_IO_ERROR:
            return DiskFull(self.why_dead())
        return WriterFailed(f"the log writer died ({self.why_dead()}); the log ends early")

    def abandon(self) -> None:
        """The child is gone: stop feeding it (what it wrote stays for `pneumactl log recover`)."""
        try:
            self._proc.stdin.close()
        except (OSError, ValueError):
            pass
        self._feeder.join(timeout=1.0)

    def close(self, run_end: dict) -> None:
        """Hand over the end record and wait for the child to finish the file; a child that
        cannot is killed after CLOSE_TIMEOUT_S, and the error says so (the file then holds what
        reached the disk: `pneumactl log recover` reads it)."""
        self._q.put(("end", run_end))
        self._feeder.join(timeout=CLOSE_TIMEOUT_S)
        try:
            code = self._proc.wait(timeout=CLOSE_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
            raise WriterFailed(f"the log writer did not finish {self.path} within {CLOSE_TIMEOUT_S:g} s and was "
                               "stopped; run `pneumactl log recover` on it") from None
        if code != 0:
            raise self.failure()
        if self._error is not None:
            raise WriterFailed(f"the log writer process failed: {self._error}")


def _read_frame(stream):
    """The next item, or None when the stream ends — also when a frame is cut short or
    garbled (the run process died while writing it): what came before is kept."""
    head = stream.read(_FRAME.size)
    if len(head) < _FRAME.size:
        return None
    (n,) = _FRAME.unpack(head)
    body = stream.read(n)
    if len(body) < n:
        return None
    try:
        return pickle.loads(body)
    except Exception:
        return None


def _serve(stream, ready=lambda: None) -> None:
    from .writer import LIVE_CHUNK_SIZE_BYTES, RunLogWriter

    writer = None
    try:
        while True:
            item = _read_frame(stream)
            if item is None:
                break
            kind = item[0]
            if kind == "open":
                _, path, meta, attachments, start_ns = item
                writer = RunLogWriter(path, meta, attachments, start_time_ns=start_ns, chunk_size=LIVE_CHUNK_SIZE_BYTES)
                ready()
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
    except BaseException:
        if writer is not None:
            try:
                writer.close(DIED)  # index what reached the disk, if the writer still can
            except BaseException:
                pass
        raise
    if writer is not None:  # the run process went away without the end record: the Log panel says so too
        writer.event(None, FATAL, DIED["reason"])
        writer.close(DIED)


def main() -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    out = sys.stdout.buffer

    def ready() -> None:
        out.write(READY)
        out.flush()

    try:
        _serve(sys.stdin.buffer, ready)
    except DiskFull as exc:  # one line for the run to show; the run sees the writer die
        sys.stderr.write(f"{exc}\n")
        return EXIT_IO_ERROR
    except Exception as exc:
        sys.stderr.write(f"the log writer stopped: {type(exc).__name__}: {exc}\n")
        return 1
    return 0


if __name__ == "__main__":
    code = main()
    sys.stderr.flush()
    os._exit(code)

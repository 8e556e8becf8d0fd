"""The run-log writer: MCAP, chunked and compressed, CRCs on, written off the
control path by a background thread.

Producers (the simulation engine, a live loop) hand over blocks of rows with
`append`, which only enqueues; the thread encodes and writes them and closes a
chunk when it is full or a second of wall time after the last (or on `flush`), so a
killed run loses at most about a second of its wall time. A live run's chunks are small
(about a second of its samples); an offline simulation, a few hundred times faster than
real time, fills bigger ones, which `analyze` reads at half the cost (a one-hour MRAC log:
4.2 s with 256 KiB chunks, 2.0 s with 2 MiB).
"""

from __future__ import annotations

import json
import queue
import threading
import time
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import disk_full, is_disk_full
from . import schemas

# chunks of records before compression, at most: an offline simulation's (the default). Each chunk
# costs the reader a fixed ~0.3 ms (its record, message indexes and the channels' column copies),
# so an hour at 1 kHz in 256 KiB chunks (7200) spent half of `analyze`'s 4.2 s there; in 2 MiB
# (900), 2.0 s. A chunk still closes at least once a second of wall time (FLUSH_EVERY_S)
CHUNK_SIZE_BYTES = 2 * 1024 * 1024
# a live run's writer is a process of its own, where closing a bigger chunk blocks no control loop:
# about one chunk a second at 1 kHz (the summary's chunk indexes, kept in memory until the end, grow
# by ~0.8 MB an hour instead of ~2 MB), and still small enough that a disk filling up loses little
LIVE_CHUNK_SIZE_BYTES = 512 * 1024
FLUSH_EVERY_S = 1.0
QUEUE_ITEMS = 32  # hand-overs (blocks, events, flushes) waiting for the writer thread


class RunLogWriter:
    def __init__(self, path: str | Path, run_metadata: dict, attachments: dict[str, tuple[str, bytes]] | None = None,
                 start_time_ns: int | None = None, chunk_size: int = CHUNK_SIZE_BYTES):
        from .mcap_file import McapFile

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.start_time_ns = time.time_ns() if start_time_ns is None else start_time_ns
        try:
            self._file = self.path.open("wb")
        except OSError as exc:
            raise (disk_full(self.path, exc) if is_disk_full(exc) else exc) from None
        self._mcap = McapFile(self._file, chunk_size=chunk_size)  # zstd chunks, CRCs on
        try:
            self._mcap.start(schemas.PROFILE, f"pneumactl {__version__}")
            self._mcap.add_metadata(schemas.RUN_METADATA, {k: _text(v) for k, v in run_metadata.items()})
            for name, (media_type, data) in (attachments or {}).items():
                self._mcap.add_attachment(self.start_time_ns, self.start_time_ns, name, media_type, data)
            self._file.flush()  # a disk that is already full says so now, before any run starts
        except OSError as exc:
            try:
                self._file.close()
            except OSError:  # the buffered bytes cannot reach a full disk either
                pass
            raise (disk_full(self.path, exc) if is_disk_full(exc) else exc) from None
        self._channels: dict[str, tuple[int, tuple[str, ...]]] = {}
        self._sequence: dict[int, int] = {}
        self._events: list[int] = []  # log times of events held for time order
        self._event_text: list[tuple[int, str]] = []
        log_schema = self._mcap.register_schema("foxglove.Log", "jsonschema",
                                                json.dumps(schemas.FOXGLOVE_LOG_SCHEMA).encode())
        self._events_channel = self._mcap.register_channel(schemas.EVENTS_TOPIC, "json", log_schema)
        self._event_sequence = 0
        self.last_time_ns = self.start_time_ns  # the latest log time written: where a closing event goes
        # bounded: a producer faster than compression and disk (an offline simulation runs ~200x real
        # time) waits here instead of piling blocks up in memory; a live run never waits on it, it
        # hands over to the writer process's feeder (log/process_writer.py)
        self._queue: queue.Queue = queue.Queue(maxsize=QUEUE_ITEMS)
        self._error: BaseException | None = None
        self._last_flush_wall = time.monotonic()
        self.samples_written: dict[str, int] = {}
        self._thread = threading.Thread(target=self._run, name="pneumactl-log-writer", daemon=True)
        self._thread.start()

    # --- producer side (never blocks on I/O) ---------------------------------

    def add_channel(self, topic: str, fields: tuple[str, ...], variant: str = "") -> None:
        """Declare a sample channel; ``fields`` start with ``t_s``."""
        if fields[0] != "t_s":
            raise ValueError("every sample channel's first field is t_s")
        self._put(("channel", topic, tuple(fields), variant))

    def append(self, topic: str, rows: np.ndarray) -> None:
        """Hand over a block of rows (one per control sample) for ``topic``."""
        self._put(("rows", topic, np.array(rows, dtype=float, copy=True)))

    def append_block(self, rows_by_topic: dict[str, np.ndarray]) -> None:
        """Hand over the same stretch of time for several topics: written interleaved in
        log-time order, together with any events that fall inside it."""
        self._put(("block", {t: np.array(r, dtype=float, copy=True) for t, r in rows_by_topic.items()}))

    def event(self, t_s: float | None, level: int, message: str) -> None:
        self._put(("event", t_s, level, message))

    def flush(self) -> None:
        """Ask for the open chunk to be closed once what was handed over so far is written."""
        self._put(("flush",))

    def close(self, run_end: dict) -> None:
        """Drain the queue, write `pneumactl.run_end` and the summary, close the file."""
        if self._thread.is_alive():
            self._put(("end", run_end))
            self._thread.join()
        if self._error is not None:
            raise self.failure()

    def failure(self) -> BaseException | None:
        """Why the writer thread stopped (a full disk as DiskFull), or None while it works."""
        if self._error is None:
            return None
        return disk_full(self.path, self._error) if is_disk_full(self._error) else self._error

    def _put(self, item) -> None:
        """Enqueue for the writer thread; once it has failed (a full disk), say so instead of
        waiting forever on a queue nobody empties."""
        while True:
            if self._error is not None or not self._thread.is_alive():
                raise self.failure() or RuntimeError("the log writer thread has ended")
            try:
                self._queue.put(item, timeout=0.1)
                return
            except queue.Full:
                continue

    # --- writer thread ---------------------------------------------------------

    def _run(self) -> None:
        try:
            while True:
                item = self._queue.get()
                kind = item[0]
                if kind == "channel":
                    _, topic, fields, variant = item
                    sid = self._mcap.register_schema(schemas.schema_name(topic, variant), schemas.SCHEMA_ENCODING,
                                                     schemas.ros2msg_text(fields).encode())
                    cid = self._mcap.register_channel(topic, schemas.MESSAGE_ENCODING, sid, fields=len(fields))
                    self._channels[topic] = (cid, fields)
                    self._sequence[cid] = 0
                    self.samples_written[topic] = 0
                elif kind == "rows":
                    self._write_block({item[1]: item[2]})
                elif kind == "block":
                    self._write_block(item[1])
                elif kind == "event":
                    # held until the rows of its time are written, so the file stays in log-time order
                    _, t_s, level, message = item
                    # t_s None: at the latest time written so far (a closing word, e.g. from the writer child)
                    self._events.append(self.last_time_ns if t_s is None else self.start_time_ns + int(round(t_s * 1e9)))
                    self._event_text.append((level, message))
                elif kind == "flush":
                    self._flush()
                elif kind == "end":
                    self._write_events_until(None)
                    self._mcap.flush()  # the last chunk, then run_end: the last record before the summary
                    self._mcap.add_metadata(schemas.RUN_END_METADATA, {k: _text(v) for k, v in item[1].items()})
                    self._mcap.finish()
                    self._file.close()
                    return
        except BaseException as exc:  # surfaced by close()
            self._error = exc
            try:
                self._file.close()
            except Exception:  # the first error is the one close() reports
                pass

    def _write_block(self, rows_by_topic: dict[str, np.ndarray]) -> None:
        parts = []
        t_end = None
        for topic, rows in rows_by_topic.items():
            cid, fields = self._channels[topic]
            if rows.ndim != 2 or rows.shape[1] != len(fields):
                raise ValueError(f"{topic}: rows of {rows.shape[1] if rows.ndim == 2 else '?'} values, "
                                 f"expected {len(fields)}")
            if not len(rows):
                continue
            times = (self.start_time_ns + np.round(rows[:, 0] * 1e9).astype(np.int64)).astype(np.uint64)
            seq = self._sequence[cid]
            parts.append(self._mcap.row_records(cid, times, rows, seq))  # a block of records in one numpy operation
            self._sequence[cid] = seq + len(rows)
            self.samples_written[topic] += len(rows)
            t_end = int(times[-1]) if t_end is None else max(t_end, int(times[-1]))
        if t_end is not None:
            self.last_time_ns = max(self.last_time_ns, t_end)
            parts += self._event_parts(t_end)
        self._mcap.add_records(parts)
        if time.monotonic() - self._last_flush_wall >= FLUSH_EVERY_S:
            self._flush()  # a live run hands over rows every cycle: close a chunk about once a second

    def _event_parts(self, until_ns: int | None) -> list:
        """The held events up to ``until_ns`` (all with None) as records, taken off the hold."""
        n = len(self._events) if until_ns is None else sum(1 for t in self._events if t <= until_ns)
        parts = []
        for t_ns, (level, message) in sorted(zip(self._events, self._event_text), key=lambda e: e[0])[:n]:
            self._event_sequence += 1  # increasing, as a viewer's Log panel orders and de-duplicates by it
            parts.append((self._events_channel, np.array([t_ns], dtype=np.uint64),
                          self._mcap.message_record(self._events_channel, t_ns,
                                                    schemas.log_event_json(t_ns, level, message), t_ns,
                                                    self._event_sequence)))
        kept = sorted(zip(self._events, self._event_text), key=lambda e: e[0])[n:]
        self._events = [t for t, _ in kept]
        self._event_text = [e for _, e in kept]
        return parts

    def _write_events_until(self, until_ns: int | None) -> None:
        self._mcap.add_records(self._event_parts(until_ns))

    def _flush(self) -> None:
        self._mcap.flush()  # close the chunk: what is on disk now survives a kill
        self._last_flush_wall = time.monotonic()


def _text(value) -> str:
    """Metadata values are strings: numbers as repr, structures as JSON."""
    if isinstance(value, str):
        return value
    if isinstance(value, (dict, list, tuple)):
        return json.dumps(value, default=str)
    return repr(value) if isinstance(value, float) else str(value)

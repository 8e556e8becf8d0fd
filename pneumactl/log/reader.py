"""Reading run logs: fast for the contract's fixed-size records, correct for anything
MCAP, and honest about damage.

The data section is scanned record by record (so a truncated file, which has no
summary, reads as far as its complete chunks go).  Each chunk is decompressed and
its CRC checked; for a channel whose schema is float64-only ros2msg in CDR (every
message the same size) its records are located through the chunk's message
index and viewed as a numpy array — no per-message Python.  Any other channel, or
a chunk without a usable index, falls back to decoding message by message (JSON,
or ROS 2 CDR through mcap-ros2-support), so logs written by other programs read too.
"""

from __future__ import annotations

import json
import struct
from collections import deque
from dataclasses import dataclass, field
from fnmatch import fnmatchcase
from pathlib import Path

import numpy as np

from ..errors import BadInputFile
from . import schemas
from .mcap_file import crc32, message_dtype

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX = 1, 2, 3, 4, 5, 6, 7
OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX, OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_DATA_END = (
    8, 9, 10, 11, 12, 13, 15)


@dataclass
class Issue:
    kind: str  # "truncated", "crc", "corrupt", "undecodable"
    message: str

    def to_json(self) -> dict:
        return {"kind": self.kind, "message": self.message}


@dataclass
class ChannelData:
    topic: str
    fields: tuple[str, ...]
    rows: np.ndarray  # (n, len(fields)) float64
    log_time_ns: np.ndarray
    schema_name: str
    fast: bool  # read through the fixed-size path
    count: int = -1  # messages of the channel (also when its columns were not decoded)
    all_fields: tuple[str, ...] = ()

    def __post_init__(self):
        if self.count < 0:
            self.count = len(self.rows)
        if not self.all_fields:
            self.all_fields = self.fields


@dataclass
class RunLog:
    path: str
    channels: dict[str, ChannelData]
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    events: list[dict]
    complete: bool  # DataEnd and footer were reached
    issues: list[Issue] = field(default_factory=list)
    file_bytes: int = 0
    readable_bytes: int = 0  # up to the end of the last intact record
    chunks_read: int = 0
    chunks_lost: int = 0
    messages_lost: int = 0  # counted from message indexes of lost chunks, where they survive

    @property
    def partial(self) -> bool:
        return not self.complete or bool(self.issues)

    def table(self) -> dict[str, tuple[tuple[str, ...], np.ndarray]]:
        return {t: (c.fields, c.rows) for t, c in self.channels.items()}


class _Buf:
    """Little-endian field reader over bytes."""

    def __init__(self, data: bytes | memoryview, pos: int = 0):
        self.d, self.p = data, pos

    def u16(self):
        v = struct.unpack_from("<H", self.d, self.p)[0]
        self.p += 2
        return v

    def u32(self):
        v = struct.unpack_from("<I", self.d, self.p)[0]
        self.p += 4
        return v

    def u64(self):
        v = struct.unpack_from("<Q", self.d, self.p)[0]
        self.p += 8
        return v

    def string(self) -> str:
        n = self.u32()
        v = bytes(self.d[self.p:self.p + n]).decode("utf-8")
        self.p += n
        return v

    def bytes32(self) -> bytes:
        n = self.u32()
        v = bytes(self.d[self.p:self.p + n])
        self.p += n
        return v

    def map(self) -> dict[str, str]:
        end = self.u32() + self.p
        out = {}
        while self.p < end:
            k = self.string()
            out[k] = self.string()
        return out


@dataclass
class _Channel:
    id: int
    topic: str
    encoding: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes
    fields: tuple[str, ...] | None  # float64-only ros2msg: the fast path applies
    parts: list = field(default_factory=list)  # (log_times, rows) per chunk
    slow_messages: int = 0  # messages of a fixed-size channel decoded one by one
    select: tuple[int, ...] | None = None  # the field columns to keep (None: all)
    count: int = 0  # messages seen, decoded or not
    expected: int | None = None  # message count from the summary's statistics, for preallocation
    out_rows: np.ndarray | None = None
    out_times: np.ndarray | None = None
    filled: int = 0
    dtype: np.dtype | None = None  # the writer's message_dtype(len(fields)): the fast path's record
    keep_times: bool = True  # False: the log times of the fast path are not kept (a report needs only t_s)
    _runs: list | None = None  # `column_runs`, once worked out

    def __post_init__(self) -> None:
        if self.fields is not None:
            self.dtype = message_dtype(len(self.fields))

    @property
    def column_runs(self) -> list[tuple[int, int, int]]:
        """The selected fields as runs of adjacent ones: (first output column, one past its last,
        first field)."""
        if self._runs is None:
            cols = list(range(len(self.fields))) if self.select is None else list(self.select)
            runs, j = [], 0
            while j < len(cols):
                k = j + 1
                while k < len(cols) and cols[k] == cols[k - 1] + 1:
                    k += 1
                runs.append((j, k, cols[j]))
                j = k
            self._runs = runs
        return self._runs

    def add(self, times: np.ndarray, rows: np.ndarray) -> None:
        """Append a block of rows: into the preallocated arrays while they fit, else to a list."""
        n = len(times)
        if self.expected is not None and not self.parts and self.filled + n <= self.expected:
            if self.out_rows is None:
                self.out_rows = np.empty((self.expected, rows.shape[1]))
                self.out_times = np.empty(self.expected, dtype="<u8")
            self.out_rows[self.filled:self.filled + n] = rows
            self.out_times[self.filled:self.filled + n] = times
            self.filled += n
            return
        if self.out_rows is not None and not self.parts:  # the statistics were wrong: keep what is there
            if len(self.out_times) < self.filled:  # (times not kept: they are not needed then)
                self.out_times = np.zeros(self.filled, dtype="<u8")
            self.parts.append((self.out_times[:self.filled].copy(), self.out_rows[:self.filled].copy()))
            self.out_rows = self.out_times = None
        self.parts.append((np.asarray(times), np.asarray(rows)))  # (every caller hands over arrays of its own)

    @property
    def out_fields(self) -> tuple[str, ...]:
        return self.fields if self.select is None else tuple(self.fields[i] for i in self.select)

    def add_records(self, recs: np.ndarray) -> None:
        """Message records of this channel (a message_dtype array): copy the log times and the
        selected payload columns straight into the output."""
        n = len(recs)
        self.count += n
        if self.select == ():
            return
        cols = range(len(self.fields)) if self.select is None else self.select
        data = recs["data"]  # (n, fields) float64, unaligned view into the chunk
        if self.expected is not None and not self.parts and self.filled + n <= self.expected:
            if self.out_rows is None:  # column-major: each field is copied into contiguous memory
                self.out_rows = np.empty((len(cols), self.expected)).T
                self.out_times = np.empty(self.expected if self.keep_times else 0, dtype="<u8")
            sl = slice(self.filled, self.filled + n)
            for j, k, c in self.column_runs:  # adjacent fields in one copy: each record is read once, not once a
                self.out_rows[sl, j:k] = data[:, c:c + k - j]  # field (an hour's synthetic log read in 1.6 s, not 2.3)
            if self.keep_times:
                self.out_times[sl] = recs["log_time"]
            self.filled += n
            return
        self.add(recs["log_time"].copy(), data[:, list(cols)])

    def arrays(self) -> tuple[np.ndarray, np.ndarray] | None:
        if self.out_rows is not None and not self.parts:
            return self.out_times[:self.filled], self.out_rows[:self.filled]
        if not self.parts:
            return None
        times = np.concatenate([t for t, _ in self.parts])
        rows = np.concatenate([r for _, r in self.parts])
        return times, rows
    decoded_dicts: list = field(default_factory=list)  # slow path: (log_time, dict)
    decoder: object = None


# chunks inflating at once (on as many worker threads) while the reader copies the columns of the
# one before them: zstd and zlib release the GIL, but on 2 cores two workers were slower than one
# (an hour's synthetic log read in 3.5-4.1 s against 2.6-2.9 s: three threads on two cores)
IN_FLIGHT = 1


class _Inflater:
    """Chunks decompressed on IN_FLIGHT worker threads into buffers used in turn, one more than
    the chunks in flight (the reader copies out of the last). Reused buffers, not a fresh bytes
    object per chunk: first-touching fresh memory costs more than the decompression itself on a
    VM (measured: 2.2 s against 0.46 s for 520 MB)."""

    def __init__(self):
        import threading
        from concurrent.futures import ThreadPoolExecutor

        self.pool = ThreadPoolExecutor(IN_FLIGHT, thread_name_prefix="pneumactl-inflate")
        self.buffers = [bytearray() for _ in range(IN_FLIGHT + 1)]
        self.turn = 0
        self.local = threading.local()  # each worker's decompression context, made once

    def submit(self, compression: str, data: bytes, size: int, crc: int, pos: int):
        self.turn = (self.turn + 1) % len(self.buffers)
        return self.pool.submit(self._inflate, self.turn, compression, data, size, crc, pos)

    def _inflate(self, turn: int, compression: str, data: bytes, size: int, crc: int, pos: int):
        """A chunk's records, or None and why they cannot be used."""
        try:
            if compression == "zstd":
                records = self._zstd_into(turn, data, size)
            else:
                records = _decompress(compression, data, size)
        except Exception as exc:  # zstd/lz4 raise their own types
            return None, f"chunk at byte {pos} does not decompress ({type(exc).__name__})"
        if records is None or len(records) != size or (crc and crc32(records) != crc):
            return None, f"chunk at byte {pos} fails its CRC: its messages are not used"
        return records, ""

    def _zstd_into(self, turn: int, data: bytes, size: int) -> memoryview | None:
        zstd = getattr(self.local, "zstd", None)
        if zstd is None:
            import zstandard

            zstd = self.local.zstd = zstandard.ZstdDecompressor()
        if len(self.buffers[turn]) < size:
            self.buffers[turn] = bytearray(size)
        out = memoryview(self.buffers[turn])[:size]
        reader = zstd.stream_reader(data)
        got = 0
        while got < size:
            k = reader.readinto(out[got:])
            if not k:
                return None  # fewer bytes than the chunk header says
            got += k
        return out if not reader.read(1) else None  # more bytes than it says: not this chunk

    def close(self) -> None:
        self.pool.shutdown(cancel_futures=True)


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise ValueError(f"unsupported chunk compression {compression!r}")


class _Reader:
    def __init__(self, path: Path, fast: bool, columns: dict[str, tuple[str, ...]] | None = None,
                 log_times: bool = True, sink=None):
        self.path, self.fast, self.columns, self.log_times = path, fast, columns, log_times
        # sink(topic, fields, log_times, rows): each chunk's decoded rows are handed on and not kept
        # (`stream_log`); the channels then hold only their counts
        self.sink = sink
        self.schemas: dict[int, tuple[str, str, bytes]] = {}
        self.channels: dict[int, _Channel] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.attachments: dict[str, bytes] = {}
        self.issues: list[Issue] = []
        self.complete = False
        self.chunks_read = self.chunks_lost = self.messages_lost = 0
        # the chunks inflating, oldest first: [offset, future of (records or None if lost, why), message index]
        self.in_flight: deque = deque()
        self.worker = None  # the threads that inflate chunks
        self.expected_counts: dict[int, int] = {}

    # --- top level -------------------------------------------------------------

    def read(self) -> RunLog:
        try:
            return self._read()
        finally:
            if self.worker is not None:
                self.worker.close()

    def _read(self) -> RunLog:
        size = self.path.stat().st_size
        if size == 0:
            raise BadInputFile(f"{self.path}: empty file")
        readable = 0
        with self.path.open("rb") as f:
            head = f.read(len(MAGIC))
            if head != MAGIC:
                raise BadInputFile(f"{self.path}: not an MCAP file (no MCAP magic at the start)")
            crc = crc32(head)
            summary = _read_summary(f, size)
            self.expected_counts = summary.counts
            for opcode, content in summary.definitions:  # so a damaged definition in the data loses nothing
                self._record(opcode, content, -1)
            f.seek(len(MAGIC))
            pos = len(MAGIC)
            readable = pos
            while True:
                header = f.read(9)
                if len(header) < 9:
                    if header:
                        self._truncated(pos, size)
                    else:
                        self._truncated(pos, size, clean=True)
                    break
                opcode, length = header[0], struct.unpack_from("<Q", header, 1)[0]
                if length > size - pos - 9 or not OP_HEADER <= opcode <= OP_DATA_END:
                    if not self._skip_damage(f, pos, size, f"a record header at byte {pos} is damaged",
                                             else_truncated=True):
                        self._truncated(pos, size)
                        break
                    pos = f.tell()
                    continue
                if opcode == OP_DATA_END:
                    self._finish_pending()  # its issues come before the data section's CRC is judged
                    content = f.read(length)
                    expected = struct.unpack_from("<I", content, 0)[0] if length >= 4 else 0
                    if expected and expected != crc and not self.issues:
                        self.issues.append(Issue("crc", "data section CRC mismatch: some record is damaged"))
                    self.complete = True
                    readable = pos + 9 + length
                    if summary.problem:
                        self.issues.append(Issue("summary", summary.problem))
                    break
                content = f.read(length)
                crc = crc32(content, crc32(header, crc))
                try:
                    self._record(opcode, content, pos)
                except (struct.error, UnicodeDecodeError, ValueError) as exc:
                    why = f"record at byte {pos} (opcode {opcode}) is damaged: {exc}"
                    if opcode != OP_CHUNK:
                        if not self._skip_damage(f, pos, size, why):
                            break
                        pos = f.tell()
                        continue
                    self._finish_pending()  # (the chunks before it are judged first: issues in file order)
                    self.issues.append(Issue("corrupt", why))
                pos += 9 + length
                readable = pos
        self._finish_pending()
        if self.sink is not None:
            self._drain()  # (messages outside chunks)
        if not self.channels and not self.metadata:
            if any(i.kind != "truncated" for i in self.issues):
                raise BadInputFile(f"{self.path}: damaged beyond reading: {self.issues[0].message}")
            raise BadInputFile(f"{self.path}: MCAP file with no channels or metadata: not a pneumactl run log")
        return self._assemble(size, readable)

    def _skip_damage(self, f, pos: int, size: int, why: str, else_truncated: bool = False) -> bool:
        """After a damaged record, go on at the next intact chunk (found by its header, whose
        lengths must agree with each other); False when there is none (with ``else_truncated``
        the caller then reports a file cut short rather than damage)."""
        self._finish_pending()
        found = _next_chunk(f, pos + 1, size)
        if found is None:
            if not else_truncated:
                self.issues.append(Issue("corrupt", f"{why}; nothing intact after it"))
            return False
        self.issues.append(Issue("corrupt", f"{why}; {found - pos} bytes skipped to the next intact chunk "
                                            f"at byte {found}"))
        f.seek(found)
        return True

    def _truncated(self, pos: int, size: int, clean: bool = False) -> None:
        lost = size - pos
        self.issues.append(Issue("truncated", f"the file ends without its summary (the run was killed?): "
                                              f"{lost} trailing bytes after byte {pos} do not form a complete record"
                           if lost else "the file ends without its summary (the run was killed?)"))

    def _record(self, opcode: int, content: bytes, pos: int) -> None:
        if opcode != OP_MESSAGE_INDEX and opcode != OP_CHUNK:
            self._finish_pending()
        if opcode == OP_SCHEMA:
            b = _Buf(content)
            sid = b.u16()
            name, encoding = b.string(), b.string()
            self.schemas[sid] = (name, encoding, b.bytes32())
        elif opcode == OP_CHANNEL:
            b = _Buf(content)
            cid, sid = b.u16(), b.u16()
            topic, encoding = b.string(), b.string()
            name, s_enc, s_data = self.schemas.get(sid, ("", "", b""))
            fields = None
            if encoding == schemas.MESSAGE_ENCODING and s_enc == schemas.SCHEMA_ENCODING:
                fields = schemas.fields_from_ros2msg(s_data.decode("utf-8", "replace"))
            select = None
            if fields is not None and self.columns is not None:
                wanted = self.columns.get(topic, ())
                select = tuple(i for i, f in enumerate(fields) if any(fnmatchcase(f, w) for w in wanted))
            expected = None if self.sink is not None else self.expected_counts.get(cid)
            self.channels.setdefault(cid, _Channel(cid, topic, encoding, name, s_enc, s_data, fields,
                                                   expected=expected, select=select,
                                                   keep_times=self.log_times))
        elif opcode == OP_CHUNK:
            self.in_flight.append([*self._chunk(content, pos), {}])  # inflates while the ones before are copied
            while len(self.in_flight) > IN_FLIGHT:  # (its message indexes have all been read by now)
                self._finish_oldest()
        elif opcode == OP_MESSAGE_INDEX:
            b = _Buf(content)
            cid = b.u16()
            n = b.u32()
            if self.in_flight:  # (an index with no chunk before it indexes nothing)
                self.in_flight[-1][2][cid] = np.frombuffer(content, dtype="<u8", count=n // 8,
                                                           offset=b.p).reshape(-1, 2)
        elif opcode == OP_MESSAGE:
            self._message(memoryview(content), 0, len(content))
        elif opcode == OP_METADATA:
            b = _Buf(content)
            name = b.string()
            self.metadata[name] = b.map()
        elif opcode == OP_ATTACHMENT:
            b = _Buf(content)
            b.u64(), b.u64()
            name = b.string()
            b.string()
            n = b.u64()
            self.attachments[name] = bytes(content[b.p:b.p + n])

    # --- chunks ------------------------------------------------------------------

    def _chunk(self, content: bytes, pos: int):
        """Start a chunk's decompression and CRC check on a worker thread (zstd and zlib release
        the GIL: the next chunks inflate while this thread copies the columns of the one before);
        (offset, future) of the chunk in flight."""
        b = _Buf(content)
        b.u64(), b.u64()
        size, crc = b.u64(), b.u32()
        compression = b.string()
        n = b.u64()
        data = content[b.p:b.p + n]
        if self.worker is None:
            self.worker = _Inflater()
        return pos, self.worker.submit(compression, data, size, crc, pos)

    def _finish_pending(self) -> None:
        """Finish every chunk in flight, in file order."""
        while self.in_flight:
            self._finish_oldest()

    def _finish_oldest(self) -> None:
        """Finish the oldest chunk in flight; damage inside it (records that do not parse, though
        its CRC holds) is an issue naming that chunk, and the records after it are still read."""
        pos, job, index = self.in_flight.popleft()
        try:
            self._finish_chunk(job, index)
        except (struct.error, UnicodeDecodeError, ValueError) as exc:
            self.issues.append(Issue("corrupt", f"chunk at byte {pos} is damaged: {exc}"))
        if self.sink is not None:
            self._drain()

    def _drain(self) -> None:
        """Hand the rows decoded so far to the sink, channel by channel, and forget them."""
        for ch in self.channels.values():
            if ch.parts:
                parts, ch.parts = ch.parts, []
                times = parts[0][0] if len(parts) == 1 else np.concatenate([t for t, _ in parts])
                rows = parts[0][1] if len(parts) == 1 else np.concatenate([r for _, r in parts])
                self.sink(ch.topic, ch.out_fields, times, rows)

    def _finish_chunk(self, job, index: dict[int, np.ndarray]) -> None:
        records, why = job.result()
        if records is None:
            self.issues.append(Issue("crc", why))
            self.chunks_lost += 1
            self.messages_lost += sum(len(v) for v in index.values())
            return
        self.chunks_read += 1
        buf = np.frombuffer(records, dtype=np.uint8)
        if any(cid not in self.channels for cid in index):
            self._scan_chunk(memoryview(records), skip=set(index), definitions_only=True)  # channels defined inside
        done: set[int] = set()
        if self.fast:
            for cid, idx in index.items():
                ch = self.channels.get(cid)
                if ch is not None and ch.fields is not None and len(idx) and self._fixed(buf, ch, idx):
                    done.add(cid)
        # no message index (or channels the fast path cannot take): walk the chunk's records
        if not index or set(index) - done:
            self._scan_chunk(memoryview(records), skip=done)

    def _fixed(self, buf: np.ndarray, ch: _Channel, idx: np.ndarray) -> bool:
        """View the channel's records of this chunk as structured rows; False if they do not fit."""
        dtype = ch.dtype
        rec_len = dtype.itemsize
        offs = idx[:, 1].astype(np.int64)
        n = len(offs)
        steps = np.diff(offs)
        stride = rec_len if n == 1 else int(steps[0])
        regular = stride >= rec_len and bool((steps == stride).all())
        if not regular and bool((steps < 0).any()):
            offs = np.sort(offs)
            steps = np.diff(offs)
        if offs[0] < 0 or offs[-1] + rec_len > len(buf):
            return False
        if regular:  # one block of records, or one record every cycle among the other channels': a view
            pieces = [np.ndarray((n,), dtype=dtype, buffer=buf, offset=int(offs[0]), strides=(stride,))]
        else:
            pieces = self._runs(buf, dtype, offs, steps)
        # every record must be a message of this channel with the schema's size
        for recs in pieces:
            if not ((recs["op"] == OP_MESSAGE).all() and (recs["len"] == rec_len - 9).all()
                    and (recs["channel"] == ch.id).all()):
                return False
        for recs in pieces:
            ch.add_records(recs)
        return True

    @staticmethod
    def _runs(buf: np.ndarray, dtype: np.dtype, offs: np.ndarray, steps: np.ndarray) -> list[np.ndarray]:
        """Sorted record offsets as a few evenly spaced runs, each a view (a chunk holding several
        blocks of each channel in turn, as a writer that appends one topic at a time makes: each
        block is a run), or, when they are spaced irregularly, one gathered array."""
        rec_len = dtype.itemsize
        # a run ends where the spacing changes: the record after a change starts the next
        starts = np.flatnonzero(steps[1:] != steps[:-1]) + 2
        if len(starts) > 16 or (len(steps) and steps.min() < rec_len):  # irregular (or overlapping): gather
            return [buf[offs[:, None] + np.arange(rec_len)].view(dtype).ravel()]
        bounds = [0, *starts.tolist(), len(offs)]
        pieces = []
        for a, b in zip(bounds[:-1], bounds[1:]):
            if a >= b:
                continue
            stride = int(offs[a + 1] - offs[a]) if b - a > 1 else rec_len
            pieces.append(np.ndarray((b - a,), dtype=dtype, buffer=buf, offset=int(offs[a]), strides=(stride,)))
        return pieces

    def _scan_chunk(self, records: memoryview, skip: set[int], definitions_only: bool = False) -> None:
        p, end = 0, len(records)
        while p + 9 <= end:
            opcode = records[p]
            length = struct.unpack_from("<Q", records, p + 1)[0]
            if p + 9 + length > end:
                raise ValueError("record runs past the end of its chunk")
            if opcode == OP_MESSAGE and not definitions_only:
                cid = struct.unpack_from("<H", records, p + 9)[0]
                if cid not in skip:
                    self._message(records, p + 9, p + 9 + length)
            elif opcode == OP_SCHEMA or opcode == OP_CHANNEL:
                self._record(opcode, bytes(records[p + 9:p + 9 + length]), -1)
            p += 9 + length

    def _message(self, data: memoryview, start: int, end: int) -> None:
        cid, _, log_time, _ = struct.unpack_from("<HIQQ", data, start)
        payload = data[start + 22:end]
        ch = self.channels.get(cid)
        if ch is None:
            return
        if ch.fields is not None:
            try:
                row = schemas.decode_payload(bytes(payload), len(ch.fields))
            except ValueError:
                self.issues.append(Issue("undecodable", f"{ch.topic}: a message does not match its schema"))
                return
            ch.count += 1
            ch.slow_messages += 1
            if ch.select != ():
                ch.add(np.array([log_time], dtype="<u8"),
                       (row if ch.select is None else row[list(ch.select)]).reshape(1, -1))
            return
        ch.decoded_dicts.append((log_time, self._decode_other(ch, bytes(payload))))

    def _decode_other(self, ch: _Channel, payload: bytes):
        if ch.encoding == "json":
            return json.loads(payload)
        if ch.encoding == "cdr" and ch.schema_encoding == "ros2msg":
            if ch.decoder is None:
                from mcap.records import Schema
                from mcap_ros2.decoder import DecoderFactory

                ch.decoder = DecoderFactory().decoder_for("cdr", Schema(0, ch.schema_name, "ros2msg", ch.schema_data))
            msg = ch.decoder(payload)
            return {k: getattr(msg, k) for k in getattr(msg, "__slots__", [])} or vars(msg)
        return {}

    # --- result --------------------------------------------------------------------

    def _assemble(self, size: int, readable: int) -> RunLog:
        out: dict[str, ChannelData] = {}
        events = []
        for ch in self.channels.values():
            arrays = ch.arrays() if ch.fields is not None else None
            if arrays is not None:
                times, rows = arrays
                if not ch.keep_times and "t_s" in ch.out_fields:  # no log times kept: in time order by t_s
                    t = rows[:, ch.out_fields.index("t_s")]
                    if len(t) > 1 and np.any(t[1:] < t[:-1]):
                        rows = rows[np.argsort(t, kind="stable")]
                elif len(times) > 1 and np.any(times[1:] < times[:-1]):
                    order = np.argsort(times, kind="stable")
                    times, rows = times[order], rows[order]
                out[ch.topic] = ChannelData(ch.topic, ch.out_fields, rows, times, ch.schema_name,
                                            fast=ch.slow_messages == 0, count=ch.count, all_fields=ch.fields)
            elif ch.decoded_dicts:
                if ch.topic == schemas.EVENTS_TOPIC or ch.schema_name == "foxglove.Log":
                    events += [d for _, d in sorted(ch.decoded_dicts, key=lambda x: x[0])]
                    continue
                numeric = _numeric_table(ch.decoded_dicts)
                if numeric is not None:
                    fields, times, rows = numeric
                    out[ch.topic] = ChannelData(ch.topic, fields, rows, times, ch.schema_name, fast=False)
            elif ch.fields is not None:
                out[ch.topic] = ChannelData(ch.topic, ch.out_fields, np.zeros((0, len(ch.out_fields))),
                                            np.zeros(0, dtype="<u8"), ch.schema_name, ch.slow_messages == 0,
                                            count=ch.count, all_fields=ch.fields)
        return RunLog(str(self.path), out, self.metadata, self.attachments, events, self.complete, self.issues,
                      size, readable, self.chunks_read, self.chunks_lost, self.messages_lost)


@dataclass
class _Summary:
    counts: dict[int, int] = field(default_factory=dict)  # messages per channel, to preallocate
    definitions: list[tuple[int, bytes]] = field(default_factory=list)  # schema and channel records
    problem: str = ""  # what is wrong with the footer or summary, "" when intact
    metadata: dict[str, tuple[int, int]] = field(default_factory=dict)  # name -> (offset, length) of its record


def _read_summary(f, size: int) -> _Summary:
    """The footer and summary section: the statistics' message counts and the schema and
    channel records (used only when the summary's CRC holds), or what is wrong with them."""
    footer_len = 1 + 8 + 20 + len(MAGIC)
    if size < len(MAGIC) + footer_len:
        return _Summary(problem="the file ends without its footer")
    try:
        f.seek(size - footer_len)
        tail = f.read(footer_len)
        if tail[-len(MAGIC):] != MAGIC or tail[0] != OP_FOOTER:
            return _Summary(problem="the file does not end with an MCAP footer and magic (cut short or damaged)")
        summary_start, _, summary_crc = struct.unpack_from("<QQI", tail, 9)
        if summary_start == 0:
            return _Summary()
        if not len(MAGIC) < summary_start < size - footer_len:
            return _Summary(problem="the footer points outside the file")
        f.seek(summary_start)
        data = f.read(size - footer_len - summary_start)
        if summary_crc and crc32(tail[:1 + 8 + 16], crc32(data)) != summary_crc:
            return _Summary(problem="the summary section fails its CRC (damaged after the data)")
        out = _Summary()
        p = 0
        while p + 9 <= len(data):
            op, length = data[p], struct.unpack_from("<Q", data, p + 1)[0]
            if op in (OP_SCHEMA, OP_CHANNEL):
                out.definitions.append((op, bytes(data[p + 9:p + 9 + length])))
            elif op == OP_METADATA_INDEX:
                b = _Buf(data, p + 9)
                offset, rec_len = b.u64(), b.u64()
                if len(MAGIC) <= offset and offset + rec_len <= summary_start:
                    out.metadata[b.string()] = (offset, rec_len)
            elif op == OP_STATISTICS:
                b = _Buf(data, p + 9 + 8 + 2 + 4 * 4 + 8 + 8)
                end = b.u32() + b.p
                while b.p < end:
                    cid = b.u16()
                    out.counts[cid] = b.u64()
            p += 9 + length
        return out
    except (struct.error, OSError):
        return _Summary(problem="the summary section does not parse")


_CHUNK_FIXED = struct.Struct("<QQQIi")  # start, end, uncompressed size, crc, compression length


def _next_chunk(f, start: int, size: int, block: int = 1 << 20) -> int | None:
    """Offset of the next plausible chunk record at or after ``start``: opcode 6 whose record
    length equals its header plus its compressed size, with a known compression."""
    pos = start
    while pos < size:
        f.seek(pos)
        data = f.read(block + 64)
        i = data.find(bytes([OP_CHUNK]))
        while i != -1 and i < block:
            if i + 9 + _CHUNK_FIXED.size <= len(data):
                length = struct.unpack_from("<Q", data, i + 1)[0]
                *_, comp_len = _CHUNK_FIXED.unpack_from(data, i + 9)
                at = i + 9 + _CHUNK_FIXED.size
                if comp_len in (0, 3, 4) and at + comp_len + 8 <= len(data) and pos + i + 9 + length <= size:
                    comp = data[at:at + comp_len]
                    n = struct.unpack_from("<Q", data, at + comp_len)[0]
                    if comp in (b"", b"lz4", b"zstd") and length == _CHUNK_FIXED.size + comp_len + 8 + n:
                        return pos + i
            i = data.find(bytes([OP_CHUNK]), i + 1)
        pos += block
    return None


def _numeric_table(items):
    """Messages decoded to dicts -> (fields, log times, rows) of their numeric scalar fields."""
    first = items[0][1]
    if not isinstance(first, dict):
        return None
    fields = tuple(k for k, v in first.items() if isinstance(v, (int, float)) and not isinstance(v, bool))
    if not fields:
        return None
    times = np.array([t for t, _ in items], dtype="<u8")
    rows = np.array([[float(d.get(f, np.nan)) for f in fields] for _, d in items])
    return fields, times, rows


def read_metadata(path: str | Path, name: str) -> dict[str, str] | None:
    """One metadata record of a log, found through its summary's metadata index without reading
    the data (what `analyze` looks at to choose the columns it decodes); None when the file has
    no intact summary or no such record."""
    try:
        with Path(path).open("rb") as f:
            size = f.seek(0, 2)
            summary = _read_summary(f, size)
            offset, rec_len = summary.metadata.get(name, (0, 0))
            if summary.problem or not rec_len:
                return None
            f.seek(offset)
            rec = f.read(rec_len)
        if rec[0] != OP_METADATA:
            return None
        b = _Buf(rec, 9)
        return b.map() if b.string() == name else None
    except (OSError, struct.error, UnicodeDecodeError, IndexError, ValueError):
        return None


def channel_plan(path: str | Path, columns: dict[str, tuple[str, ...]] | None) -> dict[str, tuple[tuple[str, ...], int]] | None:
    """topic -> (the fields `read_log` would decode with these ``columns``, message count) of every
    fixed-size channel, from the file's summary alone (its definitions read as the reader reads
    them); None when the summary is missing or damaged, or when a channel to be read is not one the
    fast path reads (what a streamed report needs to know before it reads)."""
    p = Path(path)
    try:
        with p.open("rb") as f:
            summary = _read_summary(f, f.seek(0, 2))
    except OSError:
        return None
    if summary.problem or not summary.definitions:
        return None
    reader = _Reader(p, True, columns)
    try:
        for opcode, content in summary.definitions:
            reader._record(opcode, content, -1)
    except (struct.error, UnicodeDecodeError, ValueError):
        return None
    out: dict[str, tuple[tuple[str, ...], int]] = {}
    for ch in reader.channels.values():
        if ch.fields is None and (columns is None or ch.topic in columns) or ch.topic in out:
            return None  # (a channel read message by message, such as the events' JSON, is fine unless read)
        if ch.fields is not None:
            out[ch.topic] = (ch.out_fields, int(summary.counts.get(ch.id, 0)))
    return out


def stream_log(path: str | Path, columns: dict[str, tuple[str, ...]] | None, sink) -> RunLog:
    """Read a log as `read_log` does, but hand each chunk's rows of the fixed-size channels to
    ``sink(topic, fields, log_times, rows)`` instead of keeping them: the RunLog returned has the
    metadata, attachments, events, issues and message counts, and no rows (memory stays that of
    a chunk, whatever the length of the log)."""
    p = Path(path)
    if not p.is_file():
        raise BadInputFile(f"{p}: no such file")
    try:
        return _Reader(p, True, columns, True, sink=sink).read()
    except OSError as exc:
        raise BadInputFile(f"{p}: cannot read: {exc.strerror or exc}") from None


def read_log(path: str | Path, fast: bool = True, columns: dict[str, tuple[str, ...]] | None = None,
             log_times: bool = True) -> RunLog:
    """Read a run log; raises BadInputFile for a missing, empty or foreign file.

    ``columns`` (topic -> field names, or shell patterns such as ``u_*_v``) decodes only those fields of fixed-size channels
    (others are counted, not decoded); None decodes everything. ``log_times=False`` keeps no
    log times of fixed-size channels (their `log_time_ns` is empty; rows stay in file order,
    which a pneumactl writer makes time order, or are put in order by their `t_s`): 8 bytes a
    message less for a report."""
    p = Path(path)
    if not p.exists():
        raise BadInputFile(f"{p}: no such file")
    if not p.is_file():
        raise BadInputFile(f"{p}: not a file")
    try:
        return _Reader(p, fast, columns, log_times).read()
    except OSError as exc:
        raise BadInputFile(f"{p}: cannot read: {exc.strerror or exc}") from None

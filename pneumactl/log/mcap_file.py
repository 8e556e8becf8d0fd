"""A small MCAP writer that builds the records of fixed-size messages a block at a time.

The mcap library's writer costs a few microseconds of Python per message; a run
log has five messages per control sample, so that alone is over 1 % of a 1 ms
period.  Here a block of rows becomes its message records in one numpy
operation (a packed structured array, `tobytes`), and each chunk's message
index comes from the same offsets.  Everything else follows the MCAP
specification as the mcap library writes it: header, schemas, channels,
metadata and attachments at the top level; zstd chunks with CRCs; a data-end
CRC; a summary with schemas, channels, statistics, chunk, attachment and
metadata indexes, summary offsets and the footer.  Files are read back by the
plain mcap library in the tests.
"""

from __future__ import annotations

import struct

import numpy as np

try:  # ISA-L's CRC-32 (the same polynomial as zlib's, the mcap format's) runs at ~60 GB/s against zlib's ~5:
    from isal.isal_zlib import crc32  # the chunks' and the data section's CRCs were a quarter of reading an hour
except ImportError:  # pragma: no cover (isal is a dependency; zlib's gives the same values)
    from zlib import crc32

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX = 1, 2, 3, 4, 5, 6, 7
OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX, OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX = 8, 9, 10, 11, 12, 13
OP_SUMMARY_OFFSET, OP_DATA_END = 14, 15


# zstd's first fast level: its literals are stored, not Huffman-coded, so a chunk inflates 2-2.4 x
# faster than at the default level 3 (2.3-2.5 GB/s against 1.0-1.7 on an hour's `sim` logs of mrac
# and hop-energetic, whose reading it bounds) and deflates 2.5-4 x faster, in files 1-2.3 % larger.
# Still plain zstd: every MCAP reader reads it
ZSTD_LEVEL = -1


def _str(s: str) -> bytes:
    b = s.encode("utf-8")
    return struct.pack("<I", len(b)) + b


def _map_str(d: dict[str, str]) -> bytes:
    body = b"".join(_str(k) + _str(v) for k, v in d.items())
    return struct.pack("<I", len(body)) + body


def _record(op: int, content: bytes) -> bytes:
    return struct.pack("<BQ", op, len(content)) + content


def message_dtype(n_fields: int) -> np.dtype:
    """A message record of a float64-only CDR payload, as one packed numpy record."""
    return np.dtype([("op", "u1"), ("len", "<u8"), ("channel", "<u2"), ("sequence", "<u4"), ("log_time", "<u8"),
                     ("publish_time", "<u8"), ("cdr", "u1", (4,)), ("data", "<f8", (n_fields,))])


class McapFile:
    def __init__(self, stream, chunk_size: int = 256 * 1024):
        import zstandard

        self.f = stream
        self.chunk_size = chunk_size
        self.zstd = zstandard.ZstdCompressor(level=ZSTD_LEVEL)
        self.pos = 0
        self.crc = 0
        self.schemas: list[bytes] = []  # schema records, for the summary
        self.channels: list[bytes] = []
        self.chunk_indexes: list[bytes] = []
        self.attachment_indexes: list[bytes] = []
        self.metadata_indexes: list[bytes] = []
        self.counts: dict[int, int] = {}
        self.message_count = 0
        self.t_min, self.t_max = None, None
        self._reset_chunk()
        self._dtypes: dict[int, np.dtype] = {}

    # --- low level -----------------------------------------------------------------

    def _write(self, data: bytes) -> None:
        self.f.write(data)
        self.crc = crc32(data, self.crc)
        self.pos += len(data)

    def _reset_chunk(self) -> None:
        self.buf = bytearray()
        self.index: dict[int, list[np.ndarray]] = {}
        self.c_min, self.c_max = None, None

    def _times(self, t_min: int, t_max: int) -> None:
        self.c_min = t_min if self.c_min is None else min(self.c_min, t_min)
        self.c_max = t_max if self.c_max is None else max(self.c_max, t_max)
        self.t_min = t_min if self.t_min is None else min(self.t_min, t_min)
        self.t_max = t_max if self.t_max is None else max(self.t_max, t_max)

    # --- the writer interface ---------------------------------------------------------

    def start(self, profile: str, library: str) -> None:
        self._write(MAGIC)
        self._write(_record(OP_HEADER, _str(profile) + _str(library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self.schemas) + 1
        rec = _record(OP_SCHEMA, struct.pack("<H", sid) + _str(name) + _str(encoding) + struct.pack("<I", len(data)) + data)
        self.schemas.append(rec)
        self._write(rec)
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int, fields: int | None = None) -> int:
        cid = len(self.channels) + 1
        rec = _record(OP_CHANNEL, struct.pack("<HH", cid, schema_id) + _str(topic) + _str(message_encoding)
                      + _map_str({}))
        self.channels.append(rec)
        self._write(rec)
        self.counts[cid] = 0
        if fields is not None:
            self._dtypes[cid] = message_dtype(fields)
        return cid

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        rec = _record(OP_METADATA, _str(name) + _map_str(data))
        self.metadata_indexes.append(_record(OP_METADATA_INDEX, struct.pack("<QQ", self.pos, len(rec)) + _str(name)))
        self._write(rec)

    def add_attachment(self, log_time: int, create_time: int, name: str, media_type: str, data: bytes) -> None:
        body = struct.pack("<QQ", log_time, create_time) + _str(name) + _str(media_type) + struct.pack("<Q", len(data)) + data
        rec = _record(OP_ATTACHMENT, body + struct.pack("<I", crc32(body)))
        self.attachment_indexes.append(_record(OP_ATTACHMENT_INDEX, struct.pack("<QQQQQ", self.pos, len(rec), log_time,
                                                                               create_time, len(data))
                                               + _str(name) + _str(media_type)))
        self._write(rec)

    def row_records(self, channel_id: int, log_times: np.ndarray, rows: np.ndarray,
                    first_sequence: int) -> tuple[int, np.ndarray, np.ndarray]:
        """Message records of a float64-only channel, one per row, as CDR (header 00 01 00 00):
        (channel, log times, records as an (n, record size) byte array), for `add_records`."""
        n = len(rows)
        recs = np.empty(n, dtype=self._dtypes[channel_id])
        recs["op"] = OP_MESSAGE
        recs["len"] = recs.dtype.itemsize - 9
        recs["channel"] = channel_id
        recs["sequence"] = np.arange(first_sequence, first_sequence + n, dtype=np.uint32)
        recs["log_time"] = log_times
        recs["publish_time"] = log_times
        recs["cdr"] = (0, 1, 0, 0)
        recs["data"] = rows
        return channel_id, np.asarray(log_times, dtype=np.uint64), recs.view(np.uint8).reshape(n, -1)

    def add_rows(self, channel_id: int, log_times: np.ndarray, rows: np.ndarray, first_sequence: int) -> None:
        """Messages of a float64-only channel, one per row."""
        if len(rows):
            self.add_records([self.row_records(channel_id, log_times, rows, first_sequence)])

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0) -> None:
        self.add_records([(channel_id, np.array([log_time], dtype=np.uint64),
                           self.message_record(channel_id, log_time, data, publish_time, sequence))])

    @staticmethod
    def message_record(channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0) -> np.ndarray:
        """One message record of any payload, as a (1, size) byte array for `add_records`."""
        rec = _record(OP_MESSAGE, struct.pack("<HIQQ", channel_id, sequence, log_time, publish_time) + data)
        return np.frombuffer(rec, dtype=np.uint8).reshape(1, -1)

    def add_records(self, parts: list[tuple[int, np.ndarray, np.ndarray]]) -> None:
        """Records of several channels at once, written interleaved in log-time order (ties
        keep the order of ``parts``) and cut into chunks of at most ``chunk_size`` bytes at
        record boundaries. Each part is (channel, log times, records as (n, size) bytes);
        vectorised: one scatter per part, no Python per message."""
        parts = [p for p in parts if len(p[1])]
        if not parts:
            return
        times = np.concatenate([t for _, t, _ in parts])
        which = np.concatenate([np.full(len(t), i) for i, (_, t, _) in enumerate(parts)])
        sizes = np.concatenate([np.full(len(t), r.shape[1], dtype=np.int64) for _, t, r in parts])
        order = np.lexsort((which, times))  # by log time, then by part
        ends = np.cumsum(sizes[order])
        starts = ends - sizes[order]
        n0 = len(parts[0][1])
        if all(len(t) == n0 and np.array_equal(t, parts[0][1]) for _, t, _ in parts[1:]):
            # the usual block (every topic sampled at the same times): row k of each part in turn,
            # as one structured array whose fields are the parts' records
            row = np.dtype([(f"p{i}", np.uint8, (r.shape[1],)) for i, (_, _, r) in enumerate(parts)])
            rows = np.empty(n0, dtype=row)
            for i, (_, _, r) in enumerate(parts):
                rows[f"p{i}"] = r
            out = rows.view(np.uint8)
        else:
            dest = np.empty(len(times), dtype=np.int64)  # each record's place in the ordered block
            dest[order] = starts
            out = np.empty(int(ends[-1]), dtype=np.uint8)
            first = 0
            for _, t, r in parts:
                d = dest[first:first + len(t)]
                out[d[:, None] + np.arange(r.shape[1])] = r
                first += len(t)
        cids = np.array([c for c, _, _ in parts])[which[order]]
        t_sorted = times[order]
        a, base = 0, 0
        while a < len(order):
            room = self.chunk_size - len(self.buf)
            b = int(np.searchsorted(ends, base + room, side="right"))
            if b <= a:  # the next record does not fit: close the chunk, or give it a chunk of its own
                if self.buf:
                    self.flush()
                    continue
                b = a + 1
            offset = len(self.buf) - base
            self.buf += out[base:int(ends[b - 1])].tobytes()
            for cid in np.unique(cids[a:b]):
                mine = np.flatnonzero(cids[a:b] == cid) + a
                self.index.setdefault(int(cid), []).append(
                    np.column_stack([t_sorted[mine], (starts[mine] + offset).astype(np.uint64)]))
                self.counts[int(cid)] += len(mine)
            self.message_count += b - a
            self._times(int(t_sorted[a]), int(t_sorted[b - 1]))
            base = int(ends[b - 1])
            a = b
            if len(self.buf) >= self.chunk_size:
                self.flush()

    def flush(self) -> None:
        """Close the open chunk: chunk record, then its message indexes."""
        if not self.buf:
            return
        records = bytes(self.buf)
        compressed = self.zstd.compress(records)
        chunk_start = self.pos
        content = (struct.pack("<QQQI", self.c_min, self.c_max, len(records), crc32(records)) + _str("zstd")
                   + struct.pack("<Q", len(compressed)) + compressed)
        self._write(_record(OP_CHUNK, content))
        chunk_length = self.pos - chunk_start
        index_start = self.pos
        offsets = {}
        for cid, parts in self.index.items():
            entries = np.concatenate(parts)
            entries = entries[np.argsort(entries[:, 0], kind="stable")]  # by log time
            offsets[cid] = self.pos
            body = entries.astype("<u8").tobytes()
            self._write(_record(OP_MESSAGE_INDEX, struct.pack("<HI", cid, len(body)) + body))
        index_map = b"".join(struct.pack("<HQ", cid, off) for cid, off in offsets.items())
        self.chunk_indexes.append(_record(OP_CHUNK_INDEX, struct.pack("<QQQQ", self.c_min, self.c_max, chunk_start,
                                                                       chunk_length)
                                          + struct.pack("<I", len(index_map)) + index_map
                                          + struct.pack("<Q", self.pos - index_start) + _str("zstd")
                                          + struct.pack("<QQ", len(compressed), len(records))))
        self._reset_chunk()
        self.f.flush()

    def finish(self) -> None:
        self.flush()
        self._write(_record(OP_DATA_END, struct.pack("<I", self.crc)))
        summary_start = self.pos
        self.crc = 0  # the footer's CRC covers the summary section
        groups = []
        for op, recs in ((OP_SCHEMA, self.schemas), (OP_CHANNEL, self.channels)):
            start = self.pos
            for r in recs:
                self._write(r)
            if recs:
                groups.append((op, start, self.pos - start))
        counts = b"".join(struct.pack("<HQ", cid, n) for cid, n in self.counts.items())
        stats = struct.pack("<QHIIIIQQ", self.message_count, len(self.schemas), len(self.channels),
                            len(self.attachment_indexes), len(self.metadata_indexes), len(self.chunk_indexes),
                            self.t_min or 0, self.t_max or 0) + struct.pack("<I", len(counts)) + counts
        for op, recs in ((OP_STATISTICS, [_record(OP_STATISTICS, stats)]), (OP_CHUNK_INDEX, self.chunk_indexes),
                         (OP_ATTACHMENT_INDEX, self.attachment_indexes), (OP_METADATA_INDEX, self.metadata_indexes)):
            start = self.pos
            for r in recs:
                self._write(r)
            if recs:
                groups.append((op, start, self.pos - start))
        summary_offset_start = self.pos
        for op, start, length in groups:
            self._write(_record(OP_SUMMARY_OFFSET, struct.pack("<BQQ", op, start, length)))
        footer_head = struct.pack("<BQQQ", OP_FOOTER, 8 + 8 + 4, summary_start, summary_offset_start)
        self.crc = crc32(footer_head, self.crc)
        self.f.write(footer_head + struct.pack("<I", self.crc) + MAGIC)
        self.f.flush()

"""`pneumactl log recover`: rewrite what a damaged or truncated log still holds into a
complete, indexed MCAP file (the mcap Python library has no recover; Foxglove and
PlotJuggler need a finished file).

Every message of every intact chunk is copied, in order, with its schema and
channel; metadata and attachments are kept; a `pneumactl.recovered` metadata
record says what was lost.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import BadInputFile
from . import reader, schemas


class _Collect(reader._Reader):
    """The reader, keeping each message's raw bytes instead of decoding it."""

    def __init__(self, path: Path, sink):
        super().__init__(path, fast=False)
        self.sink = sink

    def _message(self, data, start, end):
        import struct

        cid, seq, log_time, publish_time = struct.unpack_from("<HIQQ", data, start)
        ch = self.channels.get(cid)
        if ch is not None:
            self.sink(ch, seq, log_time, publish_time, bytes(data[start + 22:end]))

    def _assemble(self, size, readable):
        return None


def recover(src: str | Path, dst: str | Path) -> dict:
    from .mcap_file import McapFile

    src, dst = Path(src), Path(dst)
    if not src.is_file():
        raise BadInputFile(f"{src}: no such file")
    if dst.resolve() == src.resolve():
        raise BadInputFile(f"{dst}: the recovered file must not overwrite the damaged one")
    out = dst.open("wb")
    writer = McapFile(out)  # the run-log writer: zstd chunks, chunk and data CRCs, a full summary
    writer.start(profile="ros2", library="pneumactl log recover")
    schema_ids: dict[tuple, int] = {}
    channel_ids: dict[int, int] = {}
    count = [0]
    last_time = [0]
    events_channel = [None]

    def sink(ch, seq, log_time, publish_time, data):
        if ch.id not in channel_ids:
            key = (ch.schema_name, ch.schema_encoding, ch.schema_data)
            if key not in schema_ids:
                schema_ids[key] = writer.register_schema(ch.schema_name, ch.schema_encoding, ch.schema_data)
            channel_ids[ch.id] = writer.register_channel(ch.topic, ch.encoding, schema_ids[key])
        if ch.topic == schemas.EVENTS_TOPIC:
            events_channel[0] = channel_ids[ch.id]
        writer.add_message(channel_ids[ch.id], log_time, data, publish_time, seq)
        count[0] += 1
        last_time[0] = max(last_time[0], log_time)

    r = _Collect(src, sink)
    try:
        r.read()
    except BadInputFile:
        out.close()
        dst.unlink(missing_ok=True)
        raise
    for name, meta in r.metadata.items():
        writer.add_metadata(name, meta)
    for name, data in r.attachments.items():
        writer.add_attachment(0, 0, name, "application/toml" if name.endswith(".toml") else "application/octet-stream",
                              data)
    summary = {"source": str(src), "messages": count[0], "chunks_read": r.chunks_read, "chunks_lost": r.chunks_lost,
               "messages_lost": r.messages_lost, "complete_source": r.complete,
               "issues": [i.to_json() for i in r.issues]}
    summary["lossless"] = r.complete and not r.issues
    if count[0] == 0:
        out.close()
        dst.unlink(missing_ok=True)
        why = "; ".join(i.message for i in r.issues[:3]) or "no messages"
        raise BadInputFile(f"{src}: nothing recoverable ({r.chunks_lost} chunk(s) lost): {why}")
    if not summary["lossless"]:  # said in the log itself, where any MCAP viewer shows it
        if events_channel[0] is None:
            log_schema = writer.register_schema("foxglove.Log", "jsonschema",
                                                json.dumps(schemas.FOXGLOVE_LOG_SCHEMA).encode())
            events_channel[0] = writer.register_channel(schemas.EVENTS_TOPIC, "json", log_schema)
        what = "; ".join(i.message for i in r.issues) or "the source ended without its summary"
        writer.add_message(events_channel[0], last_time[0],
                           schemas.log_event_json(last_time[0], schemas.WARNING, f"recovered with data lost: {what}"),
                           last_time[0])
    writer.add_metadata("pneumactl.recovered", {k: json.dumps(v) if not isinstance(v, str) else v
                                                for k, v in summary.items()})
    writer.finish()
    out.close()
    return summary

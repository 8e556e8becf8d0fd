"""Message schemas of the run log (docs/log-format.md).

Sample channels use the ros2msg encoding with CDR payloads of float64 fields
only: Foxglove and PlotJuggler open them without plugins, and every message of
a channel has the same size (a 4-byte CDR header and 8 bytes per field), so a
reader can view a chunk's records as a numpy array.  Events use foxglove.Log
in JSON: they are rare and human-readable.
"""

from __future__ import annotations

import json

import numpy as np

CDR_LE_HEADER = b"\x00\x01\x00\x00"  # CDR, little-endian, no options
MESSAGE_ENCODING = "cdr"
SCHEMA_ENCODING = "ros2msg"
PROFILE = "ros2"

STATE_TOPIC = "/rig/state"
REFERENCE_TOPIC = "/controller/reference"
COMMAND_TOPIC = "/controller/command"
ESTIMATE_TOPIC = "/controller/estimate"
TRUTH_TOPIC = "/sim/truth"
TIMING_TOPIC = "/loop/timing"
EVENTS_TOPIC = "/events"

RUN_METADATA = "pneumactl.run"
RUN_END_METADATA = "pneumactl.run_end"

# foxglove.Log levels
DEBUG, INFO, WARNING, ERROR, FATAL = 1, 2, 3, 4, 5

FOXGLOVE_LOG_SCHEMA = {
    "title": "foxglove.Log",
    "type": "object",
    "properties": {
        "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
        "level": {"type": "integer", "description": "1 DEBUG, 2 INFO, 3 WARNING, 4 ERROR, 5 FATAL"},
        "message": {"type": "string"},
        "name": {"type": "string"},
        "file": {"type": "string"},
        "line": {"type": "integer"},
    },
}


def ros2msg_text(fields: tuple[str, ...]) -> str:
    """The ros2msg definition of a channel of float64 fields."""
    return "\n".join(f"float64 {f}" for f in fields) + "\n"


def schema_name(topic: str, variant: str) -> str:
    """A ROS-style type name, e.g. ("/controller/estimate", "mrac") -> pneumactl_msgs/msg/MracControllerEstimate."""
    parts = [p for p in topic.strip("/").split("/") if p]
    camel = "".join(w.capitalize() for p in parts for w in p.split("_"))
    prefix = "".join(w.capitalize() for w in variant.replace("-", "_").split("_")) if variant else ""
    return f"pneumactl_msgs/msg/{prefix}{camel}"


def decode_payload(data: bytes, n_fields: int) -> np.ndarray:
    if len(data) != 4 + 8 * n_fields or data[:2] != CDR_LE_HEADER[:2]:
        raise ValueError(f"not a {n_fields}-field little-endian CDR float64 record")
    return np.frombuffer(data, dtype="<f8", offset=4, count=n_fields)


def fields_from_ros2msg(text: str) -> tuple[str, ...] | None:
    """The field names of a float64-only ros2msg schema, or None if it has any other type."""
    names = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) != 2 or parts[0] != "float64":
            return None
        names.append(parts[1])
    return tuple(names)


def log_event_json(t_ns: int, level: int, message: str, name: str = "pneumactl") -> bytes:
    return json.dumps({"timestamp": {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000},
                       "level": level, "message": message, "name": name, "file": "", "line": 0}).encode()

"""The live run's log writer child (log/process_writer.py) never loses what it received: a
frame cut short by the run process dying mid-write ends it with the file closed and indexed
(run_finished = false), and a full disk is its exit code 74 with one line saying so."""

import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np

from pneumactl.log import schemas
from pneumactl.log.process_writer import _FRAME, READY
from pneumactl.log.reader import read_log

REPO = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": str(REPO)}


def _frame(item) -> bytes:
    data = pickle.dumps(item, protocol=pickle.HIGHEST_PROTOCOL)
    return _FRAME.pack(len(data)) + data


def _child():
    return subprocess.Popen([sys.executable, "-m", "pneumactl.log.process_writer"], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=ENV)


def _start(path: Path) -> list[bytes]:
    fields = ("t_s", "x_m")
    rows = np.column_stack([np.arange(100) * 1e-3, np.linspace(0, 0.01, 100)])
    return [_frame(("open", str(path), {"controller": "mrac"}, {}, 1_700_000_000_000_000_000)),
            _frame(("channel", schemas.STATE_TOPIC, fields, "")),
            _frame(("block", {schemas.STATE_TOPIC: rows})),
            _frame(("event", 0.05, schemas.INFO, "half way")),
            _frame(("flush",))]


def test_a_frame_cut_short_ends_the_writer_with_the_file_closed_and_indexed(tmp_path):
    path = tmp_path / "cut.mcap"
    proc = _child()
    last = _frame(("block", {schemas.STATE_TOPIC: np.zeros((100, 2))}))
    out, err = proc.communicate(b"".join(_start(path)) + last[: len(last) // 2], timeout=60)
    assert proc.returncode == 0, err
    assert out == READY
    run = read_log(path)
    assert run.complete and not run.issues  # a finished, indexed file: summary and footer written
    assert len(run.channels[schemas.STATE_TOPIC].rows) == 100  # every row it received whole
    end = run.metadata[schemas.RUN_END_METADATA]
    assert end["run_finished"] == "False" and "run process died" in end["reason"]
    # the Log panel of a viewer says why the log ends, at the last time the run reached
    assert [e["message"] for e in run.events] == ["half way", "the run process died; log closed by its writer"]
    assert run.events[-1]["level"] == schemas.FATAL


def test_a_garbled_frame_is_the_end_of_the_stream_too(tmp_path):
    path = tmp_path / "garbled.mcap"
    proc = _child()
    bad = _FRAME.pack(8) + b"\x80\x05notapickle"[:8]
    out, err = proc.communicate(b"".join(_start(path)) + bad, timeout=60)
    assert proc.returncode == 0, err
    run = read_log(path)
    assert run.complete and run.metadata[schemas.RUN_END_METADATA]["run_finished"] == "False"


def test_a_full_disk_is_exit_74_with_one_line(tmp_path):
    full = Path("/dev/full")  # every write fails with ENOSPC
    if not full.exists():
        import pytest

        pytest.skip("no /dev/full here")
    proc = _child()
    out, err = proc.communicate(b"".join(_start(full)), timeout=60)
    assert proc.returncode == 74
    lines = err.decode().strip().splitlines()
    assert lines == [f"disk full: {full}: No space left on device"]
    assert out == b""  # never said it was open


def test_events_carry_increasing_sequence_numbers(tmp_path):
    """A viewer (Foxglove's Log panel) orders and de-duplicates events by their sequence."""
    from mcap.reader import make_reader

    path = tmp_path / "seq.mcap"
    frames = _start(path)[:3] + [_frame(("event", 0.01 * k, schemas.INFO, f"e{k}")) for k in range(5)]
    frames.append(_frame(("end", {"exit_status": "success", "reason": "completed"})))
    proc = _child()
    proc.communicate(b"".join(frames), timeout=60)
    assert proc.returncode == 0
    with path.open("rb") as f:
        seq = [m.sequence for _, ch, m in make_reader(f).iter_messages() if ch.topic == schemas.EVENTS_TOPIC]
    assert seq == [1, 2, 3, 4, 5]

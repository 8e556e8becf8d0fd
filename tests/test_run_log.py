"""The run-log contract (docs/log-format.md): a simulated run's log reads back with the
plain mcap library and matches the run's arrays exactly."""

import json

import numpy as np
import pytest
from mcap.reader import make_reader

from pneumactl.log import schemas
from pneumactl.sim.run import run_simulation
from pneumactl.sim.scenario import load_scenario


@pytest.fixture(scope="module")
def logged_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("log") / "run.mcap"
    outcome = run_simulation(load_scenario("payload-step-60mm", ["scenario.duration_s=12"]), None, path)
    return outcome, path


def _read(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = {}
        for schema, channel, message in reader.iter_messages():
            messages.setdefault(channel.topic, []).append((schema, message))
        f.seek(0)
        metadata = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
        f.seek(0)
        attachments = {a.name: a for a in make_reader(f).iter_attachments()}
    return summary, messages, metadata, attachments


def test_every_channel_reads_back_exactly(logged_run):
    outcome, path = logged_run
    _, messages, _, _ = _read(path)
    res = outcome.result
    for topic, fields in res.channels.items():
        schema, _ = messages[topic][0]
        assert schema.encoding == "ros2msg"
        assert schemas.fields_from_ros2msg(schema.data.decode()) == fields
        rows = np.array([schemas.decode_payload(m.data, len(fields)) for _, m in messages[topic]])
        assert np.array_equal(rows, res.data[topic]), topic
        seqs = [m.sequence for _, m in messages[topic]]
        assert seqs == list(range(len(seqs)))


def test_contract_fields_are_present(logged_run):
    outcome, _ = logged_run
    ch = outcome.result.channels
    for f in ("t_s", "x_m", "xdot_m_s", "xddot_m_s2", "p_a_pa", "p_b_pa", "f_a_n"):
        assert f in ch[schemas.STATE_TOPIC]
    for f in ("x_d_m", "xdot_d_m_s", "xddot_d_m_s2", "f_d_n"):
        assert f in ch[schemas.REFERENCE_TOPIC]
    for f in ("u_v", "a_v_m2", "mdot_a_kg_s", "mdot_b_kg_s"):
        assert f in ch[schemas.COMMAND_TOPIC]
    for f in ("f_v_hat_n_s_m", "f_cpos_hat_n", "f_cneg_hat_n", "s_n"):
        assert f in ch[schemas.ESTIMATE_TOPIC]
    assert all(fields[0] == "t_s" for fields in ch.values())


def test_metadata_attachments_events_and_chunks(logged_run):
    outcome, path = logged_run
    summary, messages, metadata, attachments = _read(path)
    run = metadata[schemas.RUN_METADATA]
    for key in ("controller", "rig", "scenario", "driver", "pneumactl_version", "start_time", "control_rate_hz",
                "seed", "parameters"):
        assert key in run
    assert run["controller"] == "mrac" and run["driver"] == "sim" and run["seed"] == "1"
    params = json.loads(run["parameters"])
    assert params["controller"]["kp"] == 400.0
    end = metadata[schemas.RUN_END_METADATA]
    assert end["exit_status"] == "success" and end["samples"] == "12000" and end["late_cycles"] == "0"
    assert set(attachments) == {"rig.toml", "scenario.toml"}
    assert b"duration_s = 12" in attachments["scenario.toml"].data  # the recipe as used, after overrides
    events = [json.loads(m.data) for _, m in messages[schemas.EVENTS_TOPIC]]
    assert any("payload changed to 1.11 kg" in e["message"] for e in events)
    assert messages[schemas.EVENTS_TOPIC][0][0].name == "foxglove.Log"
    # chunked (closed when full: an offline run is far faster than a second of wall time a chunk), compressed
    from pneumactl.log.writer import CHUNK_SIZE_BYTES

    chunks = summary.chunk_indexes
    assert len(chunks) >= 3 and all(c.compression == "zstd" for c in chunks)
    assert all(c.uncompressed_size <= CHUNK_SIZE_BYTES for c in chunks)
    assert max(c.uncompressed_size for c in chunks) > CHUNK_SIZE_BYTES // 2  # (not one per block any more)


def test_fixed_size_records_allow_bulk_reading(logged_run):
    outcome, path = logged_run
    _, messages, _, _ = _read(path)
    sizes = {len(m.data) for _, m in messages[schemas.STATE_TOPIC]}
    assert sizes == {4 + 8 * len(outcome.result.channels[schemas.STATE_TOPIC])}


def test_the_mcap_library_validates_every_crc(logged_run):
    """Chunk, data-section and summary CRCs, and the attachment CRCs, as the mcap library checks them."""
    from mcap.stream_reader import StreamReader

    _, path = logged_run
    with open(path, "rb") as f:
        records = list(StreamReader(f, validate_crcs=True).records)
    kinds = {type(r).__name__ for r in records}
    assert {"Header", "Schema", "Channel", "Message", "Metadata", "Attachment", "DataEnd", "Statistics",
            "ChunkIndex", "SummaryOffset", "Footer"} <= kinds


def test_a_chunk_holding_several_blocks_of_a_channel_reads_back_exactly(tmp_path):
    """A writer handing over one topic at a time puts several blocks of each channel into one chunk:
    the reader views each block as a run of evenly spaced records and gets every row, in order."""
    from pneumactl.log.reader import read_log
    from pneumactl.log.writer import RunLogWriter

    path = tmp_path / "blocks.mcap"
    w = RunLogWriter(path, {"controller": "x", "rig": "none", "scenario": "blocks", "driver": "test"}, start_time_ns=0)
    fields = {schemas.STATE_TOPIC: ("t_s", "x_m", "p_a_pa"), schemas.REFERENCE_TOPIC: ("t_s", "x_d_m")}
    for topic, f in fields.items():
        w.add_channel(topic, f, "")
    rng = np.random.default_rng(0)
    written = {t: [] for t in fields}
    for k in range(6):
        t = np.arange(k * 500, (k + 1) * 500) / 1000.0
        for topic, f in fields.items():
            rows = np.column_stack([t, rng.normal(size=(len(t), len(f) - 1))])
            w.append(topic, rows)
            written[topic].append(rows)
    w.close({"exit_status": "success", "reason": "test", "samples": 3000, "late_cycles": 0})
    with open(path, "rb") as f:
        assert len(make_reader(f).get_summary().chunk_indexes) == 1  # six blocks of each channel in it
    log = read_log(path)
    for topic in fields:
        assert log.channels[topic].fast and np.array_equal(log.channels[topic].rows, np.vstack(written[topic]))
    part = read_log(path, columns={schemas.STATE_TOPIC: ("x_m", "p_a_pa")})  # adjacent fields, one copy
    assert np.array_equal(part.channels[schemas.STATE_TOPIC].rows, np.vstack(written[schemas.STATE_TOPIC])[:, 1:])


@pytest.mark.parametrize("log_times", [True, False])
def test_rows_written_out_of_time_order_read_back_in_time_order(tmp_path, log_times):
    """The mcap format lets a writer append blocks (and chunks) in any order: the reader returns each
    channel in time order, by its log times, or by its `t_s` when no log times are kept (a report's read)."""
    from pneumactl.log.reader import read_log
    from pneumactl.log.writer import RunLogWriter

    path = tmp_path / "shuffled.mcap"
    w = RunLogWriter(path, {"controller": "x", "rig": "none", "scenario": "shuffled", "driver": "test"},
                     start_time_ns=0, chunk_size=16 * 1024)
    fields = ("t_s", "x_m")
    w.add_channel(schemas.STATE_TOPIC, fields, "")
    rng = np.random.default_rng(1)
    blocks = [np.column_stack([np.arange(k * 400, (k + 1) * 400) / 1000.0, rng.normal(size=400)]) for k in range(5)]
    for k in (3, 0, 4, 1, 2):
        w.append(schemas.STATE_TOPIC, blocks[k])
    w.close({"exit_status": "success", "reason": "test", "samples": 2000, "late_cycles": 0})
    log = read_log(path, columns={schemas.STATE_TOPIC: fields}, log_times=log_times)
    assert np.array_equal(log.channels[schemas.STATE_TOPIC].rows, np.vstack(blocks))

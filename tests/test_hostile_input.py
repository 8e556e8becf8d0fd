"""Each case a new user or a hostile input met (issue 12): the exit code and the one line the
user sees, never `internal error`, never a traceback, never data silently lost or overwritten."""

import io
import json
import pickle
import struct
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

from pneumactl.log import schemas

SAMPLES = REPO / "sample_logs"
SLT16 = (REPO / "recipes/rigs/festo-slt16.toml").read_text()
SHORT = ["--set", "scenario.duration_s=0.2"]


def one_error_line(result, code: int, *words: str) -> str:
    """The command ended with ``code`` and said so in one line on stderr, naming ``words``."""
    assert result.exit_code == code, result.output
    lines = [line for line in result.stderr.splitlines() if line.startswith("pneumactl: error:")]
    assert len(lines) == 1, result.stderr
    assert "internal error" not in lines[0] and "Traceback" not in result.output
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def rig_variant(tmp_path, old: str, new: str, name="variant.toml") -> Path:
    assert old in SLT16
    path = tmp_path / name
    path.write_text(SLT16.replace(old, new, 1))
    return path


# --- internal errors where a clear answer belongs ------------------------------------------


def test_an_interlock_on_the_first_cycle_is_a_fault_and_its_log_reads(runner, app, tmp_path):
    rig = rig_variant(tmp_path, "p_max_bar = 8.0", "p_max_bar = 1.0")  # atmosphere alone is above it
    log = tmp_path / "first.mcap"
    run = runner.invoke(app, ["run", "mrac", "--rig", str(rig), "--duration", "0.5", "-o", str(log)])
    one_error_line(run, 1, "interlock", "pressure", "outputs were put safe")
    result = runner.invoke(app, ["analyze", str(log), "--json"])
    assert result.exit_code == 0, result.output  # a complete log of a run that failed at once
    rep = json.loads(result.stdout)
    assert rep["general"]["exit_status"] == "fail" and rep["general"]["samples"] == 0
    assert any("too few" in n for n in rep["chapter2"]["notes"])


@pytest.mark.parametrize("cut", [0.01, 0.10, 0.5])
def test_analyze_of_a_cut_log_reports_what_it_holds(runner, app, tmp_path, cut):
    data = (SAMPLES / "mrac-step-20mm.mcap").read_bytes()
    broken = tmp_path / "cut.mcap"
    broken.write_bytes(data[:int(len(data) * cut)])
    result = runner.invoke(app, ["analyze", str(broken)])
    assert result.exit_code == 3, result.output
    assert "internal error" not in result.output and "is partial" in result.stderr


@pytest.mark.parametrize("damage", ["last byte", "summary", "200 bytes"])
def test_a_damaged_log_never_reads_as_complete(runner, app, tmp_path, damage):
    data = bytearray((SAMPLES / "mrac-step-20mm.mcap").read_bytes())
    if damage == "last byte":
        data = data[:-1]
    elif damage == "summary":
        footer = len(data) - 8 - 29  # magic 8 bytes, footer record 29: opcode, length, summary start ...
        summary_start = struct.unpack_from("<Q", data, footer + 9)[0]
        data[summary_start + 40] ^= 0xFF
    else:
        rng = np.random.default_rng(7)
        for i in rng.choice(len(data), 200, replace=False):
            data[i] ^= int(rng.integers(1, 256))
    broken = tmp_path / "damaged.mcap"
    broken.write_bytes(bytes(data))
    result = runner.invoke(app, ["analyze", str(broken), "--json"])
    assert result.exit_code in (3, 65), result.output
    assert "internal error" not in result.output
    if result.exit_code == 3:
        assert json.loads(result.stdout)["general"]["complete"] is False


def test_a_flipped_definition_is_read_from_the_summary(runner, app, tmp_path):
    """A damaged record before the first chunk: the reader goes on at the next intact chunk
    and takes the schemas and channels from the (intact) summary, so the run still reads."""
    data = bytearray((SAMPLES / "mrac-step-20mm.mcap").read_bytes())
    with open(SAMPLES / "mrac-step-20mm.mcap", "rb") as f:
        first_chunk = make_reader(f).get_summary().chunk_indexes[0].chunk_start_offset
    data[first_chunk - 20] ^= 0xFF  # inside the last definition before the first chunk
    data[first_chunk - 30] ^= 0xFF
    broken = tmp_path / "flipped.mcap"
    broken.write_bytes(bytes(data))
    result = runner.invoke(app, ["analyze", str(broken), "--json"])
    assert result.exit_code == 3, result.output
    g = json.loads(result.stdout)["general"]
    assert g["complete"] is False and g["samples"] == 6000 and g["issues"]


def test_output_paths(runner, app, tmp_path):
    folder = tmp_path / "logs"
    folder.mkdir()
    into_folder = runner.invoke(app, ["sim", "force-smc", *SHORT, "-o", str(folder), "--json"])
    assert into_folder.exit_code == 0, into_folder.output
    log = Path(json.loads(into_folder.stdout)["log"])
    assert log.parent == folder and log.name.endswith("-force-smc-force-20hz.mcap") and log.stat().st_size > 0
    nowhere = tmp_path / "not-a-folder"
    nowhere.write_text("a file")
    for cmd in (["sim", "force-smc", *SHORT], ["run", "mrac", "--duration", "0.1"]):
        result = runner.invoke(app, [*cmd, "-o", str(nowhere / "x.mcap")])
        one_error_line(result, 2, str(nowhere))


def test_plot_of_an_mrac_and_a_force_run(runner, app, tmp_path):
    png = tmp_path / "both.png"
    result = runner.invoke(app, ["analyze", str(SAMPLES / "mrac-step-20mm.mcap"),
                                 str(SAMPLES / "force-smc-force-20hz.mcap"), "--plot", str(png)])
    assert result.exit_code == 0, result.output
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    as_folder = runner.invoke(app, ["analyze", str(SAMPLES / "mrac-step-20mm.mcap"), "--plot", str(tmp_path)])
    one_error_line(as_folder, 2, "--plot", "folder")


@pytest.mark.parametrize("old, new, key", [
    ("bore_mm = 16", "bore_mm = 1e300", "cylinder.bore_mm"),
    ("bore_mm = 16", "bore_m = 16", "cylinder.bore_m"),
    ("control_rate_hz = 1000", "control_rate_hz = 1e9", "rig.control_rate_hz"),
    ("value_high_mm = 50", "value_high_mm = -50", "sensors.position.value_high"),
    ("supply_pressure_barg = 6", "supply_pressure_barg = 1e308", "air.supply_pressure_barg"),
])
def test_recipe_values_out_of_range_are_exit_65_naming_the_key(runner, app, tmp_path, old, new, key):
    rig = rig_variant(tmp_path, old, new)
    for cmd in (["rigs", "show", str(rig)], ["sim", "mrac", "--rig", str(rig), *SHORT, "-o", str(tmp_path / "x")]):
        one_error_line(runner.invoke(app, cmd), 65, key)
    assert not (tmp_path / "x").exists()  # nothing claimed for a run that never started


def test_a_reference_beyond_the_travel_is_refused(runner, app, tmp_path):
    for cmd in ("sim", "run"):
        result = runner.invoke(app, [cmd, "mrac", "--set", "reference.amplitude_mm=500", "-o", str(tmp_path / "a")])
        one_error_line(result, 2, "-500 ... 500 mm", "travel limits")
    assert not (tmp_path / "a").exists()


@pytest.mark.parametrize("args, words", [
    (["design", "hop", "--thop", "1e-300", "--tair", "1e-301"], ["T_hop"]),
    (["design", "impedance", "--psum", "nan"], ["--psum", "finite"]),
    (["design", "oscillator", "--pa0", "nan", "--xmax", "0.04"], ["--pa0", "finite"]),
    (["design", "oscillator", "--rig", "festo-slt16", "--pa0", "4e5", "--xmax", "0.01"], ["vertical", "horizontal"]),
    (["run", "mrac", "--duration", "nan"], ["--duration"]),
    (["run", "mrac", "--duration", "inf"], ["--duration"]),
])
def test_bad_option_values_are_usage_errors(runner, app, tmp_path, args, words):
    one_error_line(runner.invoke(app, [*args, "-o", str(tmp_path / "x.mcap")] if args[0] in ("run", "sim") else args),
                   2, *words)


def test_a_simulation_whose_report_would_not_fit_memory_is_refused_before_it_starts(runner, app, tmp_path):
    """`sim` streams its samples to the log and reads back only its report's columns (48 bytes a
    control sample for MRAC): 22 h at a 10 kHz control rate would need about 35 GiB."""
    rig = rig_variant(tmp_path, "control_rate_hz = 1000", "control_rate_hz = 10000")
    result = runner.invoke(app, ["sim", "mrac", "--rig", str(rig), "--set", "scenario.duration_s=80000",
                                 "-o", str(tmp_path / "x.mcap")])
    one_error_line(result, 2, "GiB", "scenario.duration")
    assert not (tmp_path / "x.mcap").exists()


@pytest.mark.parametrize("args, limit", [
    (["design", "hop", "--thop", "0.7", "--tair", "0.5"], "half stroke"),
    (["design", "hop", "--thop", "1e3", "--tair", "5e2"], "not a pressure"),
    (["design", "impedance", "--fd", "1000"], "above the supply"),
])
def test_infeasible_designs_exit_2_naming_the_limit_with_their_numbers(runner, app, args, limit):
    one_error_line(runner.invoke(app, args), 2, "cannot be built", limit)
    as_json = runner.invoke(app, [*args, "--json"])
    assert as_json.exit_code == 2
    data = json.loads(as_json.stdout)
    assert data["feasible"] is False and any(limit in w for w in data["warnings"])


@pytest.mark.parametrize("change, words", [
    (lambda d: d.assign(measured_flow_l_min=d["measured_flow_l_min"].astype(float).where(d.index != 3, np.inf)),
     ["line 5", "finite"]),
    (lambda d: d.assign(measured_flow_l_min=0.0), ["zero on every row"]),
    (lambda d: d.assign(voltage_v=7.0), ["different voltages"]),
    (lambda d: d.assign(measured_flow_l_min=d["measured_flow_l_min"] * 50), ["does not determine"]),
])
def test_valve_fit_on_tables_that_cannot_be_fitted(runner, app, tmp_path, change, words):
    import pandas as pd

    table = pd.read_csv(REPO / "recipes/valves/mpye-5-m5-010-b_table-2-2.csv", comment="#")
    path = tmp_path / "t.csv"
    change(table).to_csv(path, index=False)
    one_error_line(runner.invoke(app, ["valve", "fit", str(path)]), 65, *words)


def test_a_plant_leaving_its_physical_range_is_a_failed_run(runner, app, tmp_path):
    rig = rig_variant(tmp_path, "supply_pressure_barg = 6", "supply_pressure_barg = 600")
    rig.write_text(rig.read_text().replace("p_max_bar = 8.0", "p_max_bar = 700"))
    log = tmp_path / "p600.mcap"
    result = runner.invoke(app, ["sim", "mrac", "--rig", str(rig), "-o", str(log), "--json"])
    one_error_line(result, 1, "physical range", "beyond the stroke")
    s = json.loads(result.stdout)
    assert s["exit_status"] == "fail"
    rep = json.loads(runner.invoke(app, ["analyze", str(log), "--json"]).stdout)
    assert rep["general"]["exit_status"] == "fail" and "physical range" in rep["general"]["reason"]
    assert rep["general"]["duration_s"] < 1.0  # the log ends where the plant left its range


# --- data a user can lose or misread ------------------------------------------------------


def test_recover_of_a_badly_damaged_log_says_nothing_recoverable(runner, app, tmp_path):
    data = bytearray((SAMPLES / "mrac-step-20mm.mcap").read_bytes())
    with open(SAMPLES / "mrac-step-20mm.mcap", "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    for c in chunks:  # one byte in every chunk: nothing intact
        data[c.chunk_start_offset + c.chunk_length // 2] ^= 0xFF
    data[60] ^= 0xFF  # and the run metadata
    broken, fixed = tmp_path / "broken.mcap", tmp_path / "fixed.mcap"
    broken.write_bytes(bytes(data))
    one_error_line(runner.invoke(app, ["log", "recover", str(broken), "-o", str(fixed)]), 65, "nothing recoverable")
    assert not fixed.exists()


def test_recover_of_a_lost_chunk_carries_the_loss(runner, app, tmp_path):
    data = bytearray((SAMPLES / "mrac-step-20mm.mcap").read_bytes())
    with open(SAMPLES / "mrac-step-20mm.mcap", "rb") as f:
        c = make_reader(f).get_summary().chunk_indexes[3]
    data[c.chunk_start_offset + c.chunk_length // 2] ^= 0xFF
    broken, fixed = tmp_path / "broken.mcap", tmp_path / "fixed.mcap"
    broken.write_bytes(bytes(data))
    result = runner.invoke(app, ["log", "recover", str(broken), "-o", str(fixed)])
    assert result.exit_code == 3 and "had lost data" in result.stderr
    with fixed.open("rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert meta["pneumactl.recovered"]["lossless"] == "false"
    assert json.loads(meta["pneumactl.recovered"]["chunks_lost"]) == 1
    rep = runner.invoke(app, ["analyze", str(fixed), "--json"])
    assert rep.exit_code == 3
    g = json.loads(rep.stdout)["general"]
    assert g["complete"] is False and any(i["kind"] == "recovered" for i in g["issues"])
    assert any("recovered with data lost" in e["message"] for e in g["events"])
    again = runner.invoke(app, ["log", "recover", str(broken), "-o", str(fixed)])
    one_error_line(again, 2, "exists", "--force")


def test_a_log_closed_by_its_writer_after_the_run_died_is_partial(runner, app, tmp_path):
    from pneumactl.log.process_writer import _FRAME, _serve

    log = tmp_path / "died.mcap"
    stream = io.BytesIO()
    for item in [("open", str(log), {"controller": "mrac", "rig": "festo-slt16", "scenario": "s", "driver": "sim"},
                  None, 0),
                 ("channel", schemas.STATE_TOPIC, ("t_s", "x_m"), ""),
                 ("block", {schemas.STATE_TOPIC: np.column_stack([np.arange(50) * 1e-3, np.zeros(50)])})]:
        data = pickle.dumps(item)
        stream.write(_FRAME.pack(len(data)) + data)
    stream.seek(0)
    _serve(stream)  # the run process is gone: no "end" ever comes
    result = runner.invoke(app, ["analyze", str(log), "--json"])
    assert result.exit_code == 3, result.output
    g = json.loads(result.stdout)["general"]
    assert g["complete"] is False and g["samples"] == 50 and g["late_cycles"] is None


def test_a_foreign_mcap_is_not_a_run_log(runner, app, tmp_path):
    from mcap.writer import Writer

    path = tmp_path / "foreign.mcap"
    with path.open("wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("x", "jsonschema", b"{}")
        cid = w.register_channel("/foo", "json", sid)
        for i in range(10):
            w.add_message(cid, log_time=i, data=json.dumps({"a": i}).encode(), publish_time=i)
        w.finish()
    one_error_line(runner.invoke(app, ["analyze", str(path)]), 65, "not a pneumactl run log")


def test_a_log_is_never_overwritten_without_force(runner, app, tmp_path):
    log = tmp_path / "run.mcap"
    assert runner.invoke(app, ["sim", "force-smc", *SHORT, "-o", str(log)]).exit_code == 0
    before = log.read_bytes()
    for cmd in (["sim", "force-smc", *SHORT], ["run", "mrac", "--duration", "0.1"]):
        one_error_line(runner.invoke(app, [*cmd, "-o", str(log)]), 2, "exists", "--force")
    assert log.read_bytes() == before
    assert runner.invoke(app, ["sim", "force-smc", *SHORT, "-o", str(log), "--force"]).exit_code == 0


def test_two_runs_in_the_same_second_get_two_names(tmp_path, monkeypatch):
    import datetime

    from pneumactl.log import paths

    monkeypatch.chdir(tmp_path)
    frozen = datetime.datetime(2026, 12, 14, 23, 59, 59)
    monkeypatch.setattr(paths, "default_name", lambda c, s, now=None: f"{frozen:%Y%m%d-%H%M%S}-{c}-{s}.mcap")
    first = paths.claim_log_path(None, "mrac", "step-60mm")
    second = paths.claim_log_path(None, "mrac", "step-60mm")
    assert first != second and first.exists() and second.exists()
    assert second.name == "20261214-235959-mrac-step-60mm-2.mcap"


def test_the_2_s_force_sample_gets_its_force_report(runner, app):
    rep = json.loads(runner.invoke(app, ["analyze", str(SAMPLES / "force-smc-force-1hz.mcap"), "--json"]).stdout)
    fr = rep["chapter2"]["force_tracking"]
    assert fr["frequency_hz"] == pytest.approx(1.0, rel=1e-3)  # the scenario's 1 Hz, from the crossings


# --- logs other tools read ----------------------------------------------------------------


def _records(path):
    with open(path, "rb") as f:
        return list(StreamReader(f, validate_crcs=True, emit_chunks=True).records)


@pytest.mark.parametrize("log", ["mrac-payload-step-60mm.mcap", "force-smc-force-20hz.mcap"])
def test_sample_logs_are_in_log_time_order_with_bounded_chunks(log):
    from pneumactl.log.writer import CHUNK_SIZE_BYTES

    with open(SAMPLES / log, "rb") as f:
        times = [m.log_time for _, _, m in make_reader(f).iter_messages(log_time_order=False)]
    assert len(times) > 1000 and all(b >= a for a, b in zip(times, times[1:]))
    recs = _records(SAMPLES / log)
    names = [type(r).__name__ for r in recs]
    chunks = [r for r in recs if type(r).__name__ == "Chunk"]
    assert max(c.uncompressed_size for c in chunks) <= CHUNK_SIZE_BYTES
    run_end = max(i for i, r in enumerate(recs) if type(r).__name__ == "Metadata" and r.name == schemas.RUN_END_METADATA)
    assert run_end > max(i for i, n in enumerate(names) if n == "Chunk")  # after the last chunk
    assert names[run_end + 1] == "DataEnd"


def test_a_live_run_log_is_in_log_time_order(runner, app, tmp_path):
    log = tmp_path / "live.mcap"
    result = runner.invoke(app, ["run", "mrac", "--duration", "0.5", "-o", str(log)])
    # a loaded machine (a fresh CI one compiling its kernels) may trip the late-cycle interlock (exit 1):
    # the log of that run must be in time order too
    assert result.exit_code in (0, 1), result.output
    with open(log, "rb") as f:
        msgs = [(c.topic, m.log_time) for _, c, m in make_reader(f).iter_messages(log_time_order=False)]
    times = [t for _, t in msgs]
    assert all(b >= a for a, b in zip(times, times[1:]))
    assert {topic for topic, _ in msgs} >= {schemas.STATE_TOPIC, schemas.TIMING_TOPIC, schemas.EVENTS_TOPIC}


def test_the_documented_plain_mcap_reading_works():
    """docs/log-format.md, 'Reading with the plain mcap library', as written there."""
    from mcap_ros2.decoder import DecoderFactory

    with open(SAMPLES / "mrac-step-20mm.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        xs = [decoded.x_m for _, _, _, decoded in reader.iter_decoded_messages(topics=["/rig/state"])]
        events = [json.loads(m.data)["message"] for _, _, m in reader.iter_messages(topics=["/events"])]
    assert len(xs) == 6000 and "simulation finished" in events
    text = (REPO / "docs/log-format.md").read_text()
    assert 'iter_decoded_messages(topics=["/rig/state"])' in text and "DecoderNotFoundError" in text


def test_the_live_status_line_says_absolute():
    from pneumactl.run.loop import status_line

    line = status_line({"t": 1.0, "x": 0.01, "x_d": 0.012, "p_a": 3e5, "p_b": 4e5, "period": 1e-3, "late": 0})
    assert line.count("bar abs") == 2 and "mm" in line and " s " in line


# --- ch. III / IV values no experiment can mean (issue 25) ------------------------------------

@pytest.mark.parametrize("controller, setting, words", [
    ("passive-force", "environment.wall_position_mm=1000", ["wall_position 1000 mm", "beyond the travel limits",
                                                              "never meet it"]),
    ("sigmoid-contact", "environment.wall_position_mm=-100", ["wall_position -100 mm", "never meet it"]),
    ("passive-force", "controller.f_d_n=1e6", ["controller.f_d = 1e+06 N", "can press with"]),
    ("impedance", "controller.k_n_m=0", ["controller.k = 0", "Eq. 52"]),
    ("impedance", "controller.p_sum_kpa=50", ["controller.p_sum = 50 kPa abs", "202.65"]),  # 2 x atmosphere
    ("hop-energetic", "controller.p_a0_kpa=50", ["controller.p_a0 = 50 kPa abs", "101.325 ... 701.325"]),
    ("hop-solenoid", "controller.p_a0_kpa=50", ["controller.p_a0 = 50 kPa abs"]),
])
def test_ch3_and_ch4_values_no_experiment_can_mean_are_usage_errors(runner, app, tmp_path, controller, setting, words):
    out = tmp_path / "n.mcap"
    result = runner.invoke(app, ["sim", controller, "--set", setting, *SHORT, "-o", str(out)])
    one_error_line(result, 2, *words)
    assert not out.exists()  # refused before the run: no empty log left behind


def test_a_hopping_run_that_never_hopped_says_so(runner, app, tmp_path):
    result = runner.invoke(app, ["sim", "hop-energetic", "--set", "scenario.duration_s=0.1", "-o",
                                 str(tmp_path / "h.mcap"), "--json"])
    assert result.exit_code == 0, result.output
    hop = json.loads(result.stdout)["hopping"]
    assert hop["count"] == 0 and hop["hops"] == [] and "never left the ground" in hop["note"]
    table = runner.invoke(app, ["analyze", str(tmp_path / "h.mcap")])
    assert "hopping: no hop: the foot never left the ground" in table.stdout


def test_a_chunk_whose_records_do_not_parse_under_an_intact_crc_costs_only_itself(runner, app, tmp_path):
    """A chunk whose CRC holds but whose last record claims to run past its end (a writer's bug,
    or a CRC of 0): the issue names that chunk, and every chunk after it is still read."""
    import zlib

    import zstandard

    from pneumactl.log.reader import read_log

    src = (SAMPLES / "mrac-step-20mm.mcap").read_bytes()
    p, chunks = 8, []
    while p + 9 < len(src) and src[p] != 15:  # up to the data end
        length = struct.unpack_from("<Q", src, p + 1)[0]
        if src[p] == 6:
            chunks.append((p, length))
        p += 9 + length
    at, length = chunks[1]
    start, end, size, _crc, comp_len = struct.unpack_from("<QQQII", src, at + 9)
    comp = src[at + 9 + 32:at + 9 + 32 + comp_len]
    n = struct.unpack_from("<Q", src, at + 9 + 32 + comp_len)[0]
    data_at = at + 9 + 32 + comp_len + 8
    assert comp == b"zstd"
    records = bytearray(zstandard.ZstdDecompressor().decompress(src[data_at:data_at + n], max_output_size=size))
    q = last = 0
    while q + 9 <= len(records):
        last, q = q, q + 9 + struct.unpack_from("<Q", records, q + 1)[0]
    struct.pack_into("<Q", records, last + 1, 10 ** 6)
    packed = zstandard.ZstdCompressor().compress(bytes(records))
    body = (struct.pack("<QQQII", start, end, len(records), zlib.crc32(records), comp_len) + comp
            + struct.pack("<Q", len(packed)) + packed)
    damaged = tmp_path / "inner.mcap"
    damaged.write_bytes(src[:at] + bytes([6]) + struct.pack("<Q", len(body)) + body + src[at + 9 + length:])

    whole, log = read_log(SAMPLES / "mrac-step-20mm.mcap"), read_log(damaged)
    assert log.chunks_read == whole.chunks_read == len(chunks)
    assert any(i.message.startswith(f"chunk at byte {at} is damaged") for i in log.issues)
    # the damaged chunk's messages came through its message index; only its last record is gone
    assert len(whole.channels[schemas.STATE_TOPIC].rows) - len(log.channels[schemas.STATE_TOPIC].rows) <= 1
    result = runner.invoke(app, ["analyze", str(damaged), "--json"])
    assert result.exit_code == 3

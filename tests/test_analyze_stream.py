"""`analyze` of a long log in passes over its chunks (analyze/stream.py): the same report as reading
it whole, on every sample log and with its blocks cut at every size; a damaged log read whole
instead; and memory that does not grow with the log's length."""

import json
import math
import shutil
import tracemalloc
from pathlib import Path

import pytest

from pneumactl.analyze import log_report, stream
from pneumactl.analyze.log_report import analyze, analyze_file, columns_for_run, to_json
from pneumactl.analyze.stream import stream_report
from pneumactl.log import schemas
from pneumactl.log.reader import read_log, read_metadata
from pneumactl.sim.run import run_simulation
from pneumactl.sim.scenario import load_scenario

SAMPLE_LOGS = sorted((Path(__file__).parent.parent / "sample_logs").glob("*.mcap"))
# summed over the whole run block by block (an rms; a frequency fit's normal equations), not by numpy
# over one array (pairwise; lstsq): the last bits differ
SUMMED = {"rms_error_m", "rms_error_pa", "x_rms_error_m", "z_force_rms_error_n", "z_force_taught_rms_n",
          "z_force_rms_error_ratio", "z_setpoint_rms_error_n", "amplitude_ratio", "phase_lag_deg", "amplitude_error_pct"}


def differences(a, b, path="") -> list[str]:
    """Where two reports (as JSON) differ: exactly, NaN equal to NaN, the SUMMED keys to 1e-9 (measured:
    1e-15 for an rms, 5e-13 for the amplitude error of a fit, a difference near zero)."""
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return [f"{path}: keys {sorted(set(a) ^ set(b))}"]
        return [d for k in a for d in differences(a[k], b[k], f"{path}/{k}")]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: {len(a)} against {len(b)} items"]
        return [d for i, (u, v) in enumerate(zip(a, b)) for d in differences(u, v, f"{path}[{i}]")]
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return []
    if path.rsplit("/", 1)[-1] in SUMMED and isinstance(a, float) and isinstance(b, float):
        return [] if math.isclose(a, b, rel_tol=1e-9) else [f"{path}: {a} against {b}"]
    return [] if a == b and type(a) is type(b) else [f"{path}: {a!r} against {b!r}"]


def as_json(report: dict) -> dict:
    return json.loads(to_json(report))


def columns(path) -> dict:
    return columns_for_run(read_metadata(path, schemas.RUN_METADATA))


@pytest.mark.parametrize("path", SAMPLE_LOGS, ids=lambda p: p.stem)
def test_the_streamed_report_is_the_whole_one(path, monkeypatch):
    cols = columns(path)
    whole = as_json(analyze(read_log(path, columns=cols)))
    for split in (None, 1, 997):  # blocks of a chunk, and cut so that every window meets a boundary
        monkeypatch.setattr(stream, "SPLIT_ROWS", split)
        assert differences(whole, as_json(stream_report(path, cols))) == [], split  # (every section streams)


def test_a_damaged_log_is_read_whole(tmp_path):
    """A bit flipped in a chunk (the summary intact) and a file cut short (no summary): the streamed
    path gives way to the whole read, which reports the damage."""
    src = next(p for p in SAMPLE_LOGS if p.stem == "mrac-payload-step-60mm")
    flipped, cut = tmp_path / "flipped.mcap", tmp_path / "cut.mcap"
    data = bytearray(src.read_bytes())
    data[len(data) // 3] ^= 0x10
    flipped.write_bytes(bytes(data))
    cut.write_bytes(src.read_bytes()[: len(data) * 2 // 3])
    for damaged in (flipped, cut):
        cols = columns(damaged) if damaged is flipped else log_report.NEEDED_COLUMNS
        whole = as_json(analyze(read_log(damaged, columns=cols)))
        assert not whole["general"]["complete"]
        assert differences(whole, as_json(analyze_file(damaged, cols, memory_bytes=0))) == []


def test_the_cli_streams_a_log_beyond_its_budget(runner, app, monkeypatch, tmp_path):
    src = next(p for p in SAMPLE_LOGS if p.stem == "hop-solenoid-hop-solenoid-case-1")
    path = tmp_path / src.name
    shutil.copy(src, path)
    whole = runner.invoke(app, ["analyze", str(path), "--json"])
    calls = []
    monkeypatch.setattr(log_report, "ANALYZE_MEMORY_BYTES", 0)
    monkeypatch.setattr(stream, "stream_report", lambda p, *args: calls.append(p) or stream_report(p, *args))
    streamed = runner.invoke(app, ["analyze", str(path), "--json"])
    assert calls == [path] and whole.exit_code == streamed.exit_code == 0
    assert differences(json.loads(whole.output), json.loads(streamed.output)) == []


def _peak_bytes(fn) -> int:
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_a_clipped_apex_is_flagged_alike_streamed_and_read_whole(tmp_path, monkeypatch):
    """The proportional hopper's housing sensor cut to a 60 mm top end (its apex is about 65 mm): the
    housing flies past it in every steady hop, and the streamed report flags the same hops (a flight's repeated top reading counted across
    blocks cut at every size) as the whole one."""
    from pneumactl.rig.recipe import load_rig

    rig = load_rig("bimba-hopper-proportional", ["sensors.housing.value_high_mm=60"])
    path = run_simulation(load_scenario("hop-case-2", ["scenario.duration_s=3"]), rig, tmp_path / "clipped.mcap",
                          keep=False).log_path
    cols = columns(path)
    whole = as_json(analyze(read_log(path, columns=cols)))
    hops = whole["hopping"]
    assert hops["steady_apex_at_sensor_end"] == hops["steady_hops"] > 0 and hops["steady_apex_spread"] is None
    for split in (None, 1, 997):
        monkeypatch.setattr(stream, "SPLIT_ROWS", split)
        assert differences(whole, as_json(stream_report(path, cols))) == [], split


def test_streamed_memory_does_not_grow_with_the_log(tmp_path):
    """A run four times as long: the whole read holds some 25 MB more (its columns), the streamed
    one about the same (a chunk, and the steps found; measured 8.6 MB at 240 s, 8.9 MB at 960 s)."""
    logs = {}
    for seconds in (60, 240):
        sc = load_scenario("step-60mm", [f"scenario.duration_s={seconds}"])
        logs[seconds] = run_simulation(sc, None, tmp_path / f"{seconds}.mcap", keep=False).log_path
    cols = columns(logs[60])
    whole = {s: _peak_bytes(lambda p=p: analyze(read_log(p, columns=cols))) for s, p in logs.items()}
    streamed = {s: _peak_bytes(lambda p=p: stream_report(p, cols)) for s, p in logs.items()}
    grown = whole[240] - whole[60]
    assert grown > 10e6  # (the measure can tell a report that grows)
    assert streamed[240] - streamed[60] < 0.1 * grown, (whole, streamed)
    assert streamed[240] < whole[240] / 2


def test_a_summary_lists_the_first_steps_and_measures_all(monkeypatch):
    """`sim`'s summary of a long run lists max_listed steps: the same ones streamed or read whole,
    with steps_count, and the worst steady-state errors still over every step."""
    path = next(p for p in SAMPLE_LOGS if p.stem == "mrac-payload-step-60mm")
    cols = columns(path)
    whole = as_json(analyze(read_log(path, columns=cols)))["chapter2"]
    assert len(whole["steps"]) > 3
    for memory in (0, None):  # streamed, read whole
        listed = as_json(analyze_file(path, cols, memory_bytes=memory, max_listed=3))["chapter2"]
        assert listed["steps"] == whole["steps"][:3] and listed["steps_count"] == len(whole["steps"])
        for plateau in ("upper", "lower"):
            key = f"max_steady_state_error_{plateau}_m"
            assert listed[key] == whole[key] == max(abs(s["steady_state_error_m"]) for s in whole["steps"]
                                                    if s["plateau"] == plateau)


@pytest.mark.parametrize("name", ["passive-force-impact-40n", "passive-force-impact-40n-damped", "open-loop"])
def test_the_streamed_passivity_is_the_whole_one(name, monkeypatch, tmp_path):
    """The supply integral of Lemma 3 streamed (the impact runs' contact report is not, so the
    load cell's threshold is raised past every force in both paths to compare the rest)."""
    from pneumactl.analyze import contact, stream_sections

    if name == "open-loop":  # an open-loop valve on a 4-way rig: the integral without a bound (Lemma 2)
        sc = load_scenario("valve-steps", ["scenario.duration_s=3"])
        path = run_simulation(sc, None, tmp_path / "open.mcap", keep=False).log_path
    else:
        path = next(p for p in SAMPLE_LOGS if p.stem == name)
    monkeypatch.setattr(contact, "CONTACT_N", 1e12)
    monkeypatch.setattr(stream_sections, "CONTACT_N", 1e12)
    cols = columns(path)
    whole = as_json(analyze(read_log(path, columns=cols)))
    assert "passivity" in whole and "contact" not in whole
    for split in (None, 1, 997):
        monkeypatch.setattr(stream, "SPLIT_ROWS", split)
        assert differences(whole, as_json(stream_report(path, cols))) == [], split


def test_the_passivity_trace_stays_short():
    """Every 10 samples up to a million, then coarser: at most TRACE_POINTS points (a day at 1 kHz)."""
    from pneumactl.analyze.contact import TRACE_POINTS, trace_stride

    assert trace_stride(3) == trace_stride(1_000_000) == 10 and trace_stride(1_000_001) == 20
    for n in (1_000_001, 2_500_000, 86_400_000):
        assert -(-n // trace_stride(n)) <= TRACE_POINTS


@pytest.mark.parametrize("stem, section, key", [("hop-energetic-hop-case-2", "hopping", "hops"),
                                                ("hop-solenoid-hop-solenoid-case-1", "hopping", "hops"),
                                                ("oscillator-oscillator-450kpa", "oscillation", "cycles")])
def test_a_summary_lists_the_first_hops_and_cycles_and_measures_all(stem, section, key):
    path = next(p for p in SAMPLE_LOGS if p.stem == stem)
    cols = columns(path)
    whole = as_json(analyze(read_log(path, columns=cols)))[section]
    assert len(whole[key]) > 4
    for memory in (0, None):  # streamed, read whole
        listed = as_json(analyze_file(path, cols, memory_bytes=memory, max_listed=4))[section]
        assert listed[key] == whole[key][:4] and listed["count"] == whole["count"] == len(whole[key])
        assert differences({k: v for k, v in whole.items() if k != key}, {k: v for k, v in listed.items() if k != key}) == []


def test_a_section_without_an_accumulator_reads_the_log_whole(monkeypatch):
    """A report section added to log_report.SECTIONS without its accumulator is not left out of a
    long log's report: the log is read whole."""
    path = next(p for p in SAMPLE_LOGS if p.stem == "mrac-step-60mm")
    extra = ("extra", lambda ch, log: {"seen": True})
    monkeypatch.setattr(log_report, "SECTIONS", [*log_report.SECTIONS, extra])
    with pytest.raises(stream.NotStreamable):
        stream_report(path, columns(path))
    assert as_json(analyze_file(path, columns(path), memory_bytes=0))["extra"] == {"seen": True}

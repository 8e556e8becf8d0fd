"""`pneumactl analyze`: metrics against closed forms, chapter II figures through logs,
damaged logs, comparison, plots, and `log recover`."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

from pneumactl.log import schemas
from pneumactl.log.writer import RunLogWriter
from pneumactl.sim.run import run_simulation
from pneumactl.sim.scenario import load_scenario

STATE = ("t_s", "x_m", "xdot_m_s", "xddot_m_s2", "p_a_pa", "p_b_pa", "f_a_n")
REF = ("t_s", "x_d_m", "xdot_d_m_s", "xddot_d_m_s2")


def write_synthetic(path, t, x_d, x, end=True):
    """A log in the contract's format written by the test, from known signals."""
    w = RunLogWriter(path, {"controller": "synthetic", "rig": "none", "scenario": "closed-form", "driver": "test",
                            "start_time_ns": "0", "duration_s": repr(float(t[-1] - t[0] + (t[1] - t[0])))},
                     start_time_ns=0)
    w.add_channel(schemas.STATE_TOPIC, STATE)
    w.add_channel(schemas.REFERENCE_TOPIC, REF)
    zeros = np.zeros_like(t)
    for k in range(0, len(t), 1000):
        sl = slice(k, k + 1000)
        w.append(schemas.STATE_TOPIC, np.column_stack([t[sl], x[sl], *[zeros[sl]] * 5]))
        w.append(schemas.REFERENCE_TOPIC, np.column_stack([t[sl], x_d[sl], zeros[sl], zeros[sl]]))
        w.flush()
    w.close({"exit_status": "success", "reason": "synthetic", "samples": len(t), "late_cycles": 0})


def analyze_json(runner, app, *paths, code=0):
    result = runner.invoke(app, ["analyze", *map(str, paths), "--json"])
    assert result.exit_code == code, result.output
    return json.loads(result.stdout)


def test_first_order_step_closed_form(runner, app, tmp_path):
    tau, offset = 0.05, 0.2e-3  # the response settles 0.2 mm short of the step
    t = np.arange(0, 4.0, 1e-3)
    x_d = np.where(t >= 1.0, 0.03, -0.03)
    x = np.where(t >= 1.0, -0.03 + (0.06 - offset) * (1 - np.exp(-(t - 1.0) / tau)), -0.03)
    write_synthetic(tmp_path / "fo.mcap", t, x_d, x)
    rep = analyze_json(runner, app, tmp_path / "fo.mcap")
    (step,) = rep["chapter2"]["steps"]
    # 10 % and 90 % of the commanded 60 mm step, reached by a response heading for 59.8 mm
    size = 0.06
    t10 = -tau * math.log(1 - 0.1 * size / (size - offset))
    t90 = -tau * math.log(1 - 0.9 * size / (size - offset))
    assert step["rise_time_s"] == pytest.approx(t90 - t10, rel=1e-3)
    assert step["overshoot_pct"] == 0.0
    assert step["steady_state_error_m"] == pytest.approx(offset, rel=1e-3)
    band = 0.02 * 0.06
    assert step["settling_time_s"] == pytest.approx(tau * math.log((0.06 - offset) / (band - offset)), abs=2e-3)
    assert rep["general"]["complete"] and rep["general"]["samples"] == len(t)


def test_a_last_plateau_cut_short_is_not_reported(runner, app, tmp_path):
    """Steps at 1, 2 and 2.9 s in 3 s of data: the last plateau lasts 0.1 s (a run stopped
    mid-transient), so only the first two steps are reported."""
    from pneumactl.analyze.metrics import step_metrics

    tau = 0.05
    t = np.arange(0, 3.0, 1e-3)
    edges = [1.0, 2.0, 2.9]
    x_d = np.select([t >= 2.9, t >= 2.0, t >= 1.0], [0.03, -0.03, 0.03], -0.03)
    x = x_d.copy()
    for k, t0 in enumerate(edges):  # first-order towards each new level
        seg = (t >= t0) & (t < (edges[k + 1] if k + 1 < len(edges) else 9))
        x[seg] = x_d[seg] - 2 * x_d[seg] * np.exp(-(t[seg] - t0) / tau)
    steps = step_metrics(t, x_d, x)
    assert [round(s.t_step_s, 3) for s in steps] == [1.0, 2.0]
    # closed form: what is left of the 60 mm step over each plateau's last fifth (from 0.72 s on)
    assert all(abs(s.steady_state_error_m) < 0.06 * math.exp(-0.7 / tau) for s in steps)
    rep_steps = step_metrics(t[t < 2.95], x_d[t < 2.95], x[t < 2.95])
    assert len(rep_steps) == 2  # the 50 ms plateau is as cut short


def test_second_order_step_closed_form(runner, app, tmp_path):
    zeta, wn = 0.3, 40.0
    t = np.arange(0, 3.0, 1e-3)
    x_d = np.where(t >= 1.0, 0.02, 0.0)
    tt = np.clip(t - 1.0, 0, None)
    wd = wn * math.sqrt(1 - zeta**2)
    phi = math.acos(zeta)
    y = 1 - np.exp(-zeta * wn * tt) * np.sin(wd * tt + phi) / math.sqrt(1 - zeta**2)
    x = np.where(t >= 1.0, 0.02 * y, 0.0)
    write_synthetic(tmp_path / "so.mcap", t, x_d, x)
    (step,) = analyze_json(runner, app, tmp_path / "so.mcap")["chapter2"]["steps"]
    assert step["overshoot_pct"] == pytest.approx(100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)), rel=0.01)
    assert step["steady_state_error_m"] == pytest.approx(0.0, abs=1e-7)
    # rise time of the underdamped response: solve y(t) = 0.1 and 0.9 numerically on a fine grid
    fine = np.linspace(0, 0.2, 200001)
    yf = 1 - np.exp(-zeta * wn * fine) * np.sin(wd * fine + phi) / math.sqrt(1 - zeta**2)
    expected = fine[np.argmax(yf >= 0.9)] - fine[np.argmax(yf >= 0.1)]
    assert step["rise_time_s"] == pytest.approx(expected, abs=1e-4)
    # settling into 2 %: the envelope bound exp(-zeta wn t)/sqrt(1-zeta^2) = 0.02 is an upper bound
    assert step["settling_time_s"] <= math.log(1 / (0.02 * math.sqrt(1 - zeta**2))) / (zeta * wn) + 1e-3


@pytest.fixture(scope="module")
def chapter2_logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("ch2")
    return {name: run_simulation(load_scenario(name), None, d / f"{name}.mcap").log_path
            for name in ("step-60mm", "sine-0.5hz", "sine-1hz", "payload-step-60mm", "force-20hz")}


def test_chapter2_figures_through_analyze(runner, app, chapter2_logs):
    rep = analyze_json(runner, app, chapter2_logs["step-60mm"])["chapter2"]
    late = [s for s in rep["steps"] if s["t_step_s"] > 4.9]
    assert late and all(abs(s["steady_state_error_m"]) <= 0.1e-3 for s in late)
    assert all(0.15 <= s["rise_time_s"] <= 0.25 for s in late)
    assert analyze_json(runner, app, chapter2_logs["sine-0.5hz"])["chapter2"]["tracking"]["max_error_m"] <= 0.7e-3
    # 1 Hz: the paper's 1 mm is a near miss on the non-model plant (docs/fidelity.md); what analyze reads from
    # the log must be what the paper check measures on the run itself
    from pneumactl.paper.claims import CLAIMS
    from pneumactl.sim.engine import build, simulate

    fig_2_8 = next(c for c in CLAIMS if c.id == "fig2-8.error")
    direct_mm = fig_2_8.measure(simulate(build(load_scenario("sine-1hz"))))
    logged = analyze_json(runner, app, chapter2_logs["sine-1hz"])["chapter2"]["tracking"]["max_error_m"]
    assert logged * 1e3 == pytest.approx(direct_mm, rel=1e-9) and logged <= 1.25e-3
    pc = analyze_json(runner, app, chapter2_logs["payload-step-60mm"])["chapter2"]["payload_changes"][0]
    assert pc["t_s"] == 10.0
    assert pc["estimates"]["f_cpos_hat_n"]["shift"] == pytest.approx(-0.73 * 9.81, rel=0.15)
    assert pc["estimates"]["f_cneg_hat_n"]["shift"] == pytest.approx(0.73 * 9.81, rel=0.15)
    fr = analyze_json(runner, app, chapter2_logs["force-20hz"])["chapter2"]["force_tracking"]
    assert fr["frequency_hz"] == pytest.approx(20.0, rel=1e-3) and fr["amplitude_error_pct"] <= 10.0


def test_general_section_and_events(runner, app, chapter2_logs):
    g = analyze_json(runner, app, chapter2_logs["payload-step-60mm"])["general"]
    assert g["exit_status"] == "success" and g["samples"] == 30000 and g["late_cycles"] == 0
    assert g["duration_s"] == pytest.approx(30.0)
    assert any("payload changed" in e["message"] and e["t_s"] == pytest.approx(10.0) for e in g["events"])
    assert all(c["fast_path"] for c in g["channels"].values())


def test_compare_runs_and_plot(runner, app, chapter2_logs, tmp_path):
    a, b = chapter2_logs["sine-0.5hz"], chapter2_logs["sine-1hz"]
    data = analyze_json(runner, app, a, b)
    cmp = data["comparison"]
    assert cmp["metrics"]["max_tracking_error_m"][1] > cmp["metrics"]["max_tracking_error_m"][0]
    assert cmp["differences_from_first"]["max_tracking_error_m"][0] == pytest.approx(
        cmp["metrics"]["max_tracking_error_m"][1] - cmp["metrics"]["max_tracking_error_m"][0])
    png = tmp_path / "p.png"
    result = runner.invoke(app, ["analyze", str(a), str(b), "--plot", str(png)])
    assert result.exit_code == 0 and png.read_bytes()[:4] == b"\x89PNG"
    assert "Comparison" in result.stdout


def _chunk_offsets(path):
    with open(path, "rb") as f:
        return [c.chunk_start_offset for c in make_reader(f).get_summary().chunk_indexes]


def test_truncated_log_is_read_as_far_as_its_chunks_go(runner, app, chapter2_logs, tmp_path):
    src = chapter2_logs["step-60mm"]
    offsets = _chunk_offsets(src)
    cut = offsets[len(offsets) // 2] + 100  # in the middle of a chunk
    broken = tmp_path / "killed.mcap"
    broken.write_bytes(Path(src).read_bytes()[:cut])
    rep = analyze_json(runner, app, broken, code=3)
    g = rep["general"]
    assert not g["complete"] and g["exit_status"] is None
    assert any(i["kind"] == "truncated" for i in g["issues"])
    assert g["unreadable_bytes"] > 0 and 0 < g["samples"] < 10000
    assert g["missing_s"] == pytest.approx(10.0 - g["duration_s"], abs=1e-6)
    result = runner.invoke(app, ["analyze", str(broken)])
    assert result.exit_code == 3 and "partial" in result.stdout and "Traceback" not in result.output


def test_bit_flip_in_a_chunk_is_reported_not_skipped(runner, app, chapter2_logs, tmp_path):
    src = chapter2_logs["step-60mm"]
    offsets = _chunk_offsets(src)
    data = bytearray(Path(src).read_bytes())
    assert len(offsets) >= 3
    data[offsets[1] + 200] ^= 0x40  # inside the compressed records of the second chunk (of several)
    flipped = tmp_path / "flipped.mcap"
    flipped.write_bytes(bytes(data))
    g = analyze_json(runner, app, flipped, code=3)["general"]
    assert g["chunks_lost"] == 1 and g["messages_lost"] > 0
    assert any(i["kind"] == "crc" for i in g["issues"])
    read = sum(c["samples"] for c in g["channels"].values())
    assert read + g["messages_lost"] == 5 * 10000  # the lost chunk's index still counts its messages


@pytest.mark.parametrize("content, text", [
    (b"", "empty file"),
    (b"hello, this is not a log\n" * 10, "not an MCAP file"),
    (b"\x89MCAP0\r\n", "no channels"),
])
def test_empty_and_foreign_files(runner, app, tmp_path, content, text):
    p = tmp_path / "x.mcap"
    p.write_bytes(content)
    result = runner.invoke(app, ["analyze", str(p)])
    assert result.exit_code == 65 and text in result.stderr
    assert len([l for l in result.stderr.splitlines() if l.strip()]) == 1 and "Traceback" not in result.output


def test_missing_file(runner, app, tmp_path):
    result = runner.invoke(app, ["analyze", str(tmp_path / "nope.mcap")])
    assert result.exit_code == 65 and "no such file" in result.stderr


def test_log_written_by_another_program_reads_without_the_fast_path(runner, app, tmp_path):
    """JSON messages, no pneumactl metadata: the slow path decodes them."""
    from mcap.writer import Writer

    p = tmp_path / "other.mcap"
    with p.open("wb") as f:
        w = Writer(f)
        w.start("", "someone else")
        sid = w.register_schema("State", "jsonschema", b"{}")
        cs = w.register_channel(schemas.STATE_TOPIC, "json", sid)
        cr = w.register_channel(schemas.REFERENCE_TOPIC, "json", sid)
        for k in range(3000):
            t = k * 1e-3
            xd = 0.01 if t >= 1.0 else 0.0
            x = 0.01 * (1 - math.exp(-(t - 1.0) / 0.05)) if t >= 1.0 else 0.0
            w.add_message(cs, k * 1_000_000, json.dumps({"t_s": t, "x_m": x}).encode(), k * 1_000_000)
            w.add_message(cr, k * 1_000_000, json.dumps({"t_s": t, "x_d_m": xd}).encode(), k * 1_000_000)
        w.finish()
    rep = analyze_json(runner, app, p, code=3)  # no pneumactl.run_end: reported as not finished
    (step,) = rep["chapter2"]["steps"]
    assert step["rise_time_s"] == pytest.approx(0.05 * math.log(9), rel=0.01)
    assert rep["general"]["channels"][schemas.STATE_TOPIC]["fast_path"] is False


def test_recover_round_trip(runner, app, chapter2_logs, tmp_path):
    src = chapter2_logs["payload-step-60mm"]
    with open(src, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) >= 3
    broken = tmp_path / "killed.mcap"
    broken.write_bytes(Path(src).read_bytes()[:chunks[-2].chunk_start_offset + 50])  # cut inside the last chunk but one
    fixed = tmp_path / "fixed.mcap"
    result = runner.invoke(app, ["log", "recover", str(broken), "-o", str(fixed)])
    assert result.exit_code == 3, result.output  # written, and the data the source lost is said
    assert "had lost data" in result.stderr
    with fixed.open("rb") as f:
        summary = make_reader(f).get_summary()  # a finished, indexed file
        assert summary is not None and summary.chunk_indexes
        f.seek(0)
        assert sum(1 for _ in StreamReader(f, validate_crcs=True).records) > 0  # its CRCs hold
        f.seek(0)
        msgs = [(c.topic, m.log_time, m.data) for _, c, m in make_reader(f).iter_messages(log_time_order=False)]
    with open(src, "rb") as f:
        orig = [(c.topic, m.log_time, m.data) for _, c, m in make_reader(f).iter_messages(log_time_order=False)]
    # the recovered file says what was lost, in an event at its end
    *msgs, (topic, _, said) = msgs
    assert topic == schemas.EVENTS_TOPIC and b"recovered with data lost" in said
    # every message of every complete chunk survives, in order: the recovered file is a prefix of the original
    before_cut = sum(1 for _, t, _ in orig if t < chunks[-2].message_start_time)
    assert len(msgs) >= before_cut > 0.3 * len(orig)
    assert msgs == orig[:len(msgs)]
    rep = analyze_json(runner, app, fixed, code=3)  # complete file, but the run had not recorded its end
    assert rep["general"]["exit_status"] is None and rep["general"]["samples"] > 20000
    assert any(i["kind"] == "recovered" for i in rep["general"]["issues"])
    bad = runner.invoke(app, ["log", "recover", str(tmp_path / "missing.mcap"), "-o", str(fixed)])
    assert bad.exit_code == 65


SAMPLE_LOGS = sorted((Path(__file__).parent.parent / "sample_logs").glob("*.mcap"))


@pytest.mark.parametrize("path", SAMPLE_LOGS, ids=lambda p: p.stem)
def test_a_controllers_report_columns_give_the_report_of_every_column(path):
    """`analyze` and `sim` decode only the columns the log's controller's report reads: on every
    sample log that must give the report that decoding every column the reports know gives."""
    from pneumactl.analyze.log_report import NEEDED_COLUMNS, analyze, columns_for_run
    from pneumactl.log.reader import read_log, read_metadata

    everything = read_log(path, columns=NEEDED_COLUMNS)
    run = read_metadata(path, schemas.RUN_METADATA)
    assert run == everything.metadata[schemas.RUN_METADATA]  # found through the summary's index
    chosen = columns_for_run(run)
    assert chosen is not NEEDED_COLUMNS  # every sample log names a shipped controller
    few = read_log(path, columns=chosen)
    assert json.dumps(analyze(few), sort_keys=True, default=str) == \
        json.dumps(analyze(everything), sort_keys=True, default=str)


def test_a_log_without_its_summary_is_read_with_every_column(tmp_path):
    from pneumactl.analyze.log_report import NEEDED_COLUMNS, columns_for_run
    from pneumactl.log.reader import read_metadata

    cut = tmp_path / "cut.mcap"
    data = SAMPLE_LOGS[0].read_bytes()
    cut.write_bytes(data[:len(data) // 2])
    assert read_metadata(cut, schemas.RUN_METADATA) is None
    assert columns_for_run(None) is NEEDED_COLUMNS
    assert columns_for_run({"controller": "no-such-law"}) is NEEDED_COLUMNS


def test_the_report_kinds_analyze_keeps_are_the_registrys():
    from pneumactl.analyze.log_report import SHIPPED_REPORT_KINDS
    from pneumactl.control.registry import CONTROLLERS

    shipped = {n: s for n, s in CONTROLLERS.items() if s.make.__module__.startswith("pneumactl.")}
    assert SHIPPED_REPORT_KINDS == {n: (s.reference_quantity, s.tracks_pressures) for n, s in shipped.items()}

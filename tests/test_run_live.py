"""Live runs on the `sim` driver: accuracy, timing log, interlocks, signals."""

import json
import random
import signal
import subprocess
import sys
import time

import pytest

from pneumactl.analyze.log_report import analyze
from pneumactl.analyze.metrics import step_metrics
from pneumactl.hw.pacing import SleepSpinPacer
from pneumactl.hw.sim import SimDriver, SimFault
from pneumactl.log import schemas
from pneumactl.log.reader import read_log
from pneumactl.rig.recipe import load_rig, recipes_dir
from pneumactl.run.loop import StopRequest, run_live
from pneumactl.sim.engine import build, simulate
from pneumactl.sim.scenario import load_scenario

pytestmark = pytest.mark.realtime  # live runs on the wall clock: alone under xdist (conftest.py)


def tolerant_rig(tmp_path, text_changes=(), late_limit=1000):
    """festo-slt16 with a high late-cycle limit: a test machine under load (the whole suite on
    2 cores, CI) can lose tens of ms, and that interlock must not pre-empt the one under test."""
    text = (recipes_dir() / "rigs" / "festo-slt16.toml").read_text()
    text = text.replace("max_consecutive_late_cycles = 25", f"max_consecutive_late_cycles = {late_limit}")
    for old, new in text_changes:
        text = text.replace(old, new)
    p = tmp_path / "slt16-test.toml"
    p.write_text(text)
    return p


class VirtualClock:
    """Time that passes only when the loop sleeps or looks at the clock (1 us per look, a
    stand-in for the cycle's compute time): the live path, driver, pacer and writer
    included, run on a timeline that a loaded test machine cannot stretch."""

    def __init__(self, per_call_s=1e-6):
        self.t, self.per_call_s = 0.0, per_call_s

    def __call__(self) -> float:
        self.t += self.per_call_s
        return self.t

    def sleep(self, seconds: float) -> None:
        self.t += max(seconds, 0.0)


def live(tmp_path, duration_s, faults=(), rig=None, scenario="step-60mm", name="live.mcap", overrides=(),
         virtual_time=False):
    r = load_rig(rig or tolerant_rig(tmp_path))
    sc = load_scenario(scenario, list(overrides))
    from pneumactl.control.registry import controller_spec

    ctrl = controller_spec(sc.controller).build(r, sc.controller_settings, sc.reference)
    timing = {}
    if virtual_time:
        clock = VirtualClock()
        timing = {"clock": clock, "pacer": SleepSpinPacer(clock=clock, sleep=clock.sleep)}
    drv = SimDriver(r, x0_m=ctrl.reference_at(0.0), seed=1, faults=list(faults), **timing)
    out = run_live(r, sc, ctrl, drv, tmp_path / name, duration_s, StopRequest(),
                   **({"clock": timing["clock"]} if virtual_time else {}))
    return out, drv


def _offline_steps(duration_s):
    res = simulate(build(load_scenario("step-60mm", [f"scenario.duration_s={duration_s}"])))
    return step_metrics(res.column("/rig/state", "t_s"), res.column("/controller/reference", "x_d_m"),
                        res.column("/rig/state", "x_m"))


def test_live_path_on_virtual_time_tracks_like_the_simulation(tmp_path):
    """The whole live path (driver in volts, pacer, measurement, interlocks, writer process)
    on a clock only the loop advances: it must reproduce the offline simulation."""
    out, drv = live(tmp_path, 5.0, virtual_time=True)
    assert out.exit_status == "success" and out.samples == 5000 and out.late_cycles == 0, out.reason
    live_steps = analyze(read_log(out.log_path))["chapter2"]["steps"]
    sim_steps = _offline_steps(5)
    assert len(live_steps) == len(sim_steps) == 2
    for a, b in zip(live_steps, sim_steps):
        assert a["rise_time_s"] == pytest.approx(b.rise_time_s, rel=0.01)
        # the two draw their sensor noise differently: within 10 codes (30 um) of the potentiometer
        assert abs(a["steady_state_error_m"] - b.steady_state_error_m) <= 30e-6
        assert abs(a["steady_state_error_m"]) <= 0.15e-3  # the first two steps, before the estimates settle


def test_live_mrac_on_the_wall_clock(tmp_path):
    """The same on the wall clock: a loaded test machine loses cycles (the live run then really
    differs), so this checks the run, its log and its timing accounting, and the rise time
    within 25 % of the virtual-time run's (our margin for lost cycles, not a band of the paper);
    accuracy is the virtual-time test's."""
    out, drv = live(tmp_path, 5.0)
    assert out.exit_status == "success" and out.exit_code == 0, out.reason
    log = read_log(out.log_path)
    rep = analyze(log)
    assert rep["general"]["complete"] and rep["general"]["exit_status"] == "success"
    live_steps = rep["chapter2"]["steps"]
    sim_steps = _offline_steps(5)
    assert len(live_steps) == len(sim_steps) == 2
    for a, b in zip(live_steps, sim_steps):
        assert a["rise_time_s"] == pytest.approx(b.rise_time_s, rel=0.25)
    timing = log.channels[schemas.TIMING_TOPIC]
    assert timing.fields == ("t_s", "period_s", "wake_error_s", "compute_s", "late", "missed")
    assert int(log.metadata[schemas.RUN_END_METADATA]["late_cycles"]) == int(
        timing.rows[:, 4].sum() + timing.rows[:, 5].sum())
    # every period of the grid up to the last logged cycle was run or counted missed
    assert len(timing.rows) + int(timing.rows[:, 5].sum()) == round(timing.rows[-1, 0] * 1000) + 1
    assert drv.last_written[-1][1] == 5.0  # the safe command was the last one written


def _force_limit_rig(tmp_path):
    return tolerant_rig(tmp_path, [("f_max_n = 150", "f_max_n = 40")])


def test_position_interlock(tmp_path):
    # the reference asks for +50 mm, past the 48 mm limit: the run stops on the way there
    out, drv = live(tmp_path, 3.0, overrides=["reference.offset_mm=20"], virtual_time=True)
    assert out.exit_code == 1 and "position" in out.reason and "outside the limits" in out.reason
    t_safe, volts, reads = drv.last_written[-1]
    assert volts == 5.0
    log = read_log(out.log_path)
    x = log.channels[schemas.STATE_TOPIC].rows[:, 1]
    assert x.max() <= 0.048  # every logged sample was inside the limits ...
    assert reads == out.samples + 1  # ... and the cycle right after them tripped and wrote the safe command
    assert out.trip_latency_s is not None  # its wall time is measured by `python -m pneumactl.bench.loop`
    assert drv.true_x_m < 0.0485


FAULTS = [
    ("pressure", [SimFault("offset", 0.5, "pressure_a", 5.5)], "pressure"),
    ("nan", [SimFault("nan", 0.5, "position")], "not a number"),
    ("out-of-range", [SimFault("out_of_range", 0.5, "pressure_b")], "outside its output range"),
    ("stuck", [SimFault("stuck", 0.3, "pressure_a")], "the same reading 500 cycles"),
    ("late", [SimFault("stall", 0.5, value=0.25)], "consecutive late control cycles"),
]


@pytest.mark.parametrize("name, faults, text", FAULTS, ids=[f[0] for f in FAULTS])
def test_interlocks_trip_to_safe_within_two_cycles(tmp_path, name, faults, text):
    rig = tolerant_rig(tmp_path, late_limit=100 if name == "late" else 1000)  # a 250 ms stall is 250 missed cycles
    # on the virtual clock but for the stall, which must lose real time
    out, drv = live(tmp_path, 3.0, faults, rig=rig, virtual_time=name != "late")
    assert out.exit_status == "fail" and out.exit_code == 1 and text in out.reason
    t_safe, volts, reads = drv.last_written[-1]
    assert volts == 5.0
    fault = faults[0]
    log = read_log(out.log_path)
    events = [e["message"] for e in log.events]
    assert any("interlock tripped" in m and text in m for m in events)
    assert events[-1].startswith("outputs safe: main at 5 V")
    assert log.metadata[schemas.RUN_END_METADATA]["exit_status"] == "fail"
    # counted in control cycles, not wall time (a loaded test machine stretches those): the
    # cycle right after the last logged one tripped and wrote the safe command in that cycle
    assert reads == out.samples + 1 == len(log.channels[schemas.STATE_TOPIC].rows) + 1
    assert out.trip_latency_s is not None  # its wall time is measured by `python -m pneumactl.bench.loop`
    if name in ("nan", "out-of-range", "pressure"):
        assert drv.first_fault_read == reads  # the first cycle that read the fault is the one that tripped
    elif name == "stuck":
        # 500 identical readings, then the trip; the last readings before the fault may have matched
        # the frozen value by chance (a quantised, lightly noisy transducer at rest)
        assert 450 <= reads - drv.first_fault_read <= 500
    assert t_safe >= fault.at_s


def test_force_interlock(tmp_path):
    out, drv = live(tmp_path, 3.0, [SimFault("offset", 0.5, "pressure_a", 3.0)], rig=_force_limit_rig(tmp_path),
                    virtual_time=True)
    assert out.exit_code == 1 and "actuator force" in out.reason
    assert drv.last_written[-1][1] == 5.0 and drv.first_fault_read == drv.last_written[-1][2] == out.samples + 1


def _run_cmd(tmp_path, duration="20"):
    return [sys.executable, "-m", "pneumactl", "run", "mrac", "--rig", str(tolerant_rig(tmp_path)), "--duration",
            duration, "-o", str(tmp_path / "sig.mcap"), "--json"]


@pytest.mark.parametrize("sig, code, background", [
    (signal.SIGINT, 130, False), (signal.SIGTERM, 143, False), (signal.SIGINT, 130, True),
    (signal.SIGTERM, 143, True),
    (signal.SIGHUP, 129, False),  # the SSH session or terminal went away
    (signal.SIGQUIT, 131, False),  # Ctrl-\, whose default would dump core with the valve where it was
], ids=["SIGINT", "SIGTERM", "SIGINT-background-sigint-ignored", "SIGTERM-background", "SIGHUP", "SIGQUIT"])
def test_signals_stop_cleanly(tmp_path, sig, code, background):
    def ignore_sigint():  # what a shell's `cmd &` does to a background job
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    proc = subprocess.Popen(_run_cmd(tmp_path), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=ignore_sigint if background else None)
    log = tmp_path / "sig.mcap"
    deadline = time.time() + 30
    while not log.exists() and time.time() < deadline:  # the run has begun once its log exists
        time.sleep(0.05)
    time.sleep(random.uniform(0.3, 1.5))
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=30)
    assert proc.returncode == code, stderr.decode()
    assert b"Traceback" not in stderr
    summary = json.loads(stdout)
    assert summary["exit_status"] == "abort"
    run = read_log(log)
    assert run.complete and not run.issues  # a finished, indexed file
    end = run.metadata[schemas.RUN_END_METADATA]
    assert end["exit_status"] == "abort" and signal.Signals(sig).name in end["reason"]
    messages = [e["message"] for e in run.events]
    assert messages[-1] == "outputs safe: main at 5 V"
    # the signal may land in the warm-up (a loaded machine) or mid-run: either way every cycle is logged
    assert int(end["samples"]) == len(run.channels[schemas.STATE_TOPIC].rows)


def test_missing_vendor_package_is_exit_69(runner, app, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "nidaqmx", None)  # as if not installed
    # festo-slt20 is wired to NI alone (festo-slt16's outputs are on a Measurement Computing board, which
    # --driver nidaqmx refuses first: exit 2)
    result = runner.invoke(app, ["run", "passive-force", "--rig", "festo-slt20", "--driver", "nidaqmx", "-o",
                                 str(tmp_path / "x.mcap")])
    assert result.exit_code == 69
    assert "pip install 'pneumactl[ni]'" in result.stderr and "Traceback" not in result.output


def test_run_cli_on_the_sim_driver(runner, app, tmp_path):
    result = runner.invoke(app, ["run", "mrac", "--rig", str(tolerant_rig(tmp_path)), "--duration", "2", "-o",
                                 str(tmp_path / "r.mcap"), "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["driver"] == "sim" and data["exit_status"] == "success"
    # counted on the pacer's grid, not in wall time (a loaded CI machine misses whole periods): every
    # period up to the last logged cycle was either run and logged or counted as missed
    loop = data["loop"]
    assert data["samples"] + loop["missed_cycles"] == round(loop["last_cycle_t_s"] * 1000) + 1
    assert 0 < loop["last_cycle_t_s"] < 2.0 and data["samples"] > 100
    bad = runner.invoke(app, ["run", "mrac", "--driver", "bogus", "-o", str(tmp_path / "b.mcap")])
    assert bad.exit_code == 2 and "unknown driver" in bad.stderr


def test_run_takes_rig_values_and_the_sim_driver_tolerates_a_loaded_machine(runner, app, tmp_path):
    """On the sim driver the late-streak limit is 0.5 s of cycles unless --set says otherwise, and the
    start events say so; a rig key given with --set reaches the rig (the scenario has no [limits])."""
    def start_events(*sets):
        out = tmp_path / f"r{len(sets)}.mcap"
        result = runner.invoke(app, ["run", "mrac", "--duration", "0.3", "-o", str(out), "--json",
                                     *[a for s in sets for a in ("--set", s)]])
        assert result.exit_code == 0, result.output
        return [e["message"] for e in read_log(out).events[:3]]  # the start events come first

    default = start_events()
    assert any("late-cycle limit 500 consecutive cycles (0.5 s) on the sim driver" in m and "recipe's 25" in m
               for m in default)
    chosen = start_events("limits.max_consecutive_late_cycles=40", "controller.kp=410")
    assert not any("late-cycle limit" in m for m in chosen)
    bad = runner.invoke(app, ["run", "mrac", "--duration", "0.3", "-o", str(tmp_path / "b.mcap"),
                              "--set", "limits.bogus=4"])
    assert bad.exit_code == 2 and "limits.bogus" in bad.stderr and "max_consecutive_late_cycles" in bad.stderr


def _slt20(tmp_path, old="", new=""):
    text = (recipes_dir() / "rigs" / "festo-slt20.toml").read_text()
    assert old in text
    path = tmp_path / "slt20.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def test_an_impacts_spike_passes_the_contact_interlock_and_a_held_push_trips_it(runner, app, tmp_path):
    """The shipped impact (ch. III §4) drives the MLP-25 to its span for a cycle or two: it runs live
    to its end; a contact force held beyond the limit trips once limits.contact_overload has passed."""
    def run(rig, name):
        result = runner.invoke(app, ["run", "passive-force", "--scenario", "impact-40n", "--rig", str(rig),
                                     "--duration", "0.4", "-o", str(tmp_path / name), "--json"])
        return result, json.loads(result.stdout)

    result, out = run(_slt20(tmp_path), "spike.mcap")
    assert result.exit_code == 0 and out["exit_status"] == "success", result.output
    f = read_log(tmp_path / "spike.mcap").channels[schemas.STATE_TOPIC]
    assert f.rows[:, f.fields.index("f_ext_n")].max() > 100.0  # it did pass the limit, briefly
    low = _slt20(tmp_path, "f_max_n = 100", "f_contact_max_n = 30\nf_max_n = 100")  # below the 40 N push
    result, out = run(low, "held.mcap")
    assert result.exit_code == 1 and out["exit_status"] == "fail"
    assert "contact force" in out["reason"] and "for 11 cycles (limits.contact_overload allows 10)" in out["reason"]

"""Fault injection on the live path: the real `pneumactl run` command (a process of its own,
tests/fault_cli.py) through the vendors' real packages, with only their native layers replaced
by stand-ins that fail on cue (tests/vendor_devices.py).  For each of nidaqmx, uldaq, labjack
and the recipe's composite driver (NI inputs, Measurement Computing outputs, as on the ch. II
rig): the device unplugged mid-run, writes refused, a read that blocks past its period, a late
streak, the watchdog expiring, the sample clock refused, the disk full.  Every case checks
the exit code, that stderr is one line, the value each output last received (the safe one, or
the log says why not and a hardware watchdog was left armed to do it), that the log opens in
the plain mcap library with last events that say what happened, and that no log was deleted."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from pneumactl.rig.recipe import recipes_dir

pytestmark = pytest.mark.realtime  # live runs on the wall clock: alone under xdist (conftest.py)

HERE = Path(__file__).resolve().parent
# the checkout under test, also for the log writer's child process (not an older installed copy)
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(HERE.parent), os.environ.get("PYTHONPATH")]))}
SAFE_V = 5.0  # festo-slt16's MPYE valve closed (ch. II A1)
AT = 400  # the cycle the fault comes at


def _rewired(tmp_path: Path, name: str, replacements) -> Path:
    text = (recipes_dir() / "rigs" / "festo-slt16.toml").read_text()
    for old, new in replacements:
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / f"festo-slt16-{name}.toml"
    path.write_text(text)
    return path


RIGS = {
    # (`driver = "x"` also rewires the [daq] section's analog_input_driver / analog_output_driver)
    "nidaqmx": [('channel = "board0/ao0"', 'channel = "Dev1/ao0"'), ('driver = "uldaq"', 'driver = "nidaqmx"')],
    "uldaq": [('"Dev1/ai0"', '"board0/ai0"'), ('"Dev1/ai1"', '"board0/ai1"'), ('"Dev1/ai2"', '"board0/ai2"'),
              ('driver = "nidaqmx"', 'driver = "uldaq"')],
    "labjack": [('"Dev1/ai0"', '"AIN0"'), ('"Dev1/ai1"', '"AIN1"'), ('"Dev1/ai2"', '"AIN2"'),
                ('channel = "board0/ao0"', 'channel = "DAC0"'), ('driver = "uldaq"', 'driver = "labjack"'),
                ('driver = "nidaqmx"', 'driver = "labjack"')],
}


def _output_value(report: dict, driver: str) -> float | None:
    """What the valve's output channel last received."""
    if driver == "nidaqmx":
        return report["ni"]["outputs"].get("Dev1/ao0")
    if driver in ("uldaq", "recipe"):
        return report["ul"]["outputs"].get("0")
    return report["ljm"]["outputs"].get("DAC0")


def _events(log: Path) -> list[str]:
    """The /events messages, read with the plain mcap library (every record decoded)."""
    from mcap.reader import make_reader

    with log.open("rb") as f:
        reader = make_reader(f)
        messages = [json.loads(m.data)["message"] for _, ch, m in reader.iter_messages() if ch.topic == "/events"]
        reader.get_summary()
    return messages


def _run(tmp_path, driver, spec, duration="1", log=None, extra=()):
    rig = (recipes_dir() / "rigs" / "festo-slt16.toml") if driver == "recipe" else _rewired(tmp_path, driver,
                                                                                             RIGS[driver])
    log = log or tmp_path / "run.mcap"
    report = tmp_path / "report.json"
    (tmp_path / "spec.json").write_text(json.dumps({**spec, "report": str(report)}))
    proc = subprocess.run([sys.executable, str(HERE / "fault_cli.py"), str(tmp_path / "spec.json"), "run", "mrac",
                           "--rig", str(rig), "--driver", driver, "--duration", duration, "-o", str(log), "--json",
                           *extra], capture_output=True, text=True, timeout=120, cwd=tmp_path, env=ENV)
    return proc, json.loads(report.read_text()), log


def _said(stderr: str) -> list[str]:
    """What the command wrote on stderr, less the one-time notice of a first run after an install."""
    return [ln for ln in stderr.strip().splitlines() if not ln.startswith("pneumactl: compiling the simulation kernels")]


def _late(first: int, n: int) -> dict:
    return {str(k): ["error", 209800, 0] for k in range(first, first + n)}


# (case, driver, stand-ins, exit code, stderr says, outputs: "confirmed" | "watchdog" | "unconfirmed",
#  the last events say)
CASES = [
    ("unplugged", "nidaqmx", {"ni": {"unplug_at": AT}}, 69, "Device cannot be accessed", "watchdog",
     "relying on the hardware watchdog"),
    ("writes-refused", "nidaqmx", {"ni": {"refuse_writes_at": AT}}, 1, "resource is reserved", "watchdog",
     "relying on the hardware watchdog"),
    ("read-blocks", "nidaqmx", {"ni": {"block_at": AT}}, 1, "have not yet been acquired", "confirmed", "outputs safe"),
    ("late-streak", "nidaqmx", {"ni": {"late": _late(AT, 80)}}, 1, "consecutive late control cycles", "confirmed",
     "outputs safe"),
    ("watchdog-expired", "nidaqmx", {"ni": {"expire_at": AT}}, 1, "watchdog expired", "confirmed",
     "expired watchdog"),
    ("clock-refused", "nidaqmx", {"ni": {"clock_refused": True}}, 69, "refuses hardware-timed single-point",
     "confirmed", "outputs safe"),
    ("unplugged", "uldaq", {"ul": {"unplug_at": AT}}, 69, "Device not connected", "unconfirmed", "no output watchdog"),
    ("writes-refused", "uldaq", {"ul": {"refuse_writes_at": AT}}, 1, "Internal error", "unconfirmed",
     "no output watchdog"),
    ("read-blocks", "uldaq", {"ul": {"block_at": {str(3 * AT): 0.3}}}, 1, "consecutive late control cycles",
     "confirmed", "outputs safe"),
    ("late-streak", "uldaq", {"ul": {"block_at": {str(3 * k): 0.004 for k in range(AT, AT + 60)}}}, 1,
     "consecutive late control cycles", "confirmed", "outputs safe"),
    ("unplugged", "labjack", {"ljm": {"unplug_at": AT}}, 69, "1239", "unconfirmed", "no output watchdog"),
    ("writes-refused", "labjack", {"ljm": {"refuse_writes_at": AT}}, 1, "1206", "unconfirmed", "no output watchdog"),
    ("read-blocks", "labjack", {"ljm": {"skip_at": {str(AT): 300}}}, 1, "consecutive late control cycles",
     "confirmed", "outputs safe"),
    ("late-streak", "labjack", {"ljm": {"skip_at": {str(k): 1 for k in range(AT, AT + 40)}}}, 1,
     "consecutive late control cycles", "confirmed", "outputs safe"),
    ("interval-refused", "labjack", {"ljm": {"interval_refused": True}}, 1, "cannot start the interval timer",
     "confirmed", "outputs safe"),
    ("inputs-unplugged", "recipe", {"ni": {"unplug_at": AT}, "ul": {}}, 69, "Device cannot be accessed", "confirmed",
     "outputs safe"),
    ("outputs-unplugged", "recipe", {"ni": {}, "ul": {"unplug_at": AT}}, 69, "Device not connected", "unconfirmed",
     "no output watchdog"),
    ("writes-refused", "recipe", {"ni": {}, "ul": {"refuse_writes_at": AT}}, 1, "Internal error", "unconfirmed",
     "no output watchdog"),
    ("read-blocks", "recipe", {"ni": {"block_at": AT}, "ul": {}}, 1, "have not yet been acquired", "confirmed",
     "outputs safe"),
    ("late-streak", "recipe", {"ni": {"late": _late(AT, 80)}, "ul": {}}, 1, "consecutive late control cycles",
     "confirmed", "outputs safe"),
    ("clock-refused", "recipe", {"ni": {"clock_refused": True}, "ul": {}}, 69, "refuses hardware-timed single-point",
     "confirmed", "outputs safe"),
]


@pytest.mark.parametrize("case,driver,spec,code,says,outputs,last", CASES, ids=[f"{c[1]}-{c[0]}" for c in CASES])
def test_a_hardware_fault_ends_the_run_safely_with_one_line_and_a_readable_log(tmp_path, case, driver, spec, code,
                                                                               says, outputs, last):
    proc, report, log = _run(tmp_path, driver, spec)
    assert proc.returncode == code, proc.stderr
    lines = _said(proc.stderr)
    assert len(lines) == 1 and lines[0].startswith("pneumactl: error: "), proc.stderr
    assert says in lines[0] and "internal error" not in lines[0]
    assert log.exists() and log.stat().st_size > 0  # never deleted
    events = _events(log)
    assert any(last in e for e in events[-3:]), events[-4:]
    summary = json.loads(proc.stdout)
    value = _output_value(report, driver)
    if outputs == "confirmed":
        assert value == SAFE_V and summary["outputs_safe"] is True
        assert "outputs were put safe" in lines[0]
    else:
        assert summary["outputs_safe"] is False and "NOT confirmed safe" in lines[0]
        safe_event = next(e for e in reversed(events) if e.startswith("outputs NOT confirmed safe"))
        assert "write refused" in safe_event  # which output, by which device, and why
        if outputs == "watchdog":  # the NI watchdog was left armed, not reset, until it expired
            assert report["ni"]["watchdog_cleared_after_s"] >= 0.05
            assert value == SAFE_V  # put there by the watchdog's expiration state
        else:
            assert value != SAFE_V  # nothing could put it safe, and the log says so
    if driver in ("nidaqmx", "recipe") and report["ni"]["read_timeout_max_s"] is not None:
        assert report["ni"]["read_timeout_max_s"] < 0.05 or driver == "recipe"  # never longer than the watchdog
    if driver == "nidaqmx":
        assert report["ni"]["cleared_expiration"]  # an earlier run's expiry cleared at open


# --- a full disk ----------------------------------------------------------------------------------


@pytest.fixture
def small_disk(tmp_path):
    """A 300 KiB file system: a live run's log fills it in about a second."""
    mount = tmp_path / "small"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=300k", "tmpfs", str(mount)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {done.stderr.decode().strip()}")
    yield mount
    subprocess.run(["umount", "-l", str(mount)], capture_output=True)


@pytest.mark.parametrize("driver", ["nidaqmx", "uldaq", "labjack", "recipe"])
def test_a_full_disk_ends_the_run_safely_and_the_log_recovers_to_its_last_chunk(tmp_path, small_disk, driver):
    spec = {"nidaqmx": {"ni": {}}, "uldaq": {"ul": {}}, "labjack": {"ljm": {}}, "recipe": {"ni": {}, "ul": {}}}[driver]
    proc, report, log = _run(tmp_path, driver, spec, duration="4", log=small_disk / "run.mcap")
    assert proc.returncode == 74, proc.stderr
    lines = _said(proc.stderr)
    assert len(lines) == 1 and lines[0].startswith("pneumactl: error: disk full: "), proc.stderr
    assert str(log) in lines[0] and "outputs were put safe" in lines[0]
    assert _output_value(report, driver) == SAFE_V
    assert log.exists() and log.stat().st_size > 100_000  # what reached the disk is kept
    fixed = tmp_path / "fixed.mcap"
    rec = subprocess.run([sys.executable, "-m", "pneumactl", "log", "recover", str(log), "-o", str(fixed)],
                         capture_output=True, text=True, timeout=120, env=ENV)
    assert rec.returncode == 3, rec.stderr  # recovered, with data lost
    events = _events(fixed)
    assert events and "live run of mrac" in events[0]
    from pneumactl.log.reader import read_log

    run = read_log(fixed)
    assert len(run.channels["/rig/state"].rows) > 500  # a second of the run, up to the last complete chunk


def test_a_disk_full_before_the_run_starts_is_one_line_and_leaves_no_empty_log(tmp_path, small_disk):
    (small_disk / "filler").write_bytes(b"\0" * (300 * 1024))  # nothing left
    log = small_disk / "run.mcap"
    proc, report, _ = _run(tmp_path, "nidaqmx", {"ni": {}}, log=log)
    assert proc.returncode == 74, proc.stderr
    lines = _said(proc.stderr)
    assert len(lines) == 1 and lines[0].startswith("pneumactl: error: disk full: "), proc.stderr
    assert not log.exists()  # nothing of a run was in it
    assert report["ni"]["outputs"]["Dev1/ao0"] == SAFE_V  # written safe at open, never driven


def test_sim_on_a_full_disk_is_one_line_and_exit_74(tmp_path, small_disk):
    log = small_disk / "sim.mcap"
    proc = subprocess.run([sys.executable, "-m", "pneumactl", "sim", "mrac", "--scenario", "step-60mm", "-o",
                           str(log), "--set", "scenario.duration_s=20"], capture_output=True, text=True, timeout=300,
                          cwd=tmp_path, env=ENV)
    assert proc.returncode == 74, proc.stderr
    lines = _said(proc.stderr)
    assert lines[-1].startswith("pneumactl: error: disk full: ") and "Traceback" not in proc.stderr, proc.stderr
    assert sum(1 for ln in lines if ln.startswith("pneumactl: error")) == 1

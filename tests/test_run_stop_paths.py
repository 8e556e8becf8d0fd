"""Every way a live run can end leaves the valves safe, and the log's run_end says which:
a signal (SIGHUP, SIGQUIT as well as SIGINT, SIGTERM), an exception in the driver, the
log writer dying.  On the sim driver and a virtual clock, so the test is deterministic."""

import os
import signal
from pathlib import Path

import pytest
from test_run_live import VirtualClock, tolerant_rig

from pneumactl.control.registry import controller_spec
from pneumactl.hw.pacing import SleepSpinPacer
from pneumactl.hw.sim import SimDriver
from pneumactl.log import schemas
from pneumactl.log.reader import read_log
from pneumactl.rig.recipe import load_rig
from pneumactl.run.loop import StopRequest, install_signal_handlers, restore_signal_handlers, run_live
from pneumactl.sim.scenario import load_scenario

pytestmark = pytest.mark.realtime  # live runs on the wall clock: alone under xdist (conftest.py)

SAFE_V = 5.0  # festo-slt16's MPYE closed (ch. II A1)


class SignalAfter(SimDriver):
    """The sim rig; at a given cycle the process receives a real signal (as from a terminal)."""

    def __init__(self, *a, signal_at=None, sig=None, **k):
        super().__init__(*a, **k)
        self.signal_at, self.sig = signal_at, sig

    def read(self):
        if self.signal_at is not None and self.reads == self.signal_at:
            os.kill(os.getpid(), self.sig)
        return super().read()


class ReadFails(SimDriver):
    def read(self):
        if self.reads == 300:
            raise OSError("USB device disconnected")
        return super().read()


def _setup(tmp_path, driver_cls=SimDriver, **kw):
    r = load_rig(tolerant_rig(tmp_path))
    sc = load_scenario("step-60mm")
    ctrl = controller_spec(sc.controller).build(r, sc.controller_settings, sc.reference)
    clock = VirtualClock()
    drv = driver_cls(r, x0_m=ctrl.reference_at(0.0), seed=1, clock=clock,
                     pacer=SleepSpinPacer(clock=clock, sleep=clock.sleep), **kw)
    return r, sc, ctrl, drv, clock


def _outputs_safe_last(drv, log_path: Path):
    assert drv.last_written[-1][1] == SAFE_V  # the last command the rig received
    run = read_log(log_path)
    assert [e["message"] for e in run.events][-1] == "outputs safe: main at 5 V"
    return run


@pytest.mark.parametrize("sig", [signal.SIGHUP, signal.SIGQUIT, signal.SIGINT, signal.SIGTERM],
                         ids=lambda s: signal.Signals(s).name)
def test_a_signal_mid_run_ends_in_the_safe_state(tmp_path, sig):
    r, sc, ctrl, drv, clock = _setup(tmp_path, SignalAfter, signal_at=400, sig=sig)
    stop = StopRequest()
    previous = install_signal_handlers(stop)
    try:
        out = run_live(r, sc, ctrl, drv, tmp_path / "s.mcap", 5.0, stop, clock=clock)
    finally:
        restore_signal_handlers(previous)
    assert out.exit_status == "abort" and out.exit_code == 128 + sig
    assert signal.Signals(sig).name in out.reason
    run = _outputs_safe_last(drv, tmp_path / "s.mcap")
    end = run.metadata[schemas.RUN_END_METADATA]
    assert end["exit_status"] == "abort" and signal.Signals(sig).name in end["reason"]
    assert 395 <= out.samples <= 402  # stopped within a cycle or two of the signal


def test_a_driver_exception_ends_in_the_safe_state(tmp_path):
    r, sc, ctrl, drv, clock = _setup(tmp_path, ReadFails)
    out = run_live(r, sc, ctrl, drv, tmp_path / "e.mcap", 5.0, StopRequest(), clock=clock)
    assert out.exit_code == 1 and "USB device disconnected" in out.reason
    run = _outputs_safe_last(drv, tmp_path / "e.mcap")
    assert "USB device disconnected" in run.metadata[schemas.RUN_END_METADATA]["reason"]


def _writer_children() -> list[int]:
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            cmd = (d / "cmdline").read_bytes()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == os.getpid() and b"pneumactl.log.process_writer" in cmd:
            pids.append(int(d.name))
    return pids


class WriterKilled(SimDriver):
    """At a given cycle the log writer process is killed (OOM killer, a stray kill -9)."""

    def read(self):
        if self.reads == 250:
            for pid in _writer_children():
                os.kill(pid, signal.SIGKILL)
                os.waitid(os.P_PID, pid, os.WEXITED | os.WNOWAIT)  # dead before the loop goes on
        return super().read()


def test_the_log_writer_dying_ends_the_run_in_the_safe_state(tmp_path):
    r, sc, ctrl, drv, clock = _setup(tmp_path, WriterKilled)
    out = run_live(r, sc, ctrl, drv, tmp_path / "w.mcap", 5.0, StopRequest(), clock=clock)
    assert out.exit_code == 1 and "log writer died" in out.reason and "SIGKILL" in out.reason
    assert drv.last_written[-1][1] == SAFE_V
    assert out.samples < 400  # stopped at the next hand-over, not at the end of the 5 s


class NoWatchdog(SimDriver):
    """A rig whose analog outputs have no hardware watchdog (as a Measurement Computing board)."""

    watchdog = "none: uldaq boards have no output watchdog"


def test_a_run_without_an_output_watchdog_says_so_at_its_start(tmp_path):
    r, sc, ctrl, drv, clock = _setup(tmp_path, NoWatchdog)
    run_live(r, sc, ctrl, drv, tmp_path / "n.mcap", 0.2, StopRequest(), clock=clock)
    events = read_log(tmp_path / "n.mcap").events
    assert "output watchdog: none: uldaq" in events[0]["message"]
    assert any(e["level"] == schemas.WARNING and "no hardware output watchdog" in e["message"] for e in events[:3])

"""The live loop: the same controller objects as `pneumactl sim`, paced at the rig's
control rate through a driver, logged like a simulation plus `/loop/timing`.

Whatever happens — the duration ends, an interlock trips, a signal arrives, the
driver fails, the device goes away, the disk fills — the `finally` puts every output
safe (each on its own; what a device refused is logged with what still guards it)
before the driver closes, and the log is closed with `pneumactl.run_end`.  Nothing on
that path can raise past it.  The log writer only ever receives
blocks of rows; it never blocks the loop.
"""

from __future__ import annotations

import datetime as _dt
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import __version__
from ..control.measurement import P_A, P_B, X_M, MeasurementPipeline
from ..errors import EXIT_UNAVAILABLE, PneumactlError
from ..hw.base import SafeOutcome, close_quietly, put_safe
from ..log import schemas
from ..log.process_writer import ProcessLogWriter
from ..rig.scaling import scaling_table, volts_to_si
from .interlocks import Interlocks
from .loop_stats import LoopStats

TIMING_FIELDS = ("t_s", "period_s", "wake_error_s", "compute_s", "late", "missed")
HANDOVER_ROWS = 100  # rows per block handed to the writer (0.1 s at 1 kHz)


@dataclass
class StopRequest:
    """Set by a signal handler; read by the loop once per cycle."""

    signum: int = 0


@dataclass
class LiveOutcome:
    exit_status: str  # success | abort | fail
    reason: str
    exit_code: int
    samples: int
    late_cycles: int
    log_path: Path
    trip_latency_s: float | None = None  # from detecting a trip to the safe command written
    loop: LoopStats | None = None  # the cycles' timing, summarised as the run went
    outputs: SafeOutcome | None = None  # what the stop path's safe write achieved


def realtime_priority() -> callable:
    """Ask the OS for real-time scheduling of this process (SCHED_FIFO) on one core; a
    process without the privilege keeps its normal priority.  Returns the undo."""
    import os

    undo = []
    try:
        cpus = sorted(os.sched_getaffinity(0))
        if len(cpus) > 1:
            os.sched_setaffinity(0, {cpus[-1]})
            undo.append(lambda: os.sched_setaffinity(0, set(cpus)))
    except (AttributeError, OSError):
        pass
    try:
        policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
        undo.append(lambda: os.sched_setscheduler(0, policy, param))
    except (AttributeError, OSError, PermissionError):
        pass

    def restore():
        for f in reversed(undo):
            try:
                f()
            except OSError:
                pass

    return restore


# Every signal that would end the process stops the loop instead, so the outputs are put
# safe first: SIGINT (Ctrl-C), SIGTERM (kill, systemd), SIGHUP (the SSH session or terminal
# went away) and SIGQUIT (Ctrl-\\, whose default action dumps core).  Exit 128 + signal.
STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT") if hasattr(signal, n))


def install_signal_handlers(stop: StopRequest) -> dict:
    """Installed explicitly, since a process started in the background inherits SIGINT ignored."""
    def handler(signum, _frame):
        stop.signum = signum

    previous = {}
    for sig in STOP_SIGNALS:
        previous[sig] = signal.signal(sig, handler)
    return previous


def restore_signal_handlers(previous: dict) -> None:
    for sig, h in previous.items():
        signal.signal(sig, h)


class WriterDied(PneumactlError):
    """The log writer process is gone: nothing more of this run can be recorded (exit 74 when
    it stopped on a full disk)."""


class _Blocks:
    """Preallocated rows per channel, handed to the writer every HANDOVER_ROWS cycles."""

    def __init__(self, writer: ProcessLogWriter, channels: dict[str, tuple[str, ...]], stats: LoopStats):
        self.writer = writer
        self.rows = {t: np.zeros((HANDOVER_ROWS, len(f))) for t, f in channels.items()}
        self.n = 0
        self.total = 0
        self.stats = stats  # the summary's loop statistics, accumulated block by block

    def row(self, topic: str) -> np.ndarray:
        return self.rows[topic][self.n]

    def commit(self) -> None:
        self.n += 1
        self.total += 1
        if self.n == HANDOVER_ROWS:
            self.hand_over()

    def hand_over(self) -> None:
        if not self.writer.alive():
            failed = self.writer.failure()
            raise WriterDied(str(failed), failed.exit_code)
        if self.n:
            self.stats.add(self.rows[schemas.TIMING_TOPIC][:self.n])
            # copies, enqueues; the writer closes a chunk about once a second of wall time (RunLogWriter),
            # not at every hand-over: ten chunks a second kept ten chunk indexes a second in the
            # writer's memory for the summary (+6 MB an hour) and compressed worse
            self.writer.append_block({topic: rows[:self.n] for topic, rows in self.rows.items()})
        self.n = 0


def status_line(s: dict) -> str:
    """The live line on a terminal: pressures absolute (as logged), units on every number."""
    x_d = f"x_d {s['x_d'] * 1e3:7.2f} mm  " if s.get("x_d") is not None else ""  # (a position loop's)
    return (f" t {s.get('t', 0):7.2f} s  x {s.get('x', 0) * 1e3:7.2f} mm  {x_d}"
            f"p_a {s.get('p_a', 0) / 1e5:5.2f} bar abs  p_b {s.get('p_b', 0) / 1e5:5.2f} bar abs  "
            f"period {s.get('period', 0) * 1e6:6.0f} us  late {s.get('late', 0)}  ")


class _Display(threading.Thread):
    """A status line on stderr, a few times a second, from a snapshot the loop updates."""

    def __init__(self, snapshot: dict):
        super().__init__(daemon=True, name="pneumactl-display")
        self.snapshot, self.done = snapshot, threading.Event()

    def run(self) -> None:
        while not self.done.wait(0.25):
            sys.stderr.write("\r" + status_line(self.snapshot))
            sys.stderr.flush()

    def stop(self) -> None:
        self.done.set()
        self.join(timeout=1.0)
        sys.stderr.write("\n")


def live_channels(state_fields: tuple[str, ...], controller) -> dict[str, tuple[str, ...]]:
    """The channels of a live run's log: the measurements, the controller's own, the loop's timing."""
    return {schemas.STATE_TOPIC: state_fields,
            **{topic: ("t_s", *f) for topic, f in controller.log_channels.items()},
            schemas.TIMING_TOPIC: TIMING_FIELDS}


def run_live(rig, scenario, controller, driver, log_path: Path, duration_s: float, stop: StopRequest,
             display: bool = False, clock=time.perf_counter, notes: list[str] | tuple[str, ...] = ()) -> LiveOutcome:
    """Run until the duration ends, an interlock trips, a signal arrives or anything fails.

    Raises only before the run exists (the driver cannot open, the log cannot be started);
    from then on every ending is a LiveOutcome: the outputs are put safe (each on its own, what
    the device refused named in the log), the driver closed, the log closed with its run_end.
    ``notes`` go to the log as start events."""
    dt = 1.0 / rig.control_rate_hz
    names = driver.inputs
    table = scaling_table(rig, names)
    pipe = MeasurementPipeline(rig)
    if tuple(pipe.sensor_names) != tuple(names):
        raise ValueError("the driver's inputs must follow the recipe's sensors")
    interlocks = Interlocks(rig, names)
    raw = np.zeros(len(names))
    driver.open()
    try:  # from here on the device is open: whatever fails, it is put safe and closed before the error goes up
        start_ns = time.time_ns()
        meta = {"controller": controller.name, "rig": rig.name, "scenario": scenario.name, "driver": driver.name,
                "pneumactl_version": __version__,
                "start_time": _dt.datetime.fromtimestamp(start_ns / 1e9, _dt.timezone.utc).isoformat(),
                "start_time_ns": start_ns, "control_rate_hz": rig.control_rate_hz, "seed": scenario.seed,
                "duration_s": duration_s,
                "parameters": {"controller": controller.describe(),
                               "scenario": {e.key: e.value for e in scenario.entries},
                               "rig": {e.key: e.value for e in rig.entries}}}
        # in a child process: its encoding never takes the GIL from this loop
        writer = ProcessLogWriter(log_path, meta, {"rig.toml": ("application/toml", Path(rig.path).read_bytes()),
                                                   "scenario.toml": ("application/toml", scenario.text.encode())},
                                  start_time_ns=start_ns)
        writer.wait_open()  # a disk that is full before the run starts stops it here, valves never driven
    except BaseException:
        put_safe(driver)
        close_quietly(driver)
        raise
    channels = live_channels(pipe.fields, controller)
    stats = LoopStats(dt)
    blocks = _Blocks(writer, channels, stats)
    status, reason, code, latency = "success", "completed", 0, None
    snapshot: dict = {}
    shown = None
    restore_priority = None
    previous_switch = sys.getswitchinterval()
    import gc

    gc_was_enabled = gc.isenabled()
    t_last = 0.0  # the time of the latest cycle: the shutdown events come at or after it
    try:
        for topic, fields in channels.items():
            writer.add_channel(topic, fields, controller.name if topic.startswith("/controller/") else "")
        term_index = {topic: np.array([controller.term_names.index(f) for f in fields])
                      for topic, fields in controller.log_channels.items()}
        x_d_term = controller.term_names.index("x_d_m") if "x_d_m" in controller.term_names else None
        shown = _Display(snapshot) if display else None
        restore_priority = realtime_priority()  # after the writer process started: it keeps normal priority
        gc.collect()
        gc.disable()  # a full collection in a big process pauses for tens of ms: none during the loop
        sys.setswitchinterval(1e-4)  # let the loop thread take the GIL back quickly from the writer
        # warm up every compiled kernel of the control path outside the paced loop
        warm = np.full(len(names), 0.0)
        volts_to_si(warm, table, raw)
        Interlocks(rig, names).check(warm, pipe.update(raw, 0.0, dt), False, 0)  # a throwaway: state untouched
        controller.step(pipe.update(raw, 0.0, dt).copy(), dt)
        controller.reset()
        pipe.reset()
        watchdog = str(getattr(driver, "watchdog", "none (the driver does not say)"))
        writer.event(0.0, schemas.INFO, f"live run of {controller.name} on {rig.name} through {driver.name} started; "
                                        f"output watchdog: {watchdog}")
        for note in notes:  # what the command changed for this run (the sim driver's late-cycle limit)
            writer.event(0.0, schemas.INFO, note)
        if watchdog.startswith(("none:", "partial:")):
            writer.event(0.0, schemas.WARNING, f"no hardware output watchdog on every output ({watchdog})"
                         if watchdog.startswith("partial:") else f"no hardware output watchdog ({watchdog})")
        if shown:
            shown.start()
        t_prev = None
        driver.start(dt)
        t_start = clock()
        while True:
            if stop.signum:
                name = signal.Signals(stop.signum).name
                status, reason, code = "abort", f"stopped by {name}", 128 + stop.signum
                break
            cycle = driver.wait()
            t_wake = clock()
            t_last = cycle.t_s
            if cycle.t_s >= duration_s - 1e-9:
                break
            volts = driver.read()
            volts_to_si(volts, table, raw)
            step_dt = dt * (1 + cycle.missed)
            meas = blocks.row(schemas.STATE_TOPIC)
            meas[:] = pipe.update(raw, cycle.t_s, step_dt)
            trip = interlocks.check(volts, meas, cycle.late, cycle.missed)
            if trip is not None:
                t_trip = clock()
                tripped = put_safe(driver)
                latency = clock() - t_trip
                status, reason, code = "fail", f"interlock: {trip}", 1
                after = (f"outputs safe after {latency * 1e6:.0f} us" if tripped.ok
                         else f"outputs NOT confirmed safe ({'; '.join(tripped.refused)})")
                writer.event(cycle.t_s, schemas.ERROR, f"interlock tripped: {trip}; {after}")
                break
            command = controller.step(meas, step_dt)
            driver.write(command)
            t_done = clock()
            for topic, idx in term_index.items():
                r = blocks.row(topic)
                r[0] = cycle.t_s
                r[1:] = controller.terms[idx]
            timing = blocks.row(schemas.TIMING_TOPIC)
            period = t_wake - t_prev if t_prev is not None else dt
            timing[:] = (cycle.t_s, period, t_wake - (t_start + cycle.t_s), t_done - t_wake, float(cycle.late),
                         float(cycle.missed))
            t_prev = t_wake
            blocks.commit()
            snapshot.update(t=cycle.t_s, x=meas[X_M], p_a=meas[P_A], p_b=meas[P_B], period=period,
                            late=interlocks.late_total,
                            x_d=float(controller.terms[x_d_term]) if x_d_term is not None else None)
    except WriterDied as exc:
        status, reason, code = "fail", str(exc), exc.exit_code
    except BaseException as exc:  # a driver fault, a device gone, a bug: the same stop path
        status, reason = "fail", (str(exc) if isinstance(exc, PneumactlError) else f"{type(exc).__name__}: {exc}")
        code = exc.exit_code if isinstance(exc, PneumactlError) else 1
        _quietly(writer.event, t_last, schemas.FATAL, reason)
    finally:
        # whatever happened: every output safe before anything else, then the driver released
        outputs = put_safe(driver)
        notes = close_quietly(driver)
        t_end = max(t_last, blocks.total * dt)
        if status == "abort":
            _quietly(writer.event, t_end, schemas.WARNING, reason)
        _quietly(writer.event, t_end, schemas.INFO if outputs.ok else schemas.ERROR, outputs.text())
        for note in notes:
            _quietly(writer.event, t_end, schemas.WARNING, note)
        if not outputs.ok and code == 0:
            status, code = "fail", (EXIT_UNAVAILABLE if outputs.device_lost else 1)
            reason = outputs.text()
        sys.setswitchinterval(previous_switch)
        if restore_priority is not None:
            restore_priority()
        if gc_was_enabled:
            gc.enable()
        if shown:
            shown.stop()
        try:
            blocks.hand_over()
        except WriterDied as exc:
            if code == 0:
                status, reason, code = "fail", str(exc), exc.exit_code
        run_end = {"exit_status": status, "reason": reason, "samples": blocks.total,
                   "late_cycles": interlocks.late_total}
        if writer.alive():
            try:
                writer.close(run_end)
            except PneumactlError as exc:
                if code == 0:
                    status, reason, code = "fail", str(exc), exc.exit_code
        else:
            if code == 0:
                failed = writer.failure()
                status, reason, code = "fail", str(failed), failed.exit_code
            writer.abandon()
    return LiveOutcome(status, reason, code, blocks.total, interlocks.late_total, Path(log_path), latency, stats,
                       outputs)


def _quietly(call, *args) -> None:
    """A log call on the stop path: the writer may be gone; the stop path goes on."""
    try:
        call(*args)
    except Exception:
        pass

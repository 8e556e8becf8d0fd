"""One simulated run end to end: build, simulate, log, summarise.

The CLI and the sample-log generator call `run_simulation`; it writes the log
through the background writer as blocks are produced.
"""

from __future__ import annotations

import datetime as _dt
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from .. import __version__
from ..log import schemas
from ..log.writer import RunLogWriter
from .engine import Block, SimResult, build, simulate
from .scenario import Scenario


@dataclass
class RunOutcome:
    result: SimResult
    log_path: Path
    wall_s: float
    exit_status: str
    reason: str


# what reading a run's report back from its log holds per control sample at most: the columns
# `analyze` decodes for it (log_report.report_columns: 6 fields for a position loop), 8 bytes each
REPORT_BYTES_PER_STEP = 6 * 8


def run_simulation(scenario: Scenario, rig: str | None, log_path: Path,
                   on_progress: Callable[[int, int], None] | None = None, keep: bool = True) -> RunOutcome:
    """Simulate and log. ``keep=False`` streams: memory stays flat however long the run (the
    report is then read back from the log, `pneumactl sim` does so)."""
    t_wall = time.perf_counter()
    setup = build(scenario, rig)
    if not keep:
        from .engine import check_memory

        check_memory(setup, REPORT_BYTES_PER_STEP, "would need for its report")
    start_ns = time.time_ns()
    meta = {
        "controller": scenario.controller, "rig": setup.rig.name, "scenario": scenario.name, "driver": "sim",
        "pneumactl_version": __version__,
        "start_time": _dt.datetime.fromtimestamp(start_ns / 1e9, _dt.timezone.utc).isoformat(),
        "start_time_ns": start_ns, "control_rate_hz": setup.rig.control_rate_hz, "seed": scenario.seed,
        "duration_s": scenario.duration_s, "substep_rate_hz": setup.substeps * setup.rig.control_rate_hz,
        "parameters": setup.parameters(),
    }
    rig_text = Path(setup.rig.path).read_bytes()
    writer = RunLogWriter(log_path, meta, {"rig.toml": ("application/toml", rig_text),
                                           "scenario.toml": ("application/toml", scenario.text.encode())},
                          start_time_ns=start_ns)
    variant = scenario.controller
    for topic, fields in setup.channels.items():
        writer.add_channel(topic, fields, variant if topic.startswith("/controller/") else "")
    status, reason = "success", "completed"

    def on_block(block: Block) -> None:
        for t_s, level, message in block.events:
            writer.event(t_s, level, message)
        writer.append_block(block.rows)  # written in log-time order with the events (chunks close when full,
        # or after a second of wall time: a killed run loses at most that)
        if on_progress is not None:
            on_progress(block.done_steps, setup.n_steps)

    try:
        writer.event(0.0, schemas.INFO, f"simulation of {scenario.name} on {setup.rig.name} started")
        result = simulate(setup, on_block, keep=keep)
    except KeyboardInterrupt:
        status, reason = "abort", "interrupted"
        writer.close({"exit_status": status, "reason": reason, "samples": 0, "late_cycles": 0})
        raise
    n = result.samples
    if result.fault is not None:
        status, reason = "fail", result.fault
    else:
        writer.event(scenario.duration_s, schemas.INFO, "simulation finished")
    writer.close({"exit_status": status, "reason": reason, "samples": n, "late_cycles": 0})
    return RunOutcome(result, log_path, time.perf_counter() - t_wall, status, reason)

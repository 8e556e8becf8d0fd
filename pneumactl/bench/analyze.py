"""`pneumactl analyze` on a one-hour log, side by side with per-message decoding.

    python -m pneumactl.bench.analyze [--minutes 60] [--keep PATH]

Writes a synthetic log in the contract's format (1 kHz, the five channels of a
simulated MRAC run: 3.6 M samples per channel for the hour) through the run-log
writer, then prints: `pneumactl analyze` wall time and peak RSS (a fresh process)
against the size of the decoded arrays, and the time to read the same file message
by message with the mcap library's ROS 2 decoding (timed on the first minutes and
extrapolated, since a full pass takes minutes), with the speed ratio.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..log import schemas
from ..log.writer import RunLogWriter

CHANNELS = {
    schemas.STATE_TOPIC: ("t_s", "x_m", "xdot_m_s", "xddot_m_s2", "p_a_pa", "p_b_pa", "f_a_n", "f_ext_n", "y_m"),
    schemas.REFERENCE_TOPIC: ("t_s", "x_d_m", "xdot_d_m_s", "xddot_d_m_s2", "f_d_n", "fdot_d_n_s"),
    schemas.COMMAND_TOPIC: ("t_s", "u_v", "a_v_m2", "mdot_a_kg_s", "mdot_b_kg_s"),
    schemas.ESTIMATE_TOPIC: ("t_s", "f_v_hat_n_s_m", "f_cpos_hat_n", "f_cneg_hat_n", "s_n", "e_m", "e1_m_s", "u_eq_m2"),
    schemas.TRUTH_TOPIC: ("t_s", "x_m", "xdot_m_s", "p_a_pa", "p_b_pa", "f_friction_n", "mass_kg", "m_supply_kg"),
}


def synthetic_block(t: np.ndarray, rng) -> dict[str, np.ndarray]:
    """One block of a plausible MRAC step run: 0.3 Hz +-30 mm steps, first-order responses, noise."""
    phase = (t * 0.3) % 1.0
    x_d = np.where(phase >= 0.5, 0.03, -0.03)
    since = np.where(phase >= 0.5, phase - 0.5, phase) / 0.3
    x = x_d - np.sign(x_d) * 0.06 * np.exp(-since / 0.08) + rng.normal(0, 2e-6, t.size)
    out = {}
    for topic, fields in CHANNELS.items():
        rows = rng.normal(0, 1, (t.size, len(fields)))
        rows[:, 0] = t
        out[topic] = rows
    out[schemas.STATE_TOPIC][:, 1] = x
    out[schemas.REFERENCE_TOPIC][:, 1] = x_d
    out[schemas.TRUTH_TOPIC][:, 1] = x
    est = out[schemas.ESTIMATE_TOPIC]
    est[:, 1:4] = [10.0, 4.2, 4.1] + rng.normal(0, 0.01, (t.size, 3))
    return out


def write_log(path: Path, minutes: float) -> tuple[float, int]:
    n = int(minutes * 60_000)
    meta = {"controller": "mrac", "rig": "festo-slt16", "scenario": "synthetic-hour", "driver": "bench",
            "start_time_ns": "0", "duration_s": repr(n / 1000.0), "control_rate_hz": "1000.0"}
    w = RunLogWriter(path, meta, start_time_ns=0)
    for topic, fields in CHANNELS.items():
        w.add_channel(topic, fields, "mrac")
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for k in range(0, n, 1000):
        t = np.arange(k, min(k + 1000, n)) / 1000.0
        w.append_block(synthetic_block(t, rng))  # as `pneumactl sim` hands over its blocks: interleaved in time
        while w._queue.qsize() > 50:  # keep the writer's backlog (memory) bounded
            time.sleep(0.01)
    w.close({"exit_status": "success", "reason": "synthetic", "samples": n, "late_cycles": 0})
    return time.perf_counter() - t0, n


# the report of a log streamed whatever its size (log_report.analyze_file with no memory for a whole read)
STREAMED = ("import sys; from pneumactl.analyze.log_report import analyze_file, columns_for_run, to_json; "
            "from pneumactl.log.reader import read_metadata; p = sys.argv[1]; "
            "print(to_json(analyze_file(p, columns_for_run(read_metadata(p, 'pneumactl.run')), memory_bytes=0)))")


def time_analyze(path: Path, streamed: bool = False) -> tuple[float, float]:
    """Wall time and peak RSS of `pneumactl analyze --json` in a new process (``streamed``: the
    report in passes over the chunks, as for a log beyond ANALYZE_MEMORY_BYTES)."""
    cmd = ["-c", STREAMED, str(path)] if streamed else ["-m", "pneumactl", "analyze", str(path), "--json"]
    return run_measured([sys.executable, *cmd])


# runs a command as its own child and writes that child's peak RSS (kB) to a file: a child started
# by this process directly reports this process's peak as its own (Linux keeps the high-water mark
# of the memory a vfork-ed child execs away from), whatever it used itself
_PEAK_RSS = ("import os, sys\n"
             "pid = os.fork()\n"
             "if pid == 0:\n"
             "    os.execv(sys.argv[2], sys.argv[2:])\n"
             "_, status, usage = os.wait4(pid, 0)\n"
             "open(sys.argv[1], 'w').write(str(usage.ru_maxrss))\n"
             "sys.exit(os.waitstatus_to_exitcode(status))\n")


def run_measured(cmd: list[str]) -> tuple[float, float]:
    """Wall time and the command's own peak RSS in bytes."""
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "peak_kb"
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", _PEAK_RSS, str(out), *cmd], check=True, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        return wall, float(out.read_text()) * 1024.0


def time_per_message(path: Path, seconds_of_log: float) -> tuple[float, int]:
    """Decode messages one by one with the mcap library (ROS 2 decoder) for a time window."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    end_ns = int(seconds_of_log * 1e9)
    count = 0
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        t0 = time.perf_counter()
        for _schema, _channel, message, decoded in reader.iter_decoded_messages(
                topics=list(CHANNELS), ending_before=end_ns, log_time_order=False):
            count += 1
        wall = time.perf_counter() - t0
    return wall, count


SIM_LOGS = (("mrac", "step-60mm"), ("hop-energetic", "hop-case-2"))  # the real one-hour logs


def write_sim_log(path: Path, controller: str, scenario: str, seconds: float) -> float:
    """A real `pneumactl sim` log of ``seconds`` (its report read back as the CLI does); the sim's peak RSS, bytes."""
    return run_measured([sys.executable, "-m", "pneumactl", "sim", controller, "--scenario", scenario,
                         "--set", f"scenario.duration_s={seconds:g}", "-o", str(path), "--force"])[1]


def measure(tiny: bool = False) -> list:
    """The table rows of this benchmark (`python -m pneumactl.bench`); tiny: a 15 s log, for the test."""
    from .table import Row

    minutes, decode_s, rounds = (0.25, 2.0, 1) if tiny else (60.0, 60.0, 3)
    with tempfile.TemporaryDirectory() as d:
        path, half = Path(d) / "log.mcap", Path(d) / "half.mcap"  # (half: is analyze linear in the log?)
        _, n = write_log(path, minutes)
        write_log(half, minutes / 2.0)
        walls, rates, rss, halves = [], [], 0.0, []
        for _ in range(rounds):  # alternate, so that all see the same machine
            wall, peak = time_analyze(path)
            walls.append(wall)
            rss = max(rss, peak)
            dec_wall, dec_count = time_per_message(path, decode_s)
            rates.append(dec_count / dec_wall)
            halves.append(time_analyze(half)[0])
        wall, rate, half_s = statistics.median(walls), statistics.median(rates), statistics.median(halves)
        per_message_s = n * len(CHANNELS) / rate
        size = f"{minutes:g}-minute synthetic log"
        rows = [Row("analyze", f"pneumactl analyze --json of a {size} (new process)", wall, "s",
                    "<= 2.5" if minutes == 60 else ""),
                Row("analyze", f"analyze against the mcap library's per-message decoding, {size}",
                    per_message_s / wall, "x", ">= 40", "per-message decoding, s", per_message_s),
                Row("analyze", f"analyze's peak RSS, {size}", rss / 1e6, "MB"),
                Row("analyze", f"analyze of the {size} against half of it (linear: 2, less the start-up)",
                    wall / half_s, "x", "<= 2.2" if minutes == 60 else "", "half the log, s", half_s)]
        path.unlink()  # (a gigabyte of disk at a time)
        half.unlink()
        for controller, scenario in SIM_LOGS:
            sim_log = Path(d) / f"{controller}.mcap"
            sim_rss = write_sim_log(sim_log, controller, scenario, minutes * 60.0)
            if controller == "mrac":  # the sim's memory, flat in the run's length (its report streamed beyond 10 minutes)
                short = write_sim_log(Path(d) / "short.mcap", controller, scenario, 600.0) if minutes > 10 else sim_rss
                (Path(d) / "short.mcap").unlink(missing_ok=True)
            if controller == "mrac":
                rows.append(Row("analyze", f"pneumactl sim {controller} peak RSS, {minutes:g} minutes against "
                                f"{min(10.0, minutes):g}", (sim_rss / short - 1.0) * 100.0, "% growth",
                                "<= 10" if minutes >= 60 else "", f"{min(10.0, minutes):g} minutes, MB", short / 1e6))
            timed, streamed = [], []
            for _ in range(rounds):  # (alternated: both see the same machine)
                timed.append(time_analyze(sim_log))
                streamed.append(time_analyze(sim_log, streamed=True))
            whole_s = statistics.median(w for w, _ in timed)
            what = f"a {minutes:g}-minute `sim {controller} --scenario {scenario}` log"
            rows += [Row("analyze", f"pneumactl analyze --json of {what}", whole_s, "s", "<= 2.5" if minutes == 60 else ""),
                     Row("analyze", f"the same report streamed (passes over the chunks, as a longer log is): "
                         f"its time against the whole read's, {what}", statistics.median(w for w, _ in streamed) / whole_s,
                         "x", "", "whole read, s", whole_s),
                     Row("analyze", f"peak RSS of the streamed report against the whole read's, {what}",
                         max(p for _, p in streamed) / 1e6, "MB", "", "whole read, MB", max(p for _, p in timed) / 1e6)]
            sim_log.unlink()
    return rows


def _stop_on_sigterm() -> None:
    """SIGTERM unwinds like Ctrl-C, so the gigabyte log in the temporary folder is removed."""
    import signal

    def stop(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=60.0, help="length of the synthetic log")
    ap.add_argument("--decode-seconds", type=float, default=60.0, help="log seconds decoded message by message")
    ap.add_argument("--keep", type=Path, help="write the log here and keep it")
    ap.add_argument("--reuse", type=Path, help="use this log (written by an earlier --keep) instead of writing one")
    ap.add_argument("--rounds", type=int, default=3, help="alternations of analyze and per-message decoding")
    a = ap.parse_args(argv)
    _stop_on_sigterm()
    with tempfile.TemporaryDirectory() as d:  # removed however the benchmark ends but SIGKILL
        if a.reuse:
            path, gen_s, n = a.reuse, float("nan"), int(a.minutes * 60_000)
        else:
            path = a.keep or Path(d) / "hour.mcap"
            gen_s, n = write_log(path, a.minutes)
        size = path.stat().st_size
        from ..analyze.log_report import NEEDED_COLUMNS
        from ..log.reader import read_log

        all_bytes = n * sum(len(f) for f in CHANNELS.values()) * 8
        # what analyze decodes: its columns of three channels, plus a log-time column each
        decoded_bytes = n * sum(len(c) + 1 for c in NEEDED_COLUMNS.values()) * 8
        walls, rates, rss = [], [], 0.0
        for _ in range(max(1, a.rounds)):  # alternate, so that both see the same machine
            wall, peak = time_analyze(path)
            walls.append(wall)
            rss = max(rss, peak)
            dec_wall, dec_count = time_per_message(path, a.decode_seconds)
            rates.append(dec_count / dec_wall)
        wall, rate = statistics.median(walls), statistics.median(rates)
        t0 = time.perf_counter()
        full = read_log(path)
        full_s = time.perf_counter() - t0
        del full
        total_messages = n * len(CHANNELS)
        projected = total_messages / rate
        written = f"written in {gen_s:.0f} s" if gen_s == gen_s else "reused"
        print(f"log: {a.minutes:g} min at 1 kHz, {n} samples x {len(CHANNELS)} channels, {size / 1e9:.2f} GB on disk "
              f"({written})")
        print(f"pneumactl analyze (new process, --json), median of {len(walls)} "
              f"({min(walls):.2f}-{max(walls):.2f} s): {wall:.2f} s wall (target <= 5 s for the hour), peak RSS "
              f"{rss / 1e9:.2f} GB = {rss / decoded_bytes:.2f} x the arrays it decodes ({decoded_bytes / 1e9:.2f} GB: "
              f"the columns its report reads; target <= 3 x)")
        print(f"  reading every field of every channel ({all_bytes / 1e9:.2f} GB of arrays) in-process: {full_s:.2f} s")
        print(f"  = {total_messages / full_s / 1e6:.2f} M messages/s ({n / full_s / 1e6:.2f} M samples/s per channel)")
        print(f"mcap per-message decoding, median of {len(rates)}: {rate / 1e3:.0f} k messages/s over the first "
              f"{a.decode_seconds:g} s of log "
              f"-> {projected:.0f} s for the whole file")
        print(f"analyze is {projected / wall:.0f} x faster than per-message decoding (target >= 10 x)")


if __name__ == "__main__":
    main()

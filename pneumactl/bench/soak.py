"""A live run for a long time: does anything grow with its length?

    python -m pneumactl.bench.soak [--minutes 60]

Runs `pneumactl run mrac --scenario sine-0.5hz` at 1 kHz on the embedded sim driver for the
given minutes, samples the resident memory (RSS) of the run process and of its log-writer child
every few seconds, then reads the run's own `/loop/timing` and prints, per minute, RSS and the
loop period error p50 / p99 and late share — with the first and the last minute side by side.
Targets (issue 23) for 60 minutes: RSS growth under 5 %, the last minute's p99 and late share
within 1.5x of the first's.  Leave the machine to it: another live loop (a test run's) on the
same core at the same real-time priority starves this one, and the piston runs into its stop.  The rig is festo-slt16 with its late-cycle interlock widened (a
copy in the temporary folder), so that a shared machine's hiccup does not end the soak early.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SAMPLE_EVERY_S = 5.0


def rss_mb(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def writer_child(pid: int) -> int | None:
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid and b"process_writer" in (d / "cmdline").read_bytes():
                return int(d.name)
        except (OSError, ValueError, IndexError):
            continue
    return None


def tolerant_rig(folder: Path) -> Path:
    from ..rig.recipe import recipes_dir

    text = (recipes_dir() / "rigs" / "festo-slt16.toml").read_text()
    old = "max_consecutive_late_cycles = 25"
    assert old in text
    path = folder / "festo-slt16-soak.toml"
    path.write_text(text.replace(old, "max_consecutive_late_cycles = 100000"))
    return path


def per_minute(log: Path, dt: float = 1e-3) -> list[dict]:
    from ..log.reader import read_log

    run = read_log(log, columns={"/loop/timing": ("t_s", "period_s", "late", "missed")})
    rows = run.channels["/loop/timing"].rows
    t, period, late = rows[:, 0], rows[:, 1], rows[:, 2] + rows[:, 3]
    out = []
    for m in range(int(t[-1] // 60) + 1):
        sel = (t >= 60 * m) & (t < 60 * (m + 1))
        if sel.sum() < 100:
            continue
        err = np.abs(period[sel][1:] - dt) * 1e6
        out.append({"minute": m + 1, "p50_us": float(np.percentile(err, 50)), "p99_us": float(np.percentile(err, 99)),
                    "late_share": float(np.mean(late[sel] > 0))})
    return out


def soak(minutes: float, keep: bool = False, say=print, every_s: float = SAMPLE_EVERY_S) -> dict:
    """Run the live soak; its RSS samples (s, run MB, writer MB), per-minute timing and outcome."""
    seconds = minutes * 60.0
    with tempfile.TemporaryDirectory(prefix="pneumactl-soak-") as tmp:
        d = Path(tmp)
        log = d / "soak.mcap"
        cmd = [sys.executable, "-m", "pneumactl", "run", "mrac", "--scenario", "sine-0.5hz", "--rig", str(tolerant_rig(d)),
               "--duration", f"{seconds:g}", "-o", str(log), "--json"]
        say(f"soak: {' '.join(cmd[2:])}")
        # the run's output to files, read at its end: a pipe nobody reads until then fills and blocks it
        out_file, err_file = (d / "run.out").open("w+"), (d / "run.err").open("w+")
        proc = subprocess.Popen(cmd, stdout=out_file, stderr=err_file, text=True)
        t0 = time.monotonic()
        samples = []  # (s since start, run MB, writer MB)
        writer = None
        while proc.poll() is None:
            time.sleep(every_s)
            writer = writer or writer_child(proc.pid)
            samples.append((time.monotonic() - t0, rss_mb(proc.pid), rss_mb(writer) if writer else float("nan")))
            if len(samples) % 12 == 0:
                s = samples[-1]
                say(f"  {s[0] / 60:5.1f} min  run {s[1]:6.1f} MB  writer {s[2]:6.1f} MB")
        proc.wait()
        out_file.seek(0)
        err_file.seek(0)
        out, err = out_file.read(), err_file.read()
        out_file.close()
        err_file.close()
        summary = json.loads(out) if out.strip().startswith("{") else {}
        say(f"run: exit {proc.returncode}, {summary.get('exit_status')} ({summary.get('reason')}), "
            f"{summary.get('samples')} cycles")
        if err.strip():
            say("stderr: " + err.strip().splitlines()[-1])
        minutes = per_minute(log)
        if keep:
            kept = Path.cwd() / log.name
            log.replace(kept)
            say(f"log kept: {kept}")
    # the loop's own first and last minute: the run's read-back of its log afterwards (the report)
    # is not the loop's memory
    live = [s for s in samples if not np.isnan(s[1]) and s[0] <= seconds] or samples[:1] or [(0.0, np.nan, np.nan)]
    first = [s for s in live if 60.0 <= s[0] < 120.0] or live[:1]
    last = [s for s in live if s[0] >= seconds - 60.0] or live[-1:]
    return {"returncode": proc.returncode, "minutes": minutes,
            "rss_first": float(np.median([s[1] for s in first])), "rss_last": float(np.median([s[1] for s in last])),
            "wr_first": float(np.nanmedian([s[2] for s in first])) if first else np.nan,
            "wr_last": float(np.nanmedian([s[2] for s in last])) if last else np.nan}


def measure(tiny: bool = False) -> list:
    """The table rows of this benchmark (`python -m pneumactl.bench`): a live run's memory and timing,
    its first minute beside its last (tiny: a few seconds, one sample)."""
    from .table import Row

    minutes = 0.1 if tiny else 3.0
    out = soak(minutes, say=lambda text: None, every_s=0.5 if tiny else SAMPLE_EVERY_S)
    rows = [Row("soak", f"live run RSS, first to last minute of {minutes:g} min",
                (out["rss_last"] / out["rss_first"] - 1) * 100, "% growth", "<= 5", "first minute, MB",
                out["rss_first"])]
    m = out["minutes"]
    if len(m) >= 2:
        rows.append(Row("soak", "loop period error p99, last minute against the first", m[-1]["p99_us"] / m[0]["p99_us"],
                        "x", "<= 1.5", "first minute p99, us", m[0]["p99_us"]))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--keep", action="store_true", help="keep the run's log (printed path)")
    args = ap.parse_args(argv)
    out = soak(args.minutes, args.keep, say=lambda text: print(text, flush=True))
    minutes, rss_first, rss_last = out["minutes"], out["rss_first"], out["rss_last"]
    wr_first, wr_last = out["wr_first"], out["wr_last"]
    print("\nminute  p50 [us]  p99 [us]  late [%]")
    for m in minutes:
        print(f"{m['minute']:6d}  {m['p50_us']:8.1f}  {m['p99_us']:8.1f}  {m['late_share'] * 100:8.3f}")
    if len(minutes) >= 2:
        a, b = minutes[0], minutes[-1]
        print("\nfirst vs last minute, side by side (targets: RSS growth < 5 %, p99 and late share within 1.5x):")
        print(f"  run RSS     {rss_first:7.1f} MB -> {rss_last:7.1f} MB  ({(rss_last / rss_first - 1) * 100:+.1f} %)")
        print(f"  writer RSS  {wr_first:7.1f} MB -> {wr_last:7.1f} MB  ({(wr_last / wr_first - 1) * 100:+.1f} %)")
        print(f"  p99         {a['p99_us']:7.1f} us -> {b['p99_us']:7.1f} us  (x{b['p99_us'] / a['p99_us']:.2f})")
        ratio = (b["late_share"] / a["late_share"]) if a["late_share"] > 0 else float("nan")
        print(f"  late share  {a['late_share'] * 100:7.3f} %  -> {b['late_share'] * 100:7.3f} %   (x{ratio:.2f})")
    return 0 if out["returncode"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())

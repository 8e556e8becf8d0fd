"""Every benchmark, one table: `python -m pneumactl.bench [--tiny] [--only sim,analyze,...]
[--markdown FILE] [--json FILE]`.

Runs sim, analyze, loop, study, identify, soak and compile one after another (each measures its own figures
side by side with their anchors in the same run), then prints one Markdown table — measure, value,
target, whether it meets it, the ratio to its anchor — and writes it and a JSON copy where asked.
The full run takes about 10 minutes on a 2-core machine; leave the machine alone meanwhile (the
loop rows time a live 1 kHz loop). `--tiny` runs each on a second's worth of work: the test suite
does, so that no benchmark can rot.
"""

from __future__ import annotations

import argparse
import importlib
import platform
import sys
import time
from pathlib import Path

BENCHMARKS = ("sim", "analyze", "loop", "study", "identify", "soak", "compile")


def run(names=BENCHMARKS, tiny: bool = False, say=print) -> list:
    rows = []
    for name in names:
        t0 = time.perf_counter()
        say(f"pneumactl.bench.{name} ...")
        rows += importlib.import_module(f"pneumactl.bench.{name}").measure(tiny=tiny)
        say(f"pneumactl.bench.{name}: {time.perf_counter() - t0:.0f} s")
    return rows


def main(argv: list[str] | None = None) -> int:
    from .. import __version__
    from .table import markdown, to_json

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tiny", action="store_true", help="a second's worth of each (a smoke test, not a measurement)")
    ap.add_argument("--only", default=",".join(BENCHMARKS), help="comma-separated: " + ", ".join(BENCHMARKS))
    ap.add_argument("--markdown", type=Path, help="write the table here too")
    ap.add_argument("--json", type=Path, help="write the rows as JSON here")
    a = ap.parse_args(argv)
    names = [n.strip() for n in a.only.split(",") if n.strip()]
    unknown = [n for n in names if n not in BENCHMARKS]
    if unknown:
        ap.error(f"--only: no benchmark {', '.join(unknown)} (known: {', '.join(BENCHMARKS)})")
    rows = run(names, a.tiny, say=lambda text: print(text, file=sys.stderr, flush=True))
    meta = {"pneumactl_version": __version__, "machine": f"{platform.machine()}, {_cores()} cores",
            "python": platform.python_version(), "tiny": a.tiny, "date": time.strftime("%Y-%m-%d")}
    title = f"pneumactl {__version__} benchmarks, {meta['date']}, {meta['machine']}" + (" (tiny)" if a.tiny else "")
    table = markdown(rows, title, judge=not a.tiny)
    print(table)
    if a.markdown:
        a.markdown.write_text(table)
    if a.json:
        a.json.write_text(to_json(rows, meta, judge=not a.tiny))
    return 0


def _cores() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


if __name__ == "__main__":
    sys.exit(main())

"""Every benchmark runs (on a tiny size, so none can rot) and fills the aggregate table:
`python -m pneumactl.bench --tiny`. No timing is asserted: the figures are the benchmark's to report."""

import json
import math
import subprocess
import sys

import pytest


@pytest.mark.realtime  # its loop and soak benchmarks run the live 1 kHz loop: alone, or another test's load trips it
def test_every_benchmark_runs_tiny_and_fills_the_table(tmp_path):
    out = tmp_path / "bench.json"
    result = subprocess.run([sys.executable, "-m", "pneumactl.bench", "--tiny", "--json", str(out),
                             "--markdown", str(tmp_path / "bench.md")],
                            capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    data = json.loads(out.read_text())
    from pneumactl.bench.__main__ import BENCHMARKS

    assert {r["benchmark"] for r in data["rows"]} == set(BENCHMARKS) and data["tiny"] is True
    for r in data["rows"]:
        assert math.isfinite(r["value"]), (r, result.stderr[-2000:])  # (a live run that stopped says why there)
        assert r["ratio"] is None or math.isfinite(r["ratio"]), r
    table = (tmp_path / "bench.md").read_text()
    assert table.count("\n| ") == len(data["rows"]) + 1  # a header and one line per row
    assert {p.name for p in tmp_path.iterdir()} == {"bench.json", "bench.md"}  # nothing left in the working folder


def test_an_unknown_benchmark_is_a_usage_error():
    result = subprocess.run([sys.executable, "-m", "pneumactl.bench", "--only", "bogus"], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 2 and "no benchmark bogus" in result.stderr

"""Benchmarks: `python -m pneumactl.bench.sim` (numbers for the closing notes)."""

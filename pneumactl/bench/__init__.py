"""Benchmarks: `python -m pneumactl.bench` runs them all into one table; `python -m pneumactl.bench.<name>`
(sim, analyze, loop, study, identify, soak) runs one with its own detail."""

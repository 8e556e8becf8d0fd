"""Studies over many simulated runs: `tune` (optimisation) and `sweep` (Monte-Carlo and grids)."""

"""The fixed-step simulation engine, simulated sensors and scenarios."""

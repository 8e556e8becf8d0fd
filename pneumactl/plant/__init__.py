"""Plants built from the physics core."""

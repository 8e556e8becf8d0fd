"""Rig recipes: schema, loading, frozen parameters."""

"""The dissertation as checked claims: `pneumactl paper list` and `pneumactl paper check`."""

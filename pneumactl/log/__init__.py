"""MCAP run logs: schemas, writer, reader."""

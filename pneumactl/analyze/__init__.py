"""Metrics and reports from run logs."""

"""Hybrid pose-force control, limits, watchdogs, bias and gravity compensation."""

"""Helpers for the end-to-end driver tests: read a stream for a bounded time."""
from __future__ import annotations

import time

from drivers import SensorTimeout


def read_until(sensor, last_seq: int, limit_s: float = 5.0, timeout: float = 1.0) -> list:
    """Samples read until one with seq >= last_seq (or the time limit, or a timeout). The
    timeout is patience, not a check: on a loaded machine a read waited over 0.2 s while the
    emulated stream went on complete (1 run in 6 with two busy processes on two cores)."""
    samples = []
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        try:
            sample = sensor.read(timeout=timeout)
        except SensorTimeout:
            break
        samples.append(sample)
        if sample.seq >= last_seq:
            break
    return samples


def drain(sensor, timeout: float = 0.05):
    """Read until the sensor times out; the last sample read, or None (bounded)."""
    last = None
    for _ in range(100_000):
        try:
            last = sensor.read(timeout=timeout)
        except SensorTimeout:
            return last
    raise AssertionError("sensor never went quiet")

"""Tick pacing: a fixed-period scheduler for real time, and lockstep for simulation."""
from __future__ import annotations

import time


class Lockstep:
    """No waiting: the sensor paces the loop. A lockstep simulation advances one period per read,
    so the loop runs as fast as the computer allows; a device streaming at the control rate blocks
    each read until its next sample, which keeps the loop on the device's clock with no backlog
    building up behind a fixed-period timer."""

    overruns = 0

    def __init__(self, rate_hz: float):
        self.period_s = 1.0 / rate_hz

    def start(self) -> None:
        pass

    def wait(self) -> None:
        pass


class FixedRate:
    """Releases one tick per period on the monotonic clock (for a simulation run in real time, or
    a sensor that is polled or samples faster than the loop). A tick that starts more than a period
    late counts as an overrun, and the schedule restarts from now instead of bursting to catch up.
    Sleeps until `spin_s` before the deadline, then spins, since sleep wakes up late."""

    def __init__(self, rate_hz: float, spin_s: float = 2e-4):
        if not rate_hz > 0:
            raise ValueError(f"FixedRate: rate_hz must be > 0, got {rate_hz!r}")
        self.period_s = 1.0 / rate_hz
        self.spin_s = spin_s
        self.overruns = 0
        self._next = None

    def start(self) -> None:
        self._next = time.perf_counter()

    def wait(self) -> None:
        if self._next is None:
            self.start()
        now = time.perf_counter()
        if now - self._next > self.period_s:
            self.overruns += 1
            self._next = now
        else:
            if self._next - now > self.spin_s:
                time.sleep(self._next - now - self.spin_s)
            while time.perf_counter() < self._next:
                pass
        self._next += self.period_s

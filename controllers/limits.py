"""Limits on what the controller commands and the force watchdog on what the sensor measures."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class ForceLimitExceeded(RuntimeError):
    """The force watchdog tripped: the measured contact wrench stayed above its limit."""


def _positive(owner: str, name: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{owner}.{name} must be a finite value > 0, got {value!r}")
    return value


@dataclass(frozen=True)
class Limits:
    """Bounds on the commanded motion and wrench.

    max_speed [m/s] and max_angular_speed [rad/s] bound the commanded twist (norms);
    max_force [N] and max_torque [N m] bound the wrench set-point (norms, task frame);
    max_force_rate [N/s] and max_torque_rate [N m/s] bound how fast the wrench set-point may change,
    so a new skill's force target is ramped in rather than stepped;
    max_lead [m] bounds how far the commanded position may run ahead of the measured one.
    """

    max_speed: float = 0.05
    max_angular_speed: float = 0.5
    max_force: float = 40.0
    max_torque: float = 4.0
    max_force_rate: float = 200.0
    max_torque_rate: float = 20.0
    max_lead: float = 0.005

    def __post_init__(self):
        for name in ("max_speed", "max_angular_speed", "max_force", "max_torque",
                     "max_force_rate", "max_torque_rate", "max_lead"):
            _positive("Limits", name, getattr(self, name))

    def as_array(self) -> np.ndarray:
        """The bounds the compiled step reads, in its order."""
        return np.array([self.max_force, self.max_torque, self.max_force_rate,
                         self.max_torque_rate, self.max_angular_speed])


class ForceWatchdog:
    """Trips when the contact force or torque norm exceeds its limit for `samples` ticks in a row.

    A few consecutive samples are required so that a single corrupted reading does not stop the
    arm, while a real excess (a collision, a jam) stops it within a few milliseconds.
    """

    def __init__(self, max_force: float = 80.0, max_torque: float = 8.0, samples: int = 3):
        self.max_force = _positive("ForceWatchdog", "max_force", max_force)
        self.max_torque = _positive("ForceWatchdog", "max_torque", max_torque)
        if int(samples) != samples or samples < 1:
            raise ValueError(f"ForceWatchdog.samples must be an integer >= 1, got {samples!r}")
        self.samples = int(samples)
        self._over = 0

    def reset(self) -> None:
        self._over = 0

    def check(self, wrench: np.ndarray, t: float) -> None:
        """Raise ForceLimitExceeded, naming the excess, once it has lasted `samples` ticks."""
        fx, fy, fz, mx, my, mz = np.asarray(wrench, float).tolist()
        force = math.sqrt(fx * fx + fy * fy + fz * fz)
        torque = math.sqrt(mx * mx + my * my + mz * mz)
        if force <= self.max_force and torque <= self.max_torque:
            self._over = 0
            return
        self._over += 1
        if self._over >= self.samples:
            raise ForceLimitExceeded(
                f"force watchdog at t={t:.3f} s: |F| = {force:.1f} N (limit {self.max_force:g} N), "
                f"|M| = {torque:.2f} N m (limit {self.max_torque:g} N m) for {self._over} samples")

"""Limits on what the controller commands and the force watchdog on what the sensor measures."""
from __future__ import annotations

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

    def clip_twist(self, twist: np.ndarray, max_speed: float | None = None) -> tuple[np.ndarray, bool]:
        """The twist scaled into the speed limits, and whether it had to be scaled."""
        out = np.array(twist, dtype=float)
        saturated = False
        for part, bound in ((slice(0, 3), max_speed or self.max_speed),
                            (slice(3, 6), self.max_angular_speed)):
            norm = np.linalg.norm(out[part])
            if norm > bound:
                out[part] *= bound / norm
                saturated = True
        return out, saturated

    def clip_wrench(self, wrench: np.ndarray) -> np.ndarray:
        out = np.array(wrench, dtype=float)
        for part, bound in ((slice(0, 3), self.max_force), (slice(3, 6), self.max_torque)):
            norm = np.linalg.norm(out[part])
            if norm > bound:
                out[part] *= bound / norm
        return out

    def ramp_wrench(self, current: np.ndarray, target: np.ndarray, dt: float) -> np.ndarray:
        """One step of `current` towards `target` at the wrench-rate limits."""
        step = np.asarray(target, float) - current
        out = np.array(current, dtype=float)
        for part, rate in ((slice(0, 3), self.max_force_rate), (slice(3, 6), self.max_torque_rate)):
            norm = np.linalg.norm(step[part])
            bound = rate * dt
            out[part] += step[part] * (bound / norm if norm > bound else 1.0)
        return out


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
        force = float(np.linalg.norm(wrench[:3]))
        torque = float(np.linalg.norm(wrench[3:]))
        if force <= self.max_force and torque <= self.max_torque:
            self._over = 0
            return
        self._over += 1
        if self._over >= self.samples:
            raise ForceLimitExceeded(
                f"force watchdog at t={t:.3f} s: |F| = {force:.1f} N (limit {self.max_force:g} N), "
                f"|M| = {torque:.2f} N m (limit {self.max_torque:g} N m) for {self._over} samples")

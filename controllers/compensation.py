"""Bias tare and gravity compensation of the tool carried by the force-torque sensor.

The sensor reads, in its own frame, the wrench the tool and the environment exert on it plus an
offset that drifts. The tool's weight moves with the arm's orientation, so it is modelled, not tared:
    raw = offset + gravity(R) + contact.
A tare estimates `offset = raw - gravity(R)` at a moment without contact; afterwards
`contact = raw - offset - gravity(R)` at any orientation.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

GRAVITY = 9.81  # m/s^2, along -z of the base frame


@dataclass(frozen=True)
class ToolLoad:
    """The tool mounted on the sensor: mass [kg] and centre of mass [m] in the sensor frame."""

    mass: float = 0.0
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        if not np.isfinite(self.mass) or self.mass < 0:
            raise ValueError(f"ToolLoad.mass must be a finite mass >= 0 kg, got {self.mass!r}")
        if len(self.com) != 3 or not np.all(np.isfinite(self.com)):
            raise ValueError(f"ToolLoad.com must be three finite coordinates, got {self.com!r}")

    def wrench(self, sensor_rotation: np.ndarray) -> np.ndarray:
        """The tool's weight as seen by the sensor whose orientation in the base is `sensor_rotation`."""
        force = sensor_rotation.T @ np.array([0.0, 0.0, -self.mass * GRAVITY])
        return np.concatenate([force, np.cross(np.asarray(self.com, float), force)])


@dataclass
class Compensator:
    """The tool load and the sensor offset; the controller subtracts both from every reading
    (`controllers.kernels.contact_wrench_base`)."""

    tool: ToolLoad = field(default_factory=ToolLoad)
    offset: np.ndarray = field(default_factory=lambda: np.zeros(6))

    def tare(self, raw_wrench: np.ndarray, sensor_rotation: np.ndarray) -> None:
        """Take the current reading as free of contact (call only when nothing touches the tool)."""
        self.offset = np.asarray(raw_wrench, float) - self.tool.wrench(sensor_rotation)

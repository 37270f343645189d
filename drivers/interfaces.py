"""The driver interfaces every back-end implements: a force-torque sensor and a Cartesian arm.

The executor and the controller only see these types, so a JR3 over CAN, a JR3 over UDP and the
simulated world are interchangeable.
"""
from __future__ import annotations

import abc
from dataclasses import dataclass, field

import numpy as np


class DriverError(RuntimeError):
    """A driver could not be opened, configured or used."""


class SensorTimeout(DriverError):
    """No complete sample arrived within the requested timeout."""


class SensorFault(DriverError):
    """The sensor reports a fault (not ready, saturated, error status)."""


@dataclass(frozen=True)
class WrenchSample:
    """One force-torque reading in the sensor frame.

    t: seconds on the driver's monotonic clock; force [N] and torque [N m] as float arrays of 3;
    seq: the sample counter (monotonic, gaps mean dropped samples); status: device flags, 0 = ok;
    wrench: force then torque (6,), read-only, shared by the controller, the plugins and the
    recorder of the tick (built from force and torque when not given; `from_wrench` builds the
    sample the other way round).
    """

    t: float
    force: np.ndarray
    torque: np.ndarray
    seq: int
    status: int = 0
    wrench: np.ndarray = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        if self.wrench is None:
            wrench = np.concatenate([self.force, self.torque])
            wrench.flags.writeable = False
            object.__setattr__(self, "wrench", wrench)

    @classmethod
    def from_wrench(cls, t: float, wrench, seq: int, status: int = 0) -> "WrenchSample":
        """A sample from one (6,) array: its force and torque are views of a read-only copy."""
        w = np.array(wrench, dtype=float)
        if w.shape != (6,):
            raise ValueError(f"WrenchSample.from_wrench: need 6 values, got shape {w.shape}")
        w.flags.writeable = False
        return cls(t, w[:3], w[3:], seq, status, w)


@dataclass(frozen=True)
class ArmState:
    """Measured tool pose and twist in the base frame.

    pose: x, y, z [m], roll, pitch, yaw [rad]; twist: linear [m/s] then angular [rad/s] velocity.
    """

    t: float
    pose: np.ndarray
    twist: np.ndarray = field(default_factory=lambda: np.zeros(6))


class ForceTorqueSensor(abc.ABC):
    """A streaming six-axis force-torque sensor."""

    @abc.abstractmethod
    def start(self) -> None: ...

    @abc.abstractmethod
    def read(self, timeout: float = 0.1) -> WrenchSample:
        """The next sample; raises SensorTimeout if none arrives within `timeout` seconds."""

    @abc.abstractmethod
    def zero(self) -> None:
        """Tare: make the current load read as zero."""

    @abc.abstractmethod
    def stop(self) -> None: ...

    def close(self) -> None:
        self.stop()

    @property
    @abc.abstractmethod
    def full_scales(self) -> np.ndarray:
        """Full scales of Fx Fy Fz [N] and Mx My Mz [N m], shape (6,)."""

    @property
    @abc.abstractmethod
    def stats(self) -> dict:
        """Counters: received, dropped, out_of_order, malformed (and driver-specific extras)."""

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.close()


class Arm(abc.ABC):
    """A position-controlled arm commanded in Cartesian space at the control rate."""

    @abc.abstractmethod
    def state(self) -> ArmState: ...

    @abc.abstractmethod
    def command_pose(self, pose: np.ndarray) -> None:
        """Target tool pose (6,) for the next control period."""

    @abc.abstractmethod
    def command_twist(self, twist: np.ndarray) -> None:
        """Tool twist (6,) held for the next control period."""

    @abc.abstractmethod
    def stop(self) -> None:
        """Stop moving at once and hold the current pose."""

    def close(self) -> None:
        self.stop()

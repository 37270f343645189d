"""Simulated back-ends of the driver interfaces, sharing one `World` in lockstep virtual time.

    sensor, arm, world = open_sim(scenario=Scenario(anomaly="wedged"), seed=4, rate_hz=200)
    sensor.start()
    sample = sensor.read()          # advances the world one control period (1 / rate_hz)
    state = arm.state()             # does not advance
    arm.command_pose(pose)          # held until the next command; or command_twist / stop

Through the registry: `open_sensor("sim", scenario=..., seed=..., rate_hz=...)` makes a world;
`open_arm("sim", world=sensor.world)` (or `sensor=sensor`) drives the same one.

`read` never blocks and never times out (virtual time); it raises DriverError before `start` or
after `close`. Samples are in the sensor frame, status bit 0 flags saturation
(`sim_drivers.sensor_model`). Frames, signs and task geometry: `sim_drivers.geometry`; force levels
and skill end conditions: `sim_drivers.world`; anomaly kinds and recovery: `sim_drivers.scenario`
and `sim_drivers.scripted`.

How a skill can see its own end from the wrench (sensor frame, tared at the start pose) and pose:
- approach: Fz > 3 N (first contact; nominally at the rim height, FEMALE_ORIGIN z).
- align: pitch within 0.5 deg of 0 and the torque My settled (the back snaps touch at pitch 0).
- insert: the snaps release: Fz falls within a tick or two below 60 % of a peak above 20 N
  (the peak is about 25 to 35 N; the arm's structure swings the force as much, but over a few
  hundred ms), or the TCP is `release_depth` (~1.7 mm) below the rim.
- mate: Fz within 5 N of the target (20 to 30 N; the structure rings, sd 1 to 2 N) for a hold
  time.
"""
from __future__ import annotations

import math

import numpy as np

from drivers.interfaces import Arm, ArmState, DriverError, ForceTorqueSensor, WrenchSample
from sim_drivers.scenario import Scenario
from sim_drivers.world import World


class SimSensor(ForceTorqueSensor):
    def __init__(self, world: World):
        if not isinstance(world, World):
            raise ValueError(f"SimSensor needs a World, got {type(world).__name__}")
        self.world = world
        self._started = False
        self._closed = False
        self._seq = 0

    def start(self) -> None:
        if self._closed:
            raise DriverError("sim sensor: start() after close()")
        self._started = True

    def read(self, timeout: float = 0.1) -> WrenchSample:
        if not (isinstance(timeout, (int, float)) and math.isfinite(timeout) and timeout > 0):
            raise ValueError(f"sim sensor: timeout must be a positive number of seconds, got {timeout!r}")
        if not self._started:
            raise DriverError("sim sensor: read() before start()" if not self._closed
                              else "sim sensor: read() after close()")
        t, w, status = self.world.step()
        self._seq += 1
        return WrenchSample.from_wrench(t, w, self._seq, status)

    def zero(self) -> None:
        self.world.tare()

    def stop(self) -> None:
        self._started = False

    def close(self) -> None:
        self._started = False
        self._closed = True

    @property
    def full_scales(self) -> np.ndarray:
        return self.world.sensor.full_scales

    @property
    def stats(self) -> dict:
        return {"received": self._seq, "dropped": 0, "out_of_order": 0, "malformed": 0,
                "saturated": self.world.sensor.saturated,
                "clipped_commands": self.world.clipped_commands}


class SimArm(Arm):
    def __init__(self, world: World):
        if not isinstance(world, World):
            raise ValueError(f"SimArm needs a World, got {type(world).__name__}")
        self.world = world
        self._closed = False

    def _check(self, what: str):
        if self._closed:
            raise DriverError(f"sim arm: {what} after close()")

    def state(self) -> ArmState:
        world = self.world
        return ArmState(world.t, world.pose, world.twist)

    def command_pose(self, pose) -> None:
        self._check("command_pose")
        self.world.command_pose(pose)

    def command_twist(self, twist) -> None:
        self._check("command_twist")
        self.world.command_twist(twist)

    def stop(self) -> None:
        self.world.stop()

    def close(self) -> None:
        self.world.stop()
        self._closed = True

    @property
    def clipped_commands(self) -> int:
        return self.world.clipped_commands


def open_sim(scenario: Scenario | None = None, seed: int = 0, rate_hz: float = 200.0
             ) -> tuple[SimSensor, SimArm, World]:
    """A fresh world and the sensor and arm that drive it."""
    world = World(scenario, seed=seed, rate_hz=rate_hz)
    return SimSensor(world), SimArm(world), world


def open_sim_sensor(scenario: Scenario | None = None, seed: int = 0, rate_hz: float = 200.0,
                    world: World | None = None) -> SimSensor:
    """Registry factory: a sensor on `world`, or on a new one built from the other options."""
    return SimSensor(world if world is not None else World(scenario, seed=seed, rate_hz=rate_hz))


def open_sim_arm(world: World | None = None, sensor: SimSensor | None = None,
                 scenario: Scenario | None = None, seed: int = 0, rate_hz: float = 200.0) -> SimArm:
    """Registry factory: an arm on `world` or on `sensor`'s world (or on a new world)."""
    if world is None and sensor is not None:
        world = sensor.world
    return SimArm(world if world is not None else World(scenario, seed=seed, rate_hz=rate_hz))

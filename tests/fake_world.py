"""A small lockstep fake of an arm touching a spring floor, for the controller and executor tests.

The floor is the plane z = floor_z; below it the tool feels +Fz = stiffness * depth (the wrench the
environment exerts on the tool, the controllers' convention) and a friction-free reaction. Each
`sensor.read()` advances the world one period: the arm moves a first-order lag towards its last
command, then the sample is taken.
"""
from __future__ import annotations

import numpy as np

from controllers import rpy_to_matrix
from drivers import Arm, ArmState, ForceTorqueSensor, SensorTimeout, WrenchSample


class FakeWorld:
    def __init__(self, period_s=0.001, floor_z=0.0, stiffness=20000.0, lag_s=0.004, noise=0.0,
                 tool_mass=0.0, offset=None, start_pose=(0.0, 0.0, 0.02, 0.0, 0.0, 0.0), seed=0,
                 silent_after=None):
        self.period_s = period_s
        self.floor_z = floor_z
        self.stiffness = stiffness
        self.lag_s = lag_s
        self.noise = noise
        self.tool_mass = tool_mass
        self.offset = np.zeros(6) if offset is None else np.asarray(offset, float)
        self.pose = np.array(start_pose, float)
        self.target = self.pose.copy()
        self.twist = np.zeros(6)
        self.t = 0.0
        self.seq = 0
        self.rng = np.random.default_rng(seed)
        self.silent_after = silent_after
        self.stopped = False
        self.commands = 0
        self.extra_force = np.zeros(3)  # a test may push the tool (base frame)

    def advance(self):
        alpha = min(1.0, self.period_s / self.lag_s)
        new = self.pose + alpha * (self.target - self.pose)
        self.twist = (new - self.pose) / self.period_s
        self.pose = new
        self.t += self.period_s
        self.seq += 1

    def contact_force_base(self):
        depth = self.floor_z - self.pose[2]
        return np.array([0.0, 0.0, self.stiffness * depth if depth > 0 else 0.0]) + self.extra_force

    def reading(self):
        rot = rpy_to_matrix(self.pose[3:])
        f = rot.T @ (self.contact_force_base() + np.array([0.0, 0.0, -self.tool_mass * 9.81]))
        w = np.concatenate([f, np.zeros(3)]) + self.offset
        if self.noise:
            w = w + self.rng.normal(0.0, self.noise, 6)
        return w


class FakeSensor(ForceTorqueSensor):
    def __init__(self, world: FakeWorld):
        self.world = world
        self.reads = 0

    def start(self):
        pass

    def read(self, timeout=0.1):
        w = self.world
        if w.silent_after is not None and self.reads >= w.silent_after:
            raise SensorTimeout(f"fake sensor: no sample within {timeout} s")
        self.reads += 1
        w.advance()
        r = w.reading()
        return WrenchSample(w.t, r[:3], r[3:], w.seq)

    def zero(self):
        pass

    def stop(self):
        pass

    @property
    def full_scales(self):
        return np.array([200.0, 200.0, 400.0, 12.0, 12.0, 12.0])

    @property
    def stats(self):
        return {"received": self.reads, "dropped": 0, "out_of_order": 0, "malformed": 0}


class FakeArm(Arm):
    def __init__(self, world: FakeWorld):
        self.world = world

    def state(self):
        w = self.world
        return ArmState(w.t, w.pose.copy(), w.twist.copy())

    def command_pose(self, pose):
        self.world.target = np.asarray(pose, float).copy()
        self.world.commands += 1

    def command_twist(self, twist):
        self.world.target = self.world.pose + np.asarray(twist, float) * self.world.period_s
        self.world.commands += 1

    def stop(self):
        self.world.target = self.world.pose.copy()
        self.world.stopped = True


def fake_rig(**kwargs):
    world = FakeWorld(**kwargs)
    return world, FakeSensor(world), FakeArm(world)

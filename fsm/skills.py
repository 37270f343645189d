"""Skills: objects that give the controller a set-point each tick and test their own completion.

A skill is started (`start`) each time the task enters it, including after a recovery; it then
gets `setpoint(obs)` and `done(obs)` every tick. Subclass `Skill` for another task. The four
building blocks here cover a guarded approach, a rotation in contact, a push until a snap and a
force hold; directions and forces are in the base frame, forces with the controllers' convention
(the wrench the environment exerts on the tool: pressing down reads +Fz).
"""
from __future__ import annotations

import numpy as np

from controllers import Setpoint


def _unit(owner: str, v) -> np.ndarray:
    v = np.asarray(v, float)
    n = float(np.linalg.norm(v))
    if v.shape != (3,) or not np.isfinite(n) or n == 0:
        raise ValueError(f"{owner}: direction must be a non-zero 3-vector, got {v!r}")
    return v / n


def _positive(owner: str, **values) -> None:
    for name, value in values.items():
        if not np.isfinite(value) or value <= 0:
            raise ValueError(f"{owner}: {name} must be > 0, got {value!r}")


def _frame_with_z(axis: np.ndarray) -> np.ndarray:
    """A rotation whose third column is `axis` (the task frame of a push along -axis)."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, axis)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(axis, x), axis])


class Skill:
    """Base class. `tare`: take the sensor reading at the start as contact-free (free-space skills
    only); `timeout_s`: the skill fails the trial if not done by then."""

    name = "skill"
    tare = False
    timeout_s = 30.0

    def start(self, obs) -> None:
        self.start_pose = np.array(obs.state.pose, float)
        self.t0 = obs.t

    def setpoint(self, obs) -> Setpoint:
        raise NotImplementedError

    def done(self, obs) -> bool:
        raise NotImplementedError

    def __repr__(self):
        return f"{type(self).__name__}({self.name!r})"


class GuardedMove(Skill):
    """Move along `direction` at `speed` (pose control) until the contact force against the motion
    exceeds `contact_force` for `samples` ticks; travel stops after `max_travel` metres."""

    def __init__(self, name, direction, speed=0.01, contact_force=2.0, max_travel=0.1,
                 samples=3, tare=True, timeout_s=30.0):
        _positive(f"GuardedMove {name!r}", speed=speed, contact_force=contact_force,
                  max_travel=max_travel)
        self.name, self.direction, self.speed = name, _unit(f"GuardedMove {name!r}", direction), speed
        self.contact_force, self.max_travel, self.samples = contact_force, max_travel, samples
        self.tare, self.timeout_s = tare, timeout_s

    def start(self, obs):
        super().start(obs)
        self._hits = 0

    def setpoint(self, obs):
        pose = self.start_pose.copy()
        pose[:3] += self.direction * min(self.speed * obs.t_skill, self.max_travel)
        return Setpoint(pose=pose, max_speed=2 * self.speed)

    def done(self, obs):
        push = -float(obs.wrench[:3] @ self.direction)
        self._hits = self._hits + 1 if push > self.contact_force else 0
        return self._hits >= self.samples


class RotateInContact(Skill):
    """Rotate about `angle_index` (3 roll, 4 pitch, 5 yaw) towards `target` rad at `rate` rad/s
    while pressing with `press_force` N against `press_direction` (force control on that axis,
    pose control on the others). Done once the angle is within `tolerance` of the target, or,
    if `contact_torque` is set, when the torque magnitude about the base axes exceeds it after at
    least `min_rotation` rad (the far side has touched). With `settle_s`, the end condition must
    hold that long."""

    def __init__(self, name, target, angle_index=4, rate=0.1, press_direction=(0, 0, -1),
                 press_force=5.0, tolerance=0.005, contact_torque=None, min_rotation=0.0,
                 settle_s=0.0, timeout_s=30.0):
        _positive(f"RotateInContact {name!r}", rate=rate, tolerance=tolerance)
        if angle_index not in (3, 4, 5):
            raise ValueError(f"RotateInContact {name!r}: angle_index must be 3, 4 or 5, got {angle_index!r}")
        self.name, self.target, self.angle_index, self.rate = name, float(target), angle_index, rate
        self.frame = _frame_with_z(-_unit(f"RotateInContact {name!r}", press_direction))
        self.press_force, self.tolerance = press_force, tolerance
        self.contact_torque, self.min_rotation, self.timeout_s = contact_torque, min_rotation, timeout_s
        self.settle_s = settle_s

    def start(self, obs):
        super().start(obs)
        self._since = None

    def setpoint(self, obs):
        pose = self.start_pose.copy()
        a0 = pose[self.angle_index]
        step = self.target - a0
        pose[self.angle_index] = a0 + np.sign(step) * min(abs(step), self.rate * obs.t_skill)
        return Setpoint(pose=pose, wrench=np.array([0, 0, self.press_force, 0, 0, 0.0]),
                        force_axes=(False, False, True, False, False, False), frame=self.frame)

    def done(self, obs):
        if not self._reached(obs):
            self._since = None
            return False
        if self._since is None:
            self._since = obs.t
        return obs.t - self._since >= self.settle_s

    def _reached(self, obs) -> bool:
        angle = obs.state.pose[self.angle_index]
        if abs(angle - self.target) <= self.tolerance:
            return True
        if self.contact_torque is None:
            return False
        turned = abs(angle - self.start_pose[self.angle_index])
        return turned >= self.min_rotation and float(np.linalg.norm(obs.wrench[3:])) > self.contact_torque


class PushUntilSnap(Skill):
    """Push along `direction` with a force target of `force` N (force control on that axis) at
    most at `speed` m/s until a snap: the force against the motion, having exceeded `min_peak` N,
    drops by `drop` (a fraction of its peak), or the tool has travelled `depth` metres. While the
    force is well below the target the speed bound holds, so the push is a slow constant-speed
    descent capped at `force`. With `comply_laterally` the two axes across the push are force
    controlled to zero as well: the tool gives way to a side wall (a peg pressed on its hole's
    wall slides to the centre) instead of holding its start position against it."""

    def __init__(self, name, direction=(0, 0, -1), force=20.0, min_peak=10.0, drop=0.3,
                 depth=None, speed=None, comply_laterally=False, timeout_s=30.0):
        _positive(f"PushUntilSnap {name!r}", force=force, min_peak=min_peak, drop=drop)
        self.name, self.direction = name, _unit(f"PushUntilSnap {name!r}", direction)
        self.frame = _frame_with_z(-self.direction)
        self.force, self.min_peak, self.drop, self.depth = force, min_peak, drop, depth
        self.speed, self.timeout_s = speed, timeout_s
        self.force_axes = (comply_laterally, comply_laterally, True, False, False, False)

    def start(self, obs):
        super().start(obs)
        self.peak = 0.0

    def setpoint(self, obs):
        return Setpoint(pose=self.start_pose, wrench=np.array([0, 0, self.force, 0, 0, 0.0]),
                        force_axes=self.force_axes, frame=self.frame, push_speed=self.speed)

    def done(self, obs):
        push = -float(obs.wrench[:3] @ self.direction)
        self.peak = max(self.peak, push)
        if self.peak >= self.min_peak and push <= (1.0 - self.drop) * self.peak:
            return True
        travel = float((obs.state.pose[:3] - self.start_pose[:3]) @ self.direction)
        return self.depth is not None and travel >= self.depth


class HoldForce(Skill):
    """Press with `force` N against `direction` until the force has stayed within `tolerance` N of
    it for `hold_s` seconds."""

    def __init__(self, name, direction=(0, 0, -1), force=10.0, tolerance=1.0, hold_s=0.5,
                 timeout_s=30.0):
        _positive(f"HoldForce {name!r}", force=force, tolerance=tolerance, hold_s=hold_s)
        self.name, self.direction = name, _unit(f"HoldForce {name!r}", direction)
        self.frame = _frame_with_z(-self.direction)
        self.force, self.tolerance, self.hold_s, self.timeout_s = force, tolerance, hold_s, timeout_s

    def start(self, obs):
        super().start(obs)
        self._since = None

    def setpoint(self, obs):
        return Setpoint(pose=self.start_pose, wrench=np.array([0, 0, self.force, 0, 0, 0.0]),
                        force_axes=(False, False, True, False, False, False), frame=self.frame)

    def done(self, obs):
        push = -float(obs.wrench[:3] @ self.direction)
        if abs(push - self.force) > self.tolerance:
            self._since = None
            return False
        if self._since is None:
            self._since = obs.t
        return obs.t - self._since >= self.hold_s

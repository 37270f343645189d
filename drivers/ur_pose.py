"""Universal Robots' pose convention (rotation vector) and the project's (roll, pitch, yaw with
R = Rz(yaw) Ry(pitch) Rx(roll)), converted through unit quaternions, which stay well conditioned
at half a turn and at the pitch singularity. Plain floats: the driver converts every package, and
numpy's per-call cost on three numbers would dominate.
"""
from __future__ import annotations

import math


def rpy_to_rotvec(roll: float, pitch: float, yaw: float) -> tuple[float, float, float]:
    """The rotation vector (axis times angle, angle in [0, pi]) of roll, pitch, yaw."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    w = cr * cp * cy + sr * sp * sy
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    if w < 0:  # the same rotation; this sign gives the angle in [0, pi]
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    angle = 2.0 * math.atan2(s, w)
    scale = angle / s if s > 1e-12 else 2.0  # small angles: angle / sin(angle / 2) -> 2
    return x * scale, y * scale, z * scale


def rotvec_to_rpy(rx: float, ry: float, rz: float) -> tuple[float, float, float]:
    """Roll, pitch, yaw of a rotation vector; at pitch +-90 deg the whole turn goes into yaw."""
    angle = math.sqrt(rx * rx + ry * ry + rz * rz)
    # sin(angle / 2) / angle, by its series near zero
    k = math.sin(angle / 2) / angle if angle > 1e-8 else 0.5 - angle * angle / 48.0
    w, x, y, z = math.cos(angle / 2), rx * k, ry * k, rz * k
    m00 = 1 - 2 * (y * y + z * z)
    m10 = 2 * (x * y + w * z)
    m20 = 2 * (x * z - w * y)
    m21 = 2 * (y * z + w * x)
    m22 = 1 - 2 * (x * x + y * y)
    cos_pitch = math.hypot(m00, m10)
    pitch = math.atan2(-m20, cos_pitch)
    if cos_pitch < 1e-9:
        m01 = 2 * (x * y - w * z)
        m11 = 1 - 2 * (x * x + z * z)
        return 0.0, pitch, math.atan2(-m01, m11)
    return math.atan2(m21, m22), pitch, math.atan2(m10, m00)


def pose_to_ur(pose) -> tuple[float, ...]:
    """x, y, z, roll, pitch, yaw -> x, y, z, rx, ry, rz."""
    return (float(pose[0]), float(pose[1]), float(pose[2])) + rpy_to_rotvec(pose[3], pose[4], pose[5])


def pose_from_ur(pose) -> tuple[float, ...]:
    """x, y, z, rx, ry, rz -> x, y, z, roll, pitch, yaw."""
    return (pose[0], pose[1], pose[2]) + rotvec_to_rpy(pose[3], pose[4], pose[5])

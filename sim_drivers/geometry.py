"""Frames, signs and the task geometry of the simulated snap assembly (all SI units: m, rad, N, N m).

Frames
------
base B      x forward (away from the robot), y left, z up; the arm's pose and twist are in B.
tool T      origin at the TCP: the middle of the male part's front snap pair, on the snaps' hook
            line (the point that touches the female part first). At zero orientation T's axes
            coincide with B's. The male part extends from the TCP towards tool -x by `width`
            (the back snap pair), its snaps point towards tool -z (insertion is along -z).
sensor S    axes parallel to T; origin `SENSOR_OFFSET` from the TCP (above the part's centre,
            at the wrist). Torques are about the S origin.
female F    fixed in B: origin at the rim of the front slot pair's centre (`FEMALE_ORIGIN`, plus a
            per-trial pose error); axes parallel to B. The four slots are at F (0, +-snap_y, 0)
            and (-width, +-snap_y, 0).

Pose = (x, y, z, roll, pitch, yaw), R = Rz(yaw) Ry(pitch) Rx(roll); angles are not wrapped.

Signs
-----
The sensor reports the wrench the environment exerts on the tool (contact plus the tool's weight),
in S. Pushing the part down onto the female part reads +Fz; the tool's weight reads -m g along
base z (so after a tare at the start pose, rotating the tool changes the reading: that is what
gravity compensation must remove).

Geometry of the task
--------------------
START_POSE      TCP 50 mm above the front slots' rim, pitch +22.5 deg (a positive pitch lifts
                the back snaps: they sit width * sin(22.5 deg) = 11.5 mm above the TCP).
                `start_pose(protocol)`: protocol 1 is that; protocol 2, HIRO's second 2012
                protocol (S-22 on), starts 55 mm above the rim at HIRO's approach angle,
                16.75 deg (HIRO's pitch -73.25 deg against about -90 deg mated).
approach        straight down along base -z (NOMINAL_APPROACH_DIR); the front snaps touch the
                rim when the TCP reaches FEMALE_ORIGIN z, i.e. after CONTACT_DISTANCE = 50 mm.
align           rotate pitch from +22.5 deg to 0 about the TCP (keep the TCP where it is) while
                holding a small contact force; the back snaps reach the rim at pitch 0.
insert          push down along -z; the snaps deflect over `release_depth` (about 1.7 mm below
                the rim) and release; the seat is `seat_gap` (about 0.4 mm) further down.
mate            hold a target force (20 to 30 N) against the seat.
MATED_POSE      the TCP at the seat, zero orientation.
"""
from __future__ import annotations

import numpy as np

APPROACH_PITCH = np.deg2rad(22.5)
FEMALE_ORIGIN = np.array([0.40, -0.15, 0.20])
CONTACT_DISTANCE = 0.05
START_POSE = np.array([FEMALE_ORIGIN[0], FEMALE_ORIGIN[1], FEMALE_ORIGIN[2] + CONTACT_DISTANCE,
                       0.0, APPROACH_PITCH, 0.0])
NOMINAL_APPROACH_DIR = np.array([0.0, 0.0, -1.0])
# protocol: (approach pitch, TCP height above the rim at the start)
PROTOCOLS = {1: (APPROACH_PITCH, CONTACT_DISTANCE), 2: (np.deg2rad(16.75), 0.055)}
# the sensor origin in tool coordinates: above the part's centre (half the default width back)
SENSOR_OFFSET = np.array([-0.015, 0.0, 0.07])
# the tool's centre of mass (gripper and part below the sensor), tool coordinates
TOOL_COM = np.array([-0.015, 0.0, 0.03])


def rpy_matrix(rpy) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll): tool axes expressed in the base frame."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def sensor_to_base(wrench_s, pose) -> np.ndarray:
    """Rotate a sensor-frame wrench (6,) into base axes (torque still about the sensor origin)."""
    rot = rpy_matrix(np.asarray(pose, float)[3:6])
    w = np.asarray(wrench_s, float)
    return np.concatenate([rot @ w[:3], rot @ w[3:6]])


def start_pose(protocol: int = 1) -> np.ndarray:
    """The TCP's start pose of a protocol (see PROTOCOLS)."""
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol {protocol!r}: expected one of {sorted(PROTOCOLS)}")
    pitch, height = PROTOCOLS[protocol]
    return np.array([FEMALE_ORIGIN[0], FEMALE_ORIGIN[1], FEMALE_ORIGIN[2] + height, 0.0, pitch, 0.0])

"""The controller's per-tick arithmetic, compiled with numba (see hybrid.py for the control law)."""
from __future__ import annotations

import numpy as np
from numba import njit

from controllers.frames import (mat_mat, mat_t_vec, mat_vec, matrix_to_rpy, rotation_matrix,
                               rotation_vector, rpy_to_matrix)


@njit(cache=True)
def contact_wrench_base(raw, pose, sensor_rotation, offset, weight_base, com):
    """Raw sensor wrench -> contact wrench in the base frame (offset and tool weight removed)."""
    rot = mat_mat(rpy_to_matrix(pose[3:]), sensor_rotation)
    g = mat_t_vec(rot, weight_base)
    out = np.empty(6)
    f = raw[:3] - offset[:3] - g
    m = raw[3:] - offset[3:] - np.cross(com, g)
    out[:3] = mat_vec(rot, f)
    out[3:] = mat_vec(rot, m)
    return out


@njit(cache=True)
def _scale_to(v, bound):
    n = np.sqrt(np.sum(v ** 2))
    if n > bound:
        return v * (bound / n), True
    return v, False


@njit(cache=True)
def hybrid_step(reference, measured, max_lead, target_pose, w_base, frame, force_axes,
                wrench_target, ramp, fresh, integral, gains, limits, max_speed, push_speed, dt):
    """One control period. `ramp` and `integral` (6,) are updated in place.

    reference: the previous command (or the measured pose at the start), pulled to within
    `max_lead` m of the measured position before it is integrated from.
    gains: pose, rotation, force_p, force_i, torque_p, torque_i;
    limits: max_force, max_torque, max_force_rate, max_torque_rate, max_angular_speed;
    push_speed: bound on the task z speed alone (<= 0: none), before the norm bound max_speed.
    Returns (next pose, twist, wrench in task frame, saturated).
    """
    ref_pose = reference.copy()
    lead = reference[:3] - measured[:3]
    dist = np.sqrt(np.sum(lead ** 2))
    if dist > max_lead:
        ref_pose[:3] = measured[:3] + lead * (max_lead / dist)
    w_task = np.empty(6)
    w_task[:3] = mat_t_vec(frame, w_base[:3])
    w_task[3:] = mat_t_vec(frame, w_base[3:])
    # wrench set-point: clipped to the wrench limits, then ramped at the rate limits; the ramp
    # starts from the measurement so that switching an axis to force control is bumpless
    target = np.empty(6)
    target[:3], _ = _scale_to(wrench_target[:3], limits[0])
    target[3:], _ = _scale_to(wrench_target[3:], limits[1])
    if fresh:
        ramp[:] = w_task
    step_f, _ = _scale_to(target[:3] - ramp[:3], limits[2] * dt)
    step_m, _ = _scale_to(target[3:] - ramp[3:], limits[3] * dt)
    ramp[:3] += step_f
    ramp[3:] += step_m

    rot = rpy_to_matrix(ref_pose[3:])
    pose_err = np.empty(6)
    pose_err[:3] = mat_t_vec(frame, target_pose[:3] - ref_pose[:3])
    pose_err[3:] = mat_t_vec(frame, rotation_vector(mat_mat(rpy_to_matrix(target_pose[3:]), rot, True)))
    v_task = np.empty(6)
    force_err = w_task - ramp
    for i in range(6):
        if force_axes[i]:
            kf = gains[2] if i < 3 else gains[4]
            ki = gains[3] if i < 3 else gains[5]
            v_task[i] = kf * force_err[i] + ki * integral[i]
        else:
            integral[i] = 0.0
            v_task[i] = (gains[0] if i < 3 else gains[1]) * pose_err[i]
    sat_push = push_speed > 0.0 and abs(v_task[2]) > push_speed
    if sat_push:
        v_task[2] = push_speed if v_task[2] > 0.0 else -push_speed
    twist = np.empty(6)
    twist[:3], sat_v = _scale_to(mat_vec(frame, v_task[:3]), max_speed)
    twist[3:], sat_w = _scale_to(mat_vec(frame, v_task[3:]), limits[4])
    saturated = sat_v or sat_w or sat_push
    if not (sat_v or sat_w):  # conditional integration: no windup while the output is clipped
        for i in range(6):
            if force_axes[i] and not (i == 2 and sat_push):
                integral[i] += force_err[i] * dt
    next_pose = np.empty(6)
    next_pose[:3] = ref_pose[:3] + twist[:3] * dt
    next_pose[3:] = matrix_to_rpy(mat_mat(rotation_matrix(twist[3:] * dt), rot))
    return next_pose, twist, w_task, saturated

"""Rotations: roll-pitch-yaw (Z-Y-X, R = Rz(yaw) Ry(pitch) Rx(roll)) and rotation vectors.

Compiled with numba: the controller calls these every tick, where numpy's per-call overhead on
3x3 arrays would dominate the tick. Arguments are float arrays.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def mat_vec(m, v):
    """m @ v for a 3x3 m and a 3-vector v (numba's @ goes through BLAS, slow at this size)."""
    out = np.empty(3)
    for i in range(3):
        out[i] = m[i, 0] * v[0] + m[i, 1] * v[1] + m[i, 2] * v[2]
    return out


@njit(cache=True)
def mat_t_vec(m, v):
    """m.T @ v for a 3x3 m and a 3-vector v."""
    out = np.empty(3)
    for i in range(3):
        out[i] = m[0, i] * v[0] + m[1, i] * v[1] + m[2, i] * v[2]
    return out


@njit(cache=True)
def mat_mat(a, b, transpose_b=False):
    """a @ b (a @ b.T with `transpose_b`) for 3x3 matrices."""
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += a[i, k] * (b[j, k] if transpose_b else b[k, j])
            out[i, j] = acc
    return out


@njit(cache=True)
def rpy_to_matrix(rpy):
    cr, sr = np.cos(rpy[0]), np.sin(rpy[0])
    cp, sp = np.cos(rpy[1]), np.sin(rpy[1])
    cy, sy = np.cos(rpy[2]), np.sin(rpy[2])
    m = np.empty((3, 3))
    m[0, 0], m[0, 1], m[0, 2] = cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr
    m[1, 0], m[1, 1], m[1, 2] = sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr
    m[2, 0], m[2, 1], m[2, 2] = -sp, cp * sr, cp * cr
    return m


@njit(cache=True)
def matrix_to_rpy(m):
    out = np.empty(3)
    pitch = np.arctan2(-m[2, 0], np.sqrt(m[0, 0] ** 2 + m[1, 0] ** 2))
    out[1] = pitch
    if abs(np.cos(pitch)) < 1e-9:  # gimbal lock: put the whole rotation into yaw
        out[0] = 0.0
        out[2] = np.arctan2(-m[0, 1], m[1, 1])
    else:
        out[0] = np.arctan2(m[2, 1], m[2, 2])
        out[2] = np.arctan2(m[1, 0], m[0, 0])
    return out


@njit(cache=True)
def rotation_vector(m):
    """The axis times angle (rad) of a rotation matrix (log map)."""
    cos_a = min(1.0, max(-1.0, (m[0, 0] + m[1, 1] + m[2, 2] - 1.0) / 2.0))
    angle = np.arccos(cos_a)
    w = np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])
    if angle < 1e-7:
        return 0.5 * w
    if np.pi - angle < 1e-4:  # near half a turn the antisymmetric part vanishes; use the diagonal
        axis = np.sqrt(np.maximum((np.diag(m) + 1.0) / 2.0, 0.0))
        k = np.argmax(axis)
        for i in range(3):
            if i != k and m[k, i] + m[i, k] < 0:
                axis[i] = -axis[i]
        return angle * axis / np.sqrt(np.sum(axis ** 2))
    return angle * w / (2.0 * np.sin(angle))


@njit(cache=True)
def rotation_matrix(v):
    """Exponential map: the rotation of angle |v| about v."""
    angle = np.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
    if angle < 1e-12:
        return np.eye(3)
    k = v / angle
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * kx + (1.0 - np.cos(angle)) * mat_mat(kx, kx)

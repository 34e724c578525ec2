"""Angles and quaternions, written once for the whole package.

Quaternions are (w, x, y, z) like MuJoCo's unless a name says ``xyzw`` (rerun's order).
The array functions take (..., 4) / (..., 3) arrays, so a whole episode converts at once.
"""

from __future__ import annotations

import math

import numpy as np


def wrap_angle(angle: float) -> float:
    """Normalise an angle (rad) to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def yaw_quat(theta_rad: float) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation by ``theta_rad`` about world z."""
    return np.array([math.cos(theta_rad / 2), 0.0, 0.0, math.sin(theta_rad / 2)])


def yaw_quats_xyzw(yaw: np.ndarray) -> np.ndarray:
    """Quaternions (x, y, z, w) of rotations about z by ``yaw`` (rad), shape (T, 4)."""
    yaw = np.asarray(yaw, float)
    q = np.zeros((len(yaw), 4))
    q[:, 2] = np.sin(yaw / 2.0)
    q[:, 3] = np.cos(yaw / 2.0)
    return q


def quat_yaw(quat: np.ndarray) -> float:
    """Yaw (rad) of a (w, x, y, z) quaternion."""
    w, x, y, z = (float(q) for q in quat)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quat_matrix(quat: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix of a unit (w, x, y, z) quaternion."""
    w, x, y, z = map(float, quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugates of (..., 4) quaternions (w first)."""
    out = np.array(q, float, copy=True)
    out[..., 1:] *= -1.0
    return out


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products a * b of (..., 4) quaternions (w first)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` (..., 3) by unit quaternions ``q`` (..., 4, w first)."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions from MuJoCo's order (w first) to rerun's (w last)."""
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)

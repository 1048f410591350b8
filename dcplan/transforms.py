"""Rotation helpers shared by scenes, kinematics and the viewer (PyBullet/URDF conventions).

Quaternions are (x, y, z, w), as PyBullet uses them. Euler angles are (roll, pitch, yaw) in radians
with R = Rz(yaw) @ Ry(pitch) @ Rx(roll), as in URDF ``rpy`` and ``p.getQuaternionFromEuler``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def quat_from_euler(rpy: ArrayLike) -> NDArray[np.float64]:
    """Quaternions (..., 4) xyzw from Euler angles (..., 3) roll-pitch-yaw in radians."""
    a = np.asarray(rpy, dtype=np.float64)
    half = a / 2.0
    cr, cp, cy = np.cos(half[..., 0]), np.cos(half[..., 1]), np.cos(half[..., 2])
    sr, sp, sy = np.sin(half[..., 0]), np.sin(half[..., 1]), np.sin(half[..., 2])
    return np.stack(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ],
        axis=-1,
    )


def matrix_from_quat(quat: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrices (..., 3, 3) from quaternions (..., 4) xyzw (normalised here)."""
    q = np.asarray(quat, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def matrix_from_euler(rpy: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrices (..., 3, 3) from roll-pitch-yaw (..., 3) radians."""
    return matrix_from_quat(quat_from_euler(rpy))


def axis_angle_matrix(axis: NDArray[np.float64], angle: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotations (N, 3, 3) about one unit ``axis`` (3,) by ``angle`` (N,) radians (Rodrigues)."""
    k = axis / np.linalg.norm(axis)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    c = np.cos(angle)[:, None, None]
    s = np.sin(angle)[:, None, None]
    return np.eye(3) + s * kx + (1.0 - c) * (kx @ kx)


def homogeneous(rotation: NDArray[np.float64], translation: NDArray[np.float64]) -> NDArray[np.float64]:
    """4x4 transforms (..., 4, 4) from rotations (..., 3, 3) and translations (..., 3)."""
    shape = rotation.shape[:-2]
    out = np.zeros(shape + (4, 4))
    out[..., :3, :3] = rotation
    out[..., :3, 3] = translation
    out[..., 3, 3] = 1.0
    return out

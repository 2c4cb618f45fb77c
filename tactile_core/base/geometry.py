"""Rigid transforms as 4x4 numpy matrices (the one pose type of the core).

Quaternions are (x, y, z, w), as PyBullet and scipy use them; backends with another order
convert at their boundary.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

Matrix4 = NDArray[np.float64]


def pose_matrix(position: ArrayLike, quat_xyzw: ArrayLike = (0.0, 0.0, 0.0, 1.0)) -> Matrix4:
    """Homogeneous transform from a position (m) and a unit quaternion (x, y, z, w)."""
    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(np.asarray(quat_xyzw, dtype=float)).as_matrix()
    m[:3, 3] = np.asarray(position, dtype=float)
    return m


def pose_from_rpy(position: ArrayLike, rpy: ArrayLike) -> Matrix4:
    """Homogeneous transform from a position (m) and extrinsic roll-pitch-yaw (rad)."""
    m = np.eye(4)
    m[:3, :3] = Rotation.from_euler("xyz", np.asarray(rpy, dtype=float)).as_matrix()
    m[:3, 3] = np.asarray(position, dtype=float)
    return m


def matrix_to_pos_quat(m: Matrix4) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Split a transform into position (m) and quaternion (x, y, z, w)."""
    return m[:3, 3].copy(), Rotation.from_matrix(m[:3, :3]).as_quat()


def matrix_to_rpy(m: Matrix4) -> NDArray[np.float64]:
    """Extrinsic roll-pitch-yaw (rad) of a transform's rotation."""
    return Rotation.from_matrix(m[:3, :3]).as_euler("xyz")


def invert(m: Matrix4) -> Matrix4:
    """Inverse of a rigid transform (cheaper and better conditioned than ``np.linalg.inv``)."""
    out = np.eye(4)
    rot = m[:3, :3]
    out[:3, :3] = rot.T
    out[:3, 3] = -rot.T @ m[:3, 3]
    return out


def transform_points(m: Matrix4, points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Apply a transform to an (N, 3) array of points."""
    return points @ m[:3, :3].T + m[:3, 3]


def pose_to_xyz_ypr(pose: Matrix4, near: ArrayLike | None = None) -> NDArray[np.float64]:
    """The six coordinates (x, y, z, yaw, pitch, roll) of a pose, for a floating base driven by
    three slides and three hinges applied as T(x, y, z) Rz Ry Rx. With ``near`` (six such
    values), the angles are unwrapped to lie within pi of its angles, so that a drive following
    them never takes the long way round."""
    roll, pitch, yaw = Rotation.from_matrix(np.asarray(pose)[:3, :3]).as_euler("xyz")
    q = np.array([pose[0, 3], pose[1, 3], pose[2, 3], yaw, pitch, roll], dtype=np.float64)
    if near is not None:
        ref = np.asarray(near, dtype=np.float64)
        q[3:] = ref[3:] + (q[3:] - ref[3:] + np.pi) % (2 * np.pi) - np.pi
    return q

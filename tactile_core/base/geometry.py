"""Rigid transforms as 4x4 numpy matrices (the one pose type of the core).

Quaternions are (x, y, z, w), as PyBullet and scipy use them; backends with another order
convert at their boundary.
"""

from __future__ import annotations

import math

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
    angles = np.asarray(rpy, dtype=float)
    # No rotation (the env's every step): the identity scipy gives, without its overhead.
    if angles.any():
        m[:3, :3] = Rotation.from_euler("xyz", angles).as_matrix()
    m[:3, 3] = np.asarray(position, dtype=float)
    return m


def matrix_to_pos_quat(m: Matrix4) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Split a transform into position (m) and quaternion (x, y, z, w)."""
    return m[:3, 3].copy(), Rotation.from_matrix(m[:3, :3]).as_quat()


# Gimbal lock: scipy's threshold (rad) on the middle angle of its Euler algorithm.
_GIMBAL_EPS_RAD = 1e-7


def matrix_to_rpy(m: Matrix4) -> NDArray[np.float64]:
    """Extrinsic roll-pitch-yaw (rad) of a transform's rotation, R = Rz(yaw) Ry(pitch) Rx(roll).

    scipy's ``Rotation.from_matrix(...).as_euler("xyz")``, operation for operation on
    scalars (the quaternion of the largest diagonal term, then the quaternion-to-Euler
    formulae, yaw = 0 in gimbal lock), so the angles are the same bit for bit; one call costs
    microseconds where ``Rotation``'s per-call overhead is ~0.3 ms (it runs every env step).
    Like scipy, a matrix that is not orthonormal to 1e-12 is first replaced by the nearest
    rotation (an SVD), and one that is not a rotation is refused (by scipy)."""
    r = np.asarray(m, dtype=np.float64)[:3, :3]
    if not np.linalg.det(r) > 0.0:
        return Rotation.from_matrix(r).as_euler("xyz")  # raises, naming the matrix
    # scipy's test and repair: isclose(R R^T, I, atol=1e-12) (rtol 1e-5), else U V^T.
    eye = np.eye(3)
    if not (np.abs(r @ r.T - eye) <= 1e-12 + 1e-5 * eye).all():
        u, _, vt = np.linalg.svd(r[None], full_matrices=False)
        r = (u @ vt)[0]
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = r.tolist()
    trace = m00 + m11 + m22
    # Quaternion (x, y, z, w) from the largest of the diagonal and the trace (first on ties).
    pick = max(range(4), key=lambda i: ((m00, m11, m22, trace)[i], -i))
    if pick == 0:
        q = (1 - trace + 2 * m00, m10 + m01, m20 + m02, m21 - m12)
    elif pick == 1:
        q = (m10 + m01, 1 - trace + 2 * m11, m21 + m12, m02 - m20)
    elif pick == 2:
        q = (m20 + m02, m21 + m12, 1 - trace + 2 * m22, m10 - m01)
    else:
        q = (m21 - m12, m02 - m20, m10 - m01, 1 + trace)
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    x, y, z, w = (v / norm for v in q)
    # The Tait-Bryan x-y-z case of scipy's quaternion-to-Euler algorithm (extrinsic, sign +1).
    a, b, c, d = w - y, x + z, y + w, z - x
    # np.hypot, not math.hypot: the two round differently, and scipy uses the former.
    middle = 2 * math.atan2(float(np.hypot(c, d)), float(np.hypot(a, b)))
    half_sum, half_diff = math.atan2(b, a), math.atan2(d, c)
    if abs(middle) <= _GIMBAL_EPS_RAD:
        roll, yaw = 2 * half_sum, 0.0
    elif abs(middle - math.pi) <= _GIMBAL_EPS_RAD:
        roll, yaw = -2 * half_diff, 0.0
    else:
        roll, yaw = half_sum - half_diff, half_sum + half_diff
    out = [roll, middle - math.pi / 2, yaw]
    for i, angle in enumerate(out):  # into [-pi, pi]
        if angle < -math.pi:
            out[i] = angle + 2 * math.pi
        elif angle > math.pi:
            out[i] = angle - 2 * math.pi
    return np.array(out)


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

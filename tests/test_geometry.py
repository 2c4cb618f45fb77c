"""The pose helpers the backends share (tactile_core.base.geometry)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from tactile_core.base.geometry import pose_to_xyz_ypr


def _pose(xyz: tuple[float, float, float], yaw: float, pitch: float, roll: float) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
    pose[:3, 3] = xyz
    return pose


def test_floating_base_coordinates_rebuild_the_pose() -> None:
    pose = _pose((0.1, -0.2, 0.3), 0.4, -0.3, 0.2)
    x, y, z, yaw, pitch, roll = pose_to_xyz_ypr(pose)
    np.testing.assert_allclose([x, y, z, yaw, pitch, roll], [0.1, -0.2, 0.3, 0.4, -0.3, 0.2])
    rebuilt = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()  # T Rz Ry Rx
    np.testing.assert_allclose(rebuilt, pose[:3, :3], atol=1e-12)


def test_angles_are_unwrapped_next_to_the_reference() -> None:
    pose = _pose((0.0, 0.0, 0.0), np.pi - 0.05, 0.0, 0.0)
    near = np.array([0.0, 0.0, 0.0, -np.pi + 0.05 - 2 * np.pi, 0.0, 0.0])
    q = pose_to_xyz_ypr(pose, near)
    # The same yaw, two turns down, so it lies within pi of the reference's.
    assert abs(q[3] - near[3]) <= np.pi
    np.testing.assert_allclose(q[3], np.pi - 0.05 - 4 * np.pi)

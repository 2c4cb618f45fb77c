"""``matrix_to_rpy`` (the proprio angles) is scipy's ``as_euler("xyz")`` bit for bit: on
random rotations, at the gimbal poles, at roll or yaw = +-pi, and at the angles of 1e-20 rad
an engine's resting pose gives."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tactile_core.base.geometry import matrix_to_rpy


def _scipy(m: np.ndarray) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy warns at gimbal lock
        return Rotation.from_matrix(m).as_euler("xyz")


def _assert_bits(m: np.ndarray) -> None:
    pose = np.eye(4)
    pose[:3, :3] = m
    got, want = matrix_to_rpy(pose), _scipy(m)
    assert got.dtype == np.float64 and got.shape == (3,)
    assert got.tobytes() == want.tobytes(), (got, want)


def test_random_rotations_match_scipy_bit_for_bit() -> None:
    for m in Rotation.random(20000, random_state=3).as_matrix():
        _assert_bits(m)


@pytest.mark.parametrize("pitch", [np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-9, -np.pi / 2 + 3e-8])
@pytest.mark.parametrize(("roll", "yaw"), [(0.3, 0.5), (-2.0, 1.0), (np.pi, -np.pi)])
def test_gimbal_poles(pitch: float, roll: float, yaw: float) -> None:
    m = Rotation.from_euler("xyz", [roll, pitch, yaw]).as_matrix()
    _assert_bits(m)
    assert matrix_to_rpy(m)[2] == 0.0  # yaw set to zero at the pole


@pytest.mark.parametrize(
    "rpy",
    [(np.pi, 0.2, np.pi), (-np.pi, 0.2, -np.pi), (np.pi, 0.0, 0.0), (0.1, -0.4, np.pi),
     (np.pi - 1e-13, 1e-6, -np.pi + 1e-13), (1e-20, -1e-21, 3e-22), (0.0, 0.0, 0.0)],
)  # fmt: skip
def test_angles_at_pi_and_near_zero(rpy: tuple[float, float, float]) -> None:
    _assert_bits(Rotation.from_euler("xyz", rpy).as_matrix())


def test_exact_matrices() -> None:
    for m in (np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])):
        _assert_bits(m)
    # A resting pose of PyBullet's TCP: scipy's pitch here is 0.0, not -6.7e-22.
    rest = [[1.0, -1.7633987398234016e-35, -6.727876379475664e-22],
            [1.7633987398234016e-35, 1.0, -5.7252830820462465e-34],
            [6.727876379475664e-22, 5.7252830820462465e-34, 1.0]]  # fmt: skip
    _assert_bits(np.array(rest))


def test_matrices_off_orthonormal_are_what_scipy_makes_of_them() -> None:
    # An engine's pose from a float32 quaternion is orthonormal to ~1e-8 only: scipy then
    # takes the nearest rotation (SVD) first.
    rng = np.random.default_rng(5)
    for m in Rotation.random(2000, random_state=4).as_matrix():
        _assert_bits(m + rng.normal(scale=rng.choice([1e-14, 1e-9, 1e-7, 1e-5]), size=(3, 3)))


def test_a_reflection_is_refused() -> None:
    with pytest.raises(ValueError, match="determinant"):
        matrix_to_rpy(np.diag([1.0, 1.0, -1.0]))


@pytest.mark.parametrize(
    "rpy", [(0.0, 0.0, 0.0), (-0.0, 0.0, -0.0), (0.0, 1e-300, 0.0), (0.3, -0.2, 2.0)]
)
def test_pose_from_rpy_is_scipys_matrix(rpy: tuple[float, float, float]) -> None:
    from tactile_core.base.geometry import pose_from_rpy

    pose = pose_from_rpy((0.1, -0.2, 0.3), rpy)
    assert pose[:3, :3].tobytes() == Rotation.from_euler("xyz", rpy).as_matrix().tobytes()
    assert pose[:3, 3].tolist() == [0.1, -0.2, 0.3] and pose[3].tolist() == [0, 0, 0, 1]

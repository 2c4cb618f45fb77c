"""``proprio``: the robot's own state, (7,) float32.

Fields (:data:`PROPRIO_FIELDS`): TCP position x, y, z (m, world), TCP roll, pitch, yaw (rad,
extrinsic xyz, world), and the mean jaw travel from fully open (m, 0 = open, stroke/2 = shut).
Values are clipped into the space: engines overshoot joint limits by fractions of a millimetre.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from tactile_core.base.geometry import matrix_to_rpy
from tactile_core.physics.backend import BackendState
from tactile_core.sensors.base import WORLD, SensorBase, SensorContext, SensorSpec, register_sensor

PROPRIO_FIELDS: tuple[str, ...] = (
    "x_m",
    "y_m",
    "z_m",
    "roll_rad",
    "pitch_rad",
    "yaw_rad",
    "finger_travel_m",
)


def proprio_space(max_travel_m: float) -> gym.spaces.Box:
    """Bounds of ``proprio``: a 20 m cube, angles in [-pi, pi], travel within the stroke."""
    low = np.array([-10, -10, -10, -np.pi, -np.pi, -np.pi, 0.0], dtype=np.float32)
    high = np.array([10, 10, 10, np.pi, np.pi, np.pi, max_travel_m], dtype=np.float32)
    return gym.spaces.Box(low, high, dtype=np.float32)


@dataclass(frozen=True)
class ProprioSpec(SensorSpec):
    key: str = "proprio"
    attach_to: str = WORLD


@register_sensor("proprio")
class ProprioSensor(SensorBase):
    """TCP pose and jaw travel (see :data:`PROPRIO_FIELDS`)."""

    spec_type: ClassVar[type[SensorSpec]] = ProprioSpec

    def __init__(self, spec: SensorSpec, context: SensorContext) -> None:
        super().__init__(spec, context)
        travel = context.robot.gripper.max_finger_travel_m if context.robot else 0.0425
        self.space = proprio_space(travel)

    @property
    def observation_space(self) -> gym.spaces.Box:
        return self.space

    def observe(self, state: BackendState) -> NDArray[np.float32]:
        pose = state.tcp_pose
        travel = float(np.mean(state.finger_positions_m))
        raw = np.concatenate([pose[:3, 3], matrix_to_rpy(pose), [travel]]).astype(np.float32)
        return np.clip(raw, self.space.low, self.space.high)

"""A sensor written outside the library's packages, as a user would: a binary touch mask."""

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from tactile_core.base.validation import require_range
from tactile_core.sensors import GelDepthSensor, GelDepthSpec, register_sensor


@dataclass(frozen=True)
class TouchMaskSpec(GelDepthSpec):
    key: str = "touch"
    threshold: float = 0.1
    """Normalised gel depth in (0, 1) from which a pixel counts as touched."""

    def __post_init__(self) -> None:
        super().__post_init__()
        require_range("threshold", self.threshold, 0.0, 1.0, low_inclusive=False)


@register_sensor("touch_mask")
class TouchMaskSensor(GelDepthSensor):
    """255 where the gel is pressed at least ``threshold`` deep, else 0."""

    spec_type = TouchMaskSpec

    @property
    def observation_space(self) -> gym.spaces.Box:
        side = self.side_px
        return gym.spaces.Box(0, 255, (1, side, side // 2 * len(self.spec.pads)), np.uint8)

    def observe(self, state):
        touched = self.float_image(state) >= self.spec.threshold
        return (touched * np.uint8(255))[None]

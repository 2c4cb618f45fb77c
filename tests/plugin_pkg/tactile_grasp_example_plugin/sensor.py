"""``contact_area``: the fraction of each gel pad in contact, (P,) float32 in [0, 1].

Built on the gel-depth sensor (same geometry, shared per-state render): a pixel is in contact
where the gel is pressed at least ``threshold`` of its depth. The class is not decorated: the
entry point names it and the registry registers it with its default spec.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from tactile_core.base.validation import require_range
from tactile_core.physics.backend import BackendState
from tactile_core.sensors import GelDepthSensor, GelDepthSpec, SensorSpec


@dataclass(frozen=True)
class ContactAreaSpec(GelDepthSpec):
    key: str = "contact_area"
    image_size_px: int | None = 32
    """Rows of the depth image the area is counted on; an area needs few pixels."""
    threshold: float = 0.1
    """Normalised gel depth in (0, 1] from which a pixel counts as in contact."""

    def __post_init__(self) -> None:
        super().__post_init__()
        require_range("threshold", self.threshold, 0.0, 1.0, low_inclusive=False)


class ContactAreaSensor(GelDepthSensor):
    """Left (and right) pad: the share of its sensing area in contact."""

    spec_type: ClassVar[type[SensorSpec]] = ContactAreaSpec
    spec: ContactAreaSpec

    @property
    def observation_space(self) -> gym.spaces.Box:
        return gym.spaces.Box(0.0, 1.0, (len(self.spec.pads),), np.float32)

    def observe(self, state: BackendState) -> NDArray[np.float32]:
        touched = self.float_image(state) >= self.spec.threshold
        halves = np.split(touched, len(self.spec.pads), axis=1)  # pads side by side
        return np.array([h.mean() for h in halves], dtype=np.float32)

"""``pad_force``: the normal force on each pad, (2,) float32 in newtons, and the template to
copy when writing a sensor of your own.

A sensor is three things: a frozen spec (its parameters, validated, units in the names), a
class that turns a :class:`~tactile_core.physics.backend.BackendState` into one array inside its
``observation_space``, and a registration. It reads only what every backend reports, so it runs
on every engine unchanged. To write yours: copy this file anywhere (it need not live in this
package: it imports only public names), set ``SENSOR_NAME`` to your sensor's name, then change
the spec fields and ``observe``. Import it before building the env and pass
``sensors=("your_name", ...)`` to ``gym.make("TactileGrasp-v0", ...)``; check it with
``tactile_core.testing.check_sensor("your_name")``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from tactile_core.base.validation import require_positive
from tactile_core.physics.backend import BackendState
from tactile_core.sensors import WORLD, SensorBase, SensorSpec, register_sensor

SENSOR_NAME = "pad_force"
"""The registered name and the observation key: the one line a copy must change."""


@dataclass(frozen=True)
class PadForceSpec(SensorSpec):
    key: str = SENSOR_NAME
    attach_to: str = WORLD
    max_force_n: float = 200.0
    """Upper bound of the space (N), > 0; readings are clipped to it."""

    def __post_init__(self) -> None:
        super().__post_init__()  # checks key and attach_to
        require_positive("max_force_n", self.max_force_n)


@register_sensor(SENSOR_NAME)
class PadForceSensor(SensorBase):
    """Left and right pad normal force (N), as the backend reports it."""

    spec_type: ClassVar[type[SensorSpec]] = PadForceSpec
    attachments: ClassVar[tuple[str, ...]] = (WORLD,)
    spec: PadForceSpec

    @property
    def observation_space(self) -> gym.spaces.Box:
        return gym.spaces.Box(0.0, self.spec.max_force_n, (2,), np.float32)

    # bind(scene) and reset() are inherited: override them when the sensor needs the scene's
    # geometry (SceneGeometry) or keeps memory across steps (clear it in reset()).

    def observe(self, state: BackendState) -> NDArray[np.float32]:
        forces = np.asarray(state.pad_forces_n, dtype=np.float32)
        return np.clip(forces, 0.0, self.spec.max_force_n)

"""Camera sensors: fixed in the world or mounted on a robot link. This module holds their
shared spec and mounting, and the ``segmentation`` label camera (the paper's observation).

A camera's ``camera.position_m`` / ``target_m`` / ``up`` are given in the frame of what it is
attached to: the world (``attach_to="world"``) or a robot link (``attach_to="link:NAME"``, e.g.
a wrist camera that moves with the hand). A mounted camera renders the scene moved into the
link's frame, so every renderer works unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import ClassVar

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from tactile_core.base.geometry import invert
from tactile_core.base.validation import require_int_range, require_range
from tactile_core.physics.backend import BackendState
from tactile_core.sensing.render import Layer
from tactile_core.sensors.base import (
    LINK_PREFIX,
    WORLD,
    SceneGeometry,
    SensorBase,
    SensorContext,
    SensorSpec,
    register_sensor,
)
from tactile_core.sensors.camera import OBJECT_LABEL, ROBOT_LABEL, SegmentationCamera
from tactile_core.specs import SENSING_RESOLUTION_RANGE_M, CameraSpec

CAMERA_ATTACHMENTS: tuple[str, ...] = (WORLD, LINK_PREFIX)
CAMERA_OBJECT_RESOLUTION_M = 0.005
"""Default ``CameraSensorSpec.object_resolution_m`` (m). The default scene camera, 0.43 m
from the object, has pixels of 4.3 mm at 128 px (2.2 mm at 256), and a round side at 5 mm
edges is within h^2 / (8 r) = 0.1 mm of its circle (r = 30 mm): a small fraction of a pixel,
for about a tenth of the triangles of the pads' 1.5 mm surface."""


@dataclass(frozen=True)
class CameraSensorSpec(SensorSpec):
    """Fields shared by every camera sensor."""

    key: str = "camera"
    attach_to: str = WORLD
    camera: CameraSpec = field(default_factory=CameraSpec)
    """Pose (in the attachment's frame), field of view and clip range; its ``image_size_px``
    is replaced by ``image_size_px`` below (or the env's image size)."""
    image_size_px: int | None = None
    """Square image side (px) in [16, 1024]; None: the env's ``image_size``."""
    object_resolution_m: float | None = CAMERA_OBJECT_RESOLUTION_M
    """Edge length (m) of the object surface the camera renders where that is coarser than
    the object's sensing surface (``ObjectSpec.sensing_resolution_m``, made for the pads);
    None: that surface itself. In the range of ``sensing_resolution_m``."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.camera, CameraSpec):
            raise ValueError(
                f"{type(self).__name__}.camera must be a CameraSpec, got {type(self.camera)}"
            )
        if self.image_size_px is not None:
            require_int_range("image_size_px", self.image_size_px, 16, 1024)
        if self.object_resolution_m is not None:
            low, high = SENSING_RESOLUTION_RANGE_M
            require_range("object_resolution_m", self.object_resolution_m, low, high)
            object.__setattr__(self, "object_resolution_m", float(self.object_resolution_m))


class CameraSensorBase(SensorBase):
    """Mounting and scene layers shared by the camera sensors."""

    attachments: ClassVar[tuple[str, ...]] = CAMERA_ATTACHMENTS
    spec: CameraSensorSpec

    def __init__(self, spec: SensorSpec, context: SensorContext) -> None:
        super().__init__(spec, context)
        side = context.image_size_px if self.spec.image_size_px is None else self.spec.image_size_px
        self.side_px = side
        self.camera_spec = replace(self.spec.camera, image_size_px=side)
        self._link_row: int | None = None

    def bind(self, scene: SceneGeometry) -> None:
        super().bind(scene)
        link = self.spec.link
        self._link_row = None if link is None else scene.link_index(link)

    def mount_pose(self, state: BackendState) -> NDArray[np.float64]:
        """World pose of the frame the camera pose is given in (identity for the world)."""
        if self._link_row is None:
            return np.eye(4)
        return state.link_poses[self._link_row]

    def layers(self, state: BackendState) -> list[Layer]:
        """(label, vertices, faces) of the robot and the object, in the mount frame."""
        scene = self._bound()
        robot = scene.robot_world_vertices(state)
        obj, faces = scene.object_surface(state, self.spec.object_resolution_m)
        if self._link_row is not None:
            inv = invert(self.mount_pose(state))
            robot = robot @ inv[:3, :3].T + inv[:3, 3]
            obj = obj @ inv[:3, :3].T + inv[:3, 3]
        return [(ROBOT_LABEL, robot, scene.robot_faces), (OBJECT_LABEL, obj, faces)]


@dataclass(frozen=True)
class SegmentationSpec(CameraSensorSpec):
    """Label image: 0 background, 1 robot, 2 object (the paper's ``segmentation``)."""

    key: str = "segmentation"


@register_sensor("segmentation")
class SegmentationSensor(CameraSensorBase):
    """(1, S, S) uint8 labels from a pinhole camera, nearest surface wins."""

    spec_type: ClassVar[type[SensorSpec]] = SegmentationSpec

    def __init__(self, spec: SensorSpec, context: SensorContext) -> None:
        super().__init__(spec, context)
        self.camera = SegmentationCamera(self.camera_spec, renderer=context.renderer)

    @property
    def observation_space(self) -> gym.spaces.Box:
        return gym.spaces.Box(0, OBJECT_LABEL, (1, self.side_px, self.side_px), np.uint8)

    def observe(self, state: BackendState) -> NDArray[np.uint8]:
        return self.camera.render(self.layers(state))[None]

    def close(self) -> None:
        self.camera.close()

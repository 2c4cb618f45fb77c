"""The observation of the env: a set of sensors computed by the core from what a backend reports
(meshes, poses, forces), so every engine yields observations of the same form, made by the same
code.

The default set (:data:`DEFAULT_SENSORS` by name; as specs, with the usual changes,
:func:`tactile_core.sensors.default_sensors`) is the paper's three observations:

- ``segmentation``: (1, S, S) uint8 labels from a fixed scene camera: 0 background, 1 robot,
  2 object (:mod:`tactile_core.sensors.cameras`);
- ``tactile``: (1, S, S) float32 in [0, 1] (or uint8, x255): the left and right pad images side
  by side, each (S, S/2) (:mod:`tactile_core.sensors.gel_depth`);
- ``proprio``: (7,) float32: TCP position x, y, z (m, world), TCP roll, pitch, yaw (rad,
  extrinsic xyz, world), and the mean jaw travel from fully open (m, 0 = open, stroke/2 = shut)
  (:mod:`tactile_core.sensors.proprio`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from tactile_core.meshing import TetMesh
from tactile_core.physics.backend import BackendState, VisualMesh
from tactile_core.sensing.render import Layer
from tactile_core.sensing.surface import sensing_surface
from tactile_core.sensors.base import (
    SceneGeometry,
    Sensor,
    SensorContext,
    SensorSpec,
    build_sensors,
)
from tactile_core.sensors.camera import BACKGROUND_LABEL, OBJECT_LABEL, ROBOT_LABEL
from tactile_core.sensors.gel_depth import GelDepthSensor, GelDepthSpec, image_side_px
from tactile_core.sensors.proprio import PROPRIO_FIELDS, proprio_space
from tactile_core.specs import ObjectSpec, RobotSpec

LABEL_BACKGROUND = BACKGROUND_LABEL
LABEL_ROBOT = ROBOT_LABEL
LABEL_OBJECT = OBJECT_LABEL
DEFAULT_SENSORS: tuple[str, ...] = ("segmentation", "gel_depth", "proprio")
"""Registered names of the paper's observations (keys ``segmentation``, ``tactile``,
``proprio``)."""

__all__ = [
    "DEFAULT_SENSORS",
    "LABEL_BACKGROUND",
    "LABEL_OBJECT",
    "LABEL_ROBOT",
    "PROPRIO_FIELDS",
    "SensorSuite",
    "scene_geometry",
]


def scene_geometry(
    visuals: Sequence[VisualMesh],
    mesh: TetMesh,
    obj: ObjectSpec,
    link_names: Sequence[str],
    robot: RobotSpec | None = None,
) -> SceneGeometry:
    """Pack the robot visuals once, each matched by its link name to the row of
    ``BackendState.link_poses`` that ``link_names`` (the backend's) gives it, so posing them
    each frame is one batched transform. ``ValueError`` naming the link and the backend's
    links when a visual's link is not among them. The object is rendered as its sensing
    surface (:func:`tactile_core.sensing.surface.sensing_surface` of ``obj``, embedded in
    ``mesh``, the tetrahedral mesh whose nodes the backend reports)."""
    if not visuals:
        raise ValueError("the robot must have at least one visual mesh")
    rows = {name: i for i, name in enumerate(link_names)}
    vertices, faces, links = [], [], []
    offset = 0
    for visual in visuals:
        if visual.link not in rows:
            owner = f"robot {robot.name!r}" if robot is not None else "the robot"
            raise ValueError(
                f"link {visual.link!r} of {owner} has a visual but the backend reports no "
                f"pose for it; its links: {', '.join(link_names)}"
            )
        v = np.asarray(visual.mesh.vertices, dtype=np.float64)
        vertices.append(v)
        faces.append(np.asarray(visual.mesh.faces, dtype=np.int64) + offset)
        links.append(np.full(len(v), rows[visual.link], dtype=np.int64))
        offset += len(v)
    surface = sensing_surface(obj, mesh)
    return SceneGeometry(
        object=obj,
        object_faces=surface.faces,
        robot_vertices_local=np.vstack(vertices),
        robot_faces=np.vstack(faces),
        robot_vertex_links=np.concatenate(links),
        link_names=tuple(link_names),
        robot=robot,
        sensing_surface=surface,
        object_mesh=mesh,
    )


class SensorSuite:
    """The env's sensors, plus the gel-depth pads that the reward's contact term reads.

    Args:
        sensors: registered names (their default specs) or specs; keys must be unique.
        context: image size, renderer, robot and seed shared by the sensors.
        contact: the gel-depth spec of the reward's contact term (float32, whatever the
            observed sensors are). An observed gel-depth sensor with an equal spec is reused.
    """

    def __init__(
        self,
        sensors: Sequence[str | SensorSpec],
        context: SensorContext,
        contact: GelDepthSpec | None = None,
    ) -> None:
        if isinstance(sensors, str | SensorSpec):
            sensors = (sensors,)
        self.sensors: list[Sensor] = build_sensors(sensors, context)
        self.context = context
        contact = (contact or GelDepthSpec()).resolved(context)
        contact_side = image_side_px(contact.image_size_px, context)
        shared = [
            s
            for s in self.sensors
            if type(s) is GelDepthSensor  # a subclass may observe something else
            and _same_pads(s.spec, contact)
            and s.side_px == contact_side
        ]
        self._contact_shared = bool(shared)
        self.contact_sensor: GelDepthSensor = (
            shared[0] if shared else GelDepthSensor(contact, context)
        )
        self.observation_space = gym.spaces.Dict({s.key: s.observation_space for s in self.sensors})
        self.scene: SceneGeometry | None = None

    @property
    def keys(self) -> list[str]:
        return [s.key for s in self.sensors]

    def bind(self, scene: SceneGeometry) -> None:
        """Attach the geometry of a freshly loaded scene, then reset every sensor's memory."""
        self.scene = scene
        for sensor in self._all():
            sensor.bind(scene)
        for sensor in self._all():
            sensor.reset()

    def observe(self, state: BackendState) -> tuple[dict[str, NDArray[Any]], NDArray[np.float32]]:
        """The observation dict, and the float contact image (for the reward)."""
        if self.scene is None:
            raise RuntimeError("bind() a scene before observe()")
        obs = {s.key: s.observe(state) for s in self.sensors}
        if self._contact_shared:
            assert self.contact_sensor.last_image is not None
            return obs, self.contact_sensor.last_image
        return obs, self.contact_sensor.float_image(state)

    def layers(self, state: BackendState) -> list[Layer]:
        """(label, world vertices, faces) of the robot and the object, for any camera."""
        if self.scene is None:
            raise RuntimeError("bind() a scene first")
        return [
            (LABEL_ROBOT, self.scene.robot_world_vertices(state), self.scene.robot_faces),
            (LABEL_OBJECT, self.scene.object_surface_vertices(state), self.scene.object_faces),
        ]

    def close(self) -> None:
        for sensor in self._all():
            sensor.close()

    def _all(self) -> list[Sensor]:
        extra: list[Sensor] = [] if self._contact_shared else [self.contact_sensor]
        return [*self.sensors, *extra]


def _same_pads(a: GelDepthSpec, b: GelDepthSpec) -> bool:
    fields = ("attach_to", "pad_size_m", "gel_depth_m", "max_penetration_m", "noise_std")
    model = ("gel_model", "gel_modulus_pa", "full_scale_force_n")
    return all(getattr(a, f) == getattr(b, f) for f in (*fields, *model))


# Kept for callers of the pre-sensor API.
__all__ += ["proprio_space"]

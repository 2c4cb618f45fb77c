"""Observations rendered by the core from what a backend reports (meshes, poses, labels).

Both engines therefore yield observations of the same form, made by the same code:
- ``segmentation``: (1, S, S) uint8 labels from a fixed scene camera: 0 background, 1 robot,
  2 object;
- ``tactile``: (1, S, S) float32 in [0, 1] (or uint8, x255): the left and right pad images side
  by side, each (S, S/2), as documented in :class:`tactile_core.specs.TactileSensorSpec`;
- ``proprio``: (7,) float32: TCP position x, y, z (m, world), TCP roll, pitch, yaw (rad,
  extrinsic xyz, world), and the mean jaw travel from fully open (m, 0 = open, stroke/2 = shut).
"""

from __future__ import annotations

from typing import Literal

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from .backend import BackendState, VisualMesh
from .geometry import invert, matrix_to_rpy
from .meshing import TetMesh
from .sensors import SegmentationCamera, TactileSensor
from .specs import CameraSpec, TactileSensorSpec

LABEL_BACKGROUND = 0
LABEL_ROBOT = 1
LABEL_OBJECT = 2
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


class RobotGeometry:
    """Robot visual meshes packed once, so posing them each frame is one batched transform."""

    def __init__(self, visuals: list[VisualMesh]) -> None:
        if not visuals:
            raise ValueError("robot_visuals must hold at least one mesh")
        vertices, faces, links = [], [], []
        offset = 0
        for visual in visuals:
            v = np.asarray(visual.mesh.vertices, dtype=np.float64)
            vertices.append(v)
            faces.append(np.asarray(visual.mesh.faces, dtype=np.int64) + offset)
            links.append(np.full(len(v), visual.link_index, dtype=np.int64))
            offset += len(v)
        self.local_vertices = np.vstack(vertices)
        self.faces = np.vstack(faces)
        self.vertex_links = np.concatenate(links)

    def world_vertices(self, link_poses: NDArray[np.float64]) -> NDArray[np.float64]:
        rot = link_poses[self.vertex_links, :3, :3]
        trans = link_poses[self.vertex_links, :3, 3]
        return np.einsum("nij,nj->ni", rot, self.local_vertices) + trans


class ObservationRenderer:
    """Turns a :class:`BackendState` into the observation dict."""

    def __init__(
        self,
        sensor: TactileSensorSpec,
        camera: CameraSpec,
        renderer: str = "auto",
        tactile_dtype: Literal["float32", "uint8"] = "float32",
        seed: int | None = None,
        max_travel_m: float = 0.0425,
    ) -> None:
        if tactile_dtype not in ("float32", "uint8"):
            raise ValueError(f"tactile_dtype must be 'float32' or 'uint8', got {tactile_dtype!r}")
        self.tactile_sensor = TactileSensor(sensor, renderer=renderer, seed=seed)
        self.camera = SegmentationCamera(camera, renderer=renderer)
        self.tactile_dtype = tactile_dtype
        self.proprio_space = proprio_space(max_travel_m)
        self._robot: RobotGeometry | None = None
        self._object_faces: NDArray[np.int64] | None = None

    def bind(self, visuals: list[VisualMesh], mesh: TetMesh) -> None:
        """Attach the geometry of a freshly loaded scene."""
        self._robot = RobotGeometry(visuals)
        self._object_faces = mesh.surface_faces

    def tactile(self, state: BackendState) -> NDArray[np.float32]:
        assert self._object_faces is not None, "bind() a scene first"
        pads = [
            (state.object_vertices @ inv[:3, :3].T) + inv[:3, 3]
            for inv in (invert(state.pad_poses[0]), invert(state.pad_poses[1]))
        ]
        return self.tactile_sensor.render_pair(pads[0], pads[1], self._object_faces)

    def layers(self, state: BackendState) -> list[tuple[int, NDArray, NDArray]]:
        """(label, world vertices, faces) of the robot and the object, for any camera."""
        assert self._robot is not None and self._object_faces is not None, "bind() a scene first"
        return [
            (LABEL_ROBOT, self._robot.world_vertices(state.link_poses), self._robot.faces),
            (LABEL_OBJECT, state.object_vertices, self._object_faces),
        ]

    def segmentation(self, state: BackendState) -> NDArray[np.uint8]:
        return self.camera.render(self.layers(state))

    def proprio(self, state: BackendState) -> NDArray[np.float32]:
        pose = state.tcp_pose
        travel = float(np.mean(state.finger_positions_m))
        raw = np.concatenate([pose[:3, 3], matrix_to_rpy(pose), [travel]]).astype(np.float32)
        # Engines overshoot joint limits by fractions of a millimetre: keep obs in its space.
        return np.clip(raw, self.proprio_space.low, self.proprio_space.high)

    def observe(self, state: BackendState) -> tuple[dict[str, NDArray], NDArray[np.float32]]:
        """The observation dict, and the float tactile image (for the reward)."""
        tactile = self.tactile(state)
        stored = (
            tactile
            if self.tactile_dtype == "float32"
            else np.round(tactile * 255.0).astype(np.uint8)
        )
        obs = {
            "segmentation": self.segmentation(state)[None],
            "tactile": stored[None].astype(self.tactile_dtype, copy=False),
            "proprio": self.proprio(state),
        }
        return obs, tactile

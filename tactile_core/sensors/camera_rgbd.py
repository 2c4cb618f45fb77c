"""Colour and depth cameras: ``scene_rgb``, ``scene_depth`` (fixed in the world) and
``wrist_rgb``, ``wrist_depth`` (mounted on the palm, moving with the hand).

They see what the ``segmentation`` camera sees (the robot's visual meshes and the object's
deformed surface, posed by the backend state), plus the floor: the plane z = 0 of the world,
drawn as one quad centred under the camera that reaches past everything the camera can see
before its far plane (``include_floor=False`` leaves it out). A link-mounted camera renders the
scene moved into the link's frame (see :mod:`tactile_core.sensors.cameras`); the floor and the
light stay fixed in the world.

Observations, for an image side S:

- RGB (:class:`RGBCameraSpec`): (3, S, S) uint8, channels R, G, B. The object has its
  ``ObjectSpec.color_rgba`` (alpha ignored: every surface is opaque); the robot, the floor and
  the background (no surface, or beyond ``far_m``) the colours of the spec. One directional
  light plus ambient light, Lambert shading with one normal per triangle (flat shading)::

      colour = albedo * (ambient_intensity + diffuse_intensity * max(0, n . l))

  clipped to [0, 1] and scaled to 0..255, where ``n`` is the triangle's unit normal turned
  towards the camera (so open or inverted surfaces are lit as seen) and ``l`` the unit vector
  towards the light. The background is not shaded.
- depth (:class:`DepthCameraSpec`): (1, S, S) float32, the z of the nearest surface along the
  camera's optical axis (not the distance along the ray), in metres, in
  [``camera.near_m``, ``camera.far_m``]. A pixel that sees no surface (or only surfaces beyond
  ``far_m``) holds ``far_m``. Surfaces nearer than ``near_m`` are clipped away, as by a GL near
  plane: the pixel then shows what lies behind them.

Every image is sampled at pixel centres with the nearest surface winning, by the same code as
the segmentation camera (:func:`tactile_core.render.raster.perspective_surface`), so the object
and robot pixels of an RGB or depth camera are those that a segmentation camera with the same
pose labels (the floor aside, which may hide what lies below z = 0).

Renderer: these cameras always render with the numpy rasteriser, whatever the env's
``renderer`` (``"numpy"``, ``"pyrender"`` or ``"auto"``; an unknown name is still refused):
it is the faster one for these small scenes on a CPU, and the images do not depend on a GL
driver's lighting. The ``segmentation`` sensor follows ``renderer`` as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar, NamedTuple

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from ..backend import BackendState
from ..geometry import invert
from ..render import renderer_names
from ..render.raster import perspective_surface
from ..specs import CameraSpec
from ..validation import require_range, require_vector
from .base import SensorContext, SensorSpec, register_sensor
from .camera import BACKGROUND_LABEL, OBJECT_LABEL, ROBOT_LABEL, SegmentationCamera
from .cameras import CameraSensorBase, CameraSensorSpec

FLOOR_LABEL = 3
"""Label of the floor in :attr:`CameraSurface.labels` (after robot 1 and object 2)."""

WRIST_CAMERA = CameraSpec(
    position_m=(0.0, 0.05, 0.075),
    target_m=(0.0, 0.0, -0.01),
    up=(0.0, 0.0, 1.0),
    fov_y_deg=80.0,
    near_m=0.01,
    far_m=1.0,
)
"""Default pose of the wrist cameras, in the palm (= TCP) frame of the floating 2F-85: just
off the palm's +y side, 30 mm above the palm's underside, looking down between the open jaws
at a point 10 mm below the TCP; the palm is at the top of the image, the fingertips towards
the bottom, the jaws close left-right. The object, once aligned, fills the middle."""

_FLOOR_FACES = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64)


def _require_bool(field_name: str, value: object) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"{field_name} must be True or False, got {value!r}")
    return bool(value)


def _require_rgb(field_name: str, value: object) -> tuple[float, float, float]:
    if isinstance(value, str | bytes) or not hasattr(value, "__len__"):
        raise ValueError(f"{field_name} must be 3 numbers in [0, 1] (R, G, B), got {value!r}")
    try:
        rgb = require_vector(field_name, value, 3)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        if field_name in str(exc):
            raise
        raise ValueError(
            f"{field_name} must be 3 numbers in [0, 1] (R, G, B), got {value!r}"
        ) from exc
    for i, channel in enumerate(rgb):
        require_range(f"{field_name}[{i}]", channel, 0.0, 1.0)
    return rgb  # type: ignore[return-value]


def _require_number(field_name: str, value: object, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ValueError(f"{field_name} must be a number in [{low}, {high}], got {value!r}")
    return require_range(field_name, float(value), low, high)


@dataclass(frozen=True)
class SurfaceCameraSpec(CameraSensorSpec):
    """Fields shared by the RGB and depth cameras."""

    include_floor: bool = True
    """Draw the world's floor (the plane z = 0) as well as the robot and the object."""

    def __post_init__(self) -> None:
        super().__post_init__()
        _require_bool(f"{type(self).__name__}.include_floor", self.include_floor)


@dataclass(frozen=True)
class RGBCameraSpec(SurfaceCameraSpec):
    """A lit colour camera: (3, S, S) uint8 (see the module docstring for the shading)."""

    key: str = "scene_rgb"
    robot_rgb: tuple[float, float, float] = (0.45, 0.45, 0.5)
    """Colour of every robot link, each channel in [0, 1]."""
    floor_rgb: tuple[float, float, float] = (0.62, 0.6, 0.56)
    """Colour of the floor, each channel in [0, 1]."""
    background_rgb: tuple[float, float, float] = (0.82, 0.88, 0.95)
    """Colour where no surface is seen (unshaded), each channel in [0, 1]."""
    light_direction: tuple[float, float, float] = (-0.5, 0.2, -1.0)
    """Direction in which the light travels, in the world frame (need not be unit length,
    must not be zero): the default comes down from above, from +x and slightly -y (the side of
    the default scene camera), so the faces of an object that it sees are lit differently."""
    ambient_intensity: float = 0.3
    """Share of the albedo that every surface shows, lit or not, in [0, 1]."""
    diffuse_intensity: float = 0.7
    """Share of the albedo added on a surface facing the light, in [0, 1] (colours above 1 are
    clipped)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        name = type(self).__name__
        for attr in ("robot_rgb", "floor_rgb", "background_rgb"):
            object.__setattr__(self, attr, _require_rgb(f"{name}.{attr}", getattr(self, attr)))
        light_field = f"{name}.light_direction"
        if isinstance(self.light_direction, str | bytes) or not hasattr(
            self.light_direction, "__len__"
        ):
            raise ValueError(f"{light_field} must be 3 numbers, got {self.light_direction!r}")
        try:
            light = require_vector(light_field, self.light_direction, 3)
        except (TypeError, ValueError) as exc:
            if light_field in str(exc):
                raise
            raise ValueError(
                f"{light_field} must be 3 numbers, got {self.light_direction!r}"
            ) from exc
        if math.hypot(*light) < 1e-9:
            raise ValueError(f"{light_field} must not be the zero vector, got {light}")
        object.__setattr__(self, "light_direction", light)
        for attr in ("ambient_intensity", "diffuse_intensity"):
            value = _require_number(f"{name}.{attr}", getattr(self, attr), 0.0, 1.0)
            object.__setattr__(self, attr, value)


@dataclass(frozen=True)
class DepthCameraSpec(SurfaceCameraSpec):
    """A metric depth camera: (1, S, S) float32 z along the optical axis (m), ``far_m`` where
    no surface is seen (see the module docstring)."""

    key: str = "scene_depth"


class CameraSurface(NamedTuple):
    """The nearest surface at every pixel of one frame, each array (S, S)."""

    depth_m: NDArray[np.float64]
    """z along the optical axis (m), ``+inf`` where no surface is seen."""
    labels: NDArray[np.uint8]
    """0 background, 1 robot, 2 object, 3 floor (:data:`FLOOR_LABEL`)."""
    face: NDArray[np.int64]
    """Row of the frame's triangle list (robot, then object, then floor), -1 where none."""


class SurfaceCameraBase(CameraSensorBase):
    """Rasterises robot, object and floor in the mount frame: shared by RGB and depth."""

    spec: SurfaceCameraSpec

    def __init__(self, spec: SensorSpec, context: SensorContext) -> None:
        super().__init__(spec, context)
        if context.renderer not in renderer_names():
            raise ValueError(
                f"unknown renderer {context.renderer!r}; valid names: {', '.join(renderer_names())}"
            )
        # Only its view and projection are used: RGB and depth always rasterise with numpy.
        self.camera = SegmentationCamera(self.camera_spec, renderer="numpy")
        half_fov = math.radians(self.camera_spec.fov_y_deg) / 2.0
        # Everything the camera can draw lies within this horizontal distance of it.
        self._floor_half_m = (
            1.01 * self.camera_spec.far_m * math.sqrt(1 + 2 * math.tan(half_fov) ** 2)
        )
        self._floor_colour_rows = 0

    def scene_triangles(
        self, state: BackendState
    ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
        """(vertices, faces, face labels) of the frame in the mount frame: the robot's
        triangles first, then the object's, then the floor's two (if drawn)."""
        (_, robot, robot_faces), (_, obj, obj_faces) = self.layers(state)
        parts_v = [robot, obj]
        parts_f = [robot_faces, obj_faces + len(robot)]
        counts = [len(robot_faces), len(obj_faces)]
        if self.spec.include_floor:
            parts_v.append(self._floor_corners(state))
            parts_f.append(_FLOOR_FACES + len(robot) + len(obj))
            counts.append(2)
        labels = np.repeat(
            np.array([ROBOT_LABEL, OBJECT_LABEL, FLOOR_LABEL][: len(counts)], np.int64), counts
        )
        return np.concatenate(parts_v), np.concatenate(parts_f), labels

    def _floor_corners(self, state: BackendState) -> NDArray[np.float64]:
        mount = self.mount_pose(state)
        eye = mount[:3, :3] @ np.asarray(self.camera_spec.position_m) + mount[:3, 3]
        h = self._floor_half_m
        corners = np.array([[-h, -h, 0.0], [h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0]])
        corners[:, :2] += eye[:2]
        if self._link_row is None:
            return corners
        inv = invert(mount)
        return corners @ inv[:3, :3].T + inv[:3, 3]

    def _surface(
        self, state: BackendState
    ) -> tuple[CameraSurface, NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
        vertices, faces, face_labels = self.scene_triangles(state)
        depth, face = perspective_surface(self.camera.view, vertices, faces)
        labels = np.where(face >= 0, face_labels[np.maximum(face, 0)], BACKGROUND_LABEL)
        return CameraSurface(depth, labels.astype(np.uint8), face), vertices, faces, face_labels

    def surface(self, state: BackendState) -> CameraSurface:
        """Depth, label and triangle of the nearest surface at every pixel of this frame."""
        return self._surface(state)[0]


@register_sensor("scene_rgb", RGBCameraSpec())
@register_sensor(
    "wrist_rgb", RGBCameraSpec(key="wrist_rgb", attach_to="link:palm", camera=WRIST_CAMERA)
)
class RGBCameraSensor(SurfaceCameraBase):
    """(3, S, S) uint8 lit colour image; see the module docstring."""

    spec_type: ClassVar[type[SensorSpec]] = RGBCameraSpec
    spec: RGBCameraSpec

    def __init__(self, spec: SensorSpec, context: SensorContext) -> None:
        super().__init__(spec, context)
        light = -np.asarray(self.spec.light_direction)
        self._to_light_world = light / np.linalg.norm(light)
        self._background = np.asarray(self.spec.background_rgb)

    @property
    def observation_space(self) -> gym.spaces.Box:
        return gym.spaces.Box(0, 255, (3, self.side_px, self.side_px), np.uint8)

    def face_colours(
        self,
        state: BackendState,
        vertices: NDArray[np.float64],
        faces: NDArray[np.int64],
        face_labels: NDArray[np.int64],
    ) -> NDArray[np.float64]:
        """(F, 3) shaded colour in [0, 1] of each mount-frame triangle."""
        scene = self._bound()
        albedo = np.array(
            [
                self._background,  # unused: label 0 has no triangles
                self.spec.robot_rgb,
                scene.object.color_rgba[:3],
                self.spec.floor_rgb,
            ]
        )[face_labels]
        tri = vertices[faces]
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        length = np.linalg.norm(normal, axis=1)
        normal /= np.where(length > 0.0, length, 1.0)[:, None]
        # Turn each normal towards the camera, so a surface is lit as it is seen.
        eye = np.asarray(self.camera_spec.position_m)
        facing = np.einsum("ij,ij->i", normal, eye - tri[:, 0])
        normal *= np.where(facing < 0.0, -1.0, 1.0)[:, None]
        to_light = self.mount_pose(state)[:3, :3].T @ self._to_light_world
        lambert = np.maximum(normal @ to_light, 0.0)
        shade = self.spec.ambient_intensity + self.spec.diffuse_intensity * lambert
        return np.minimum(albedo * shade[:, None], 1.0)

    def render(self, state: BackendState) -> tuple[NDArray[np.uint8], CameraSurface]:
        """(S, S, 3) uint8 colour image of this frame, and the surface it shows."""
        surface, vertices, faces, face_labels = self._surface(state)
        colours = self.face_colours(state, vertices, faces, face_labels)
        # Row F of the table is the background, picked by face == -1.
        table = np.vstack([colours, self._background])
        rgb = table[surface.face]
        return np.rint(rgb * 255.0).astype(np.uint8), surface

    def observe(self, state: BackendState) -> NDArray[np.uint8]:
        rgb, _ = self.render(state)
        return np.ascontiguousarray(rgb.transpose(2, 0, 1))


@register_sensor("scene_depth", DepthCameraSpec())
@register_sensor(
    "wrist_depth", DepthCameraSpec(key="wrist_depth", attach_to="link:palm", camera=WRIST_CAMERA)
)
class DepthCameraSensor(SurfaceCameraBase):
    """(1, S, S) float32 depth along the optical axis (m); see the module docstring."""

    spec_type: ClassVar[type[SensorSpec]] = DepthCameraSpec
    spec: DepthCameraSpec

    @property
    def observation_space(self) -> gym.spaces.Box:
        near, far = self.camera_spec.near_m, self.camera_spec.far_m
        return gym.spaces.Box(near, far, (1, self.side_px, self.side_px), np.float32)

    def observe(self, state: BackendState) -> NDArray[np.float32]:
        depth = self.surface(state).depth_m
        near, far = self.camera_spec.near_m, self.camera_spec.far_m
        out = np.clip(np.where(np.isfinite(depth), depth, far), near, far).astype(np.float32)
        # float32 rounding must not leave the observation space.
        return np.clip(out, np.float32(near), np.float32(far))[None]

"""Colour and depth cameras: ``scene_rgb``, ``scene_depth`` (fixed in the world) and
``wrist_rgb``, ``wrist_depth`` (mounted on the palm, moving with the hand).

They see what the ``segmentation`` camera sees (the robot's visual meshes and the object's
deformed surface, posed by the backend state), plus the floor: the whole plane z = 0 of the
world, intersected exactly with every pixel's ray (as a quad larger than the view would be
rasterised; ``include_floor=False`` leaves it out). A link-mounted camera renders the scene
moved into the link's frame (see :mod:`tactile_core.sensors.cameras`); the floor and the light
stay fixed in the world.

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
the segmentation camera (:func:`tactile_core.sensing.render.raster.perspective_surface`), so the
object
and robot pixels of an RGB or depth camera are those that a segmentation camera with the same
pose labels (the floor aside, which may hide what lies below z = 0).

Cost (numpy, one CPU core, the 2F-85 and a ~150-triangle object): about 0.8 ms (RGB) and
0.7 ms (depth) per 128 px scene image, 1.5 and 1.3 ms for the wrist view, which the object
fills; about 0.6 to 0.8 ms at 64 px.

Renderer: these cameras always render with the numpy rasteriser, whatever the env's
``renderer`` (``"numpy"``, ``"pyrender"`` or ``"auto"``; an unknown name is still refused):
it is the faster one for these small scenes on a CPU, and the images do not depend on a GL
driver's lighting. The ``segmentation`` sensor follows ``renderer`` as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from tactile_core.base.geometry import invert
from tactile_core.base.validation import require_range, require_vector
from tactile_core.physics.backend import BackendState
from tactile_core.sensing.render import renderer_names
from tactile_core.sensing.render.raster import perspective_surface
from tactile_core.sensors.base import SensorContext, SensorSpec, register_sensor
from tactile_core.sensors.camera import (
    BACKGROUND_LABEL,
    OBJECT_LABEL,
    ROBOT_LABEL,
    SegmentationCamera,
)
from tactile_core.sensors.cameras import CameraSensorBase, CameraSensorSpec
from tactile_core.specs import CameraSpec

FLOOR_LABEL = 3
"""Label of the floor in :attr:`CameraSurface.labels` (after robot 1 and object 2)."""

WRIST_CAMERA = CameraSpec(
    position_m=(0.0, -0.08, 0.09),
    target_m=(0.0, 0.0, -0.005),
    up=(0.0, 0.0, 1.0),
    fov_y_deg=70.0,
    near_m=0.01,
    far_m=1.0,
)
"""Default pose of the wrist cameras, in the palm (= TCP) frame of the 2F-85 (both robots): on
a bracket 80 mm out along -y (across the jaws' closing axis x) and 90 mm above the TCP (45 mm
above the palm's underside), looking down at 50 degrees between the jaws at a point 5 mm below
the TCP. The palm's side is a band at the top of the image, the jaws come in from the left and
right edges (left jaw on the image's left), and an aligned object fills the middle; the floor
lies behind it. Depth up to 1 m."""

WRIST_MOUNT = "link:palm"
"""Where the wrist cameras are attached."""


def _require_bool(field_name: str, value: object) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"{field_name} must be True or False, got {value!r}")
    return bool(value)


def _require_triple(field_name: str, value: object, meaning: str) -> tuple[float, float, float]:
    message = f"{field_name} must be {meaning}, got {value!r}"
    if isinstance(value, str | bytes) or not hasattr(value, "__len__"):
        raise ValueError(message)
    try:
        return require_vector(field_name, value, 3)  # type: ignore[arg-type, return-value]
    except (TypeError, ValueError) as exc:
        if field_name in str(exc):  # already names the field (length, finiteness)
            raise
        raise ValueError(message) from exc


def _require_rgb(field_name: str, value: object) -> tuple[float, float, float]:
    rgb = _require_triple(field_name, value, "3 numbers in [0, 1] (R, G, B)")
    for i, channel in enumerate(rgb):
        require_range(f"{field_name}[{i}]", channel, 0.0, 1.0)
    return rgb


def _require_number(field_name: str, value: object, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ValueError(f"{field_name} must be a number in [{low}, {high}], got {value!r}")
    return require_range(field_name, float(value), low, high)


@dataclass(frozen=True)
class SurfaceCameraSpec(CameraSensorSpec):
    """Fields shared by the RGB and depth cameras."""

    include_floor: bool = True
    """Draw the world's floor (the plane z = 0) as well as the robot and the object."""
    cull_back_faces: bool = True
    """Skip triangles facing away from the camera: exact for closed, outward-wound meshes (the
    object's surface, primitive robot visuals) and about 1.5x faster; off by itself in a frame
    where the near plane cuts a mesh open. Turn it off for a robot with open or inconsistently
    wound mesh visuals."""

    def __post_init__(self) -> None:
        super().__post_init__()
        floor = _require_bool(f"{type(self).__name__}.include_floor", self.include_floor)
        object.__setattr__(self, "include_floor", floor)
        cull = _require_bool(f"{type(self).__name__}.cull_back_faces", self.cull_back_faces)
        object.__setattr__(self, "cull_back_faces", cull)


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
    light_direction: tuple[float, float, float] = (-0.4, 0.5, -1.0)
    """Direction in which the light travels, in the world frame (need not be unit length,
    must not be zero): the default comes down from above, from the +x and -y side (where the
    scene and wrist cameras are), so the top, +x and -y faces of a box are lit differently."""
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
        light = _require_triple(light_field, self.light_direction, "3 numbers (x, y, z)")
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
    """Row of the frame's triangle list (:meth:`SurfaceCameraBase.scene_triangles`: the
    robot's, then the object's), F (the number of triangles) for the floor, -1 for none."""


class SurfaceCameraBase(CameraSensorBase):
    """Robot and object rasterised in the mount frame, plus the floor: shared by RGB and depth.

    The floor is the whole plane z = 0 of the world, intersected with each pixel's ray (what
    rasterising a quad reaching beyond the far plane gives, without its fragments); where it
    and a mesh are equally near, the mesh wins (an object resting on the floor).
    """

    spec: SurfaceCameraSpec

    def __init__(self, spec: SensorSpec, context: SensorContext) -> None:
        super().__init__(spec, context)
        if context.renderer not in renderer_names():
            raise ValueError(
                f"unknown renderer {context.renderer!r}; valid names: {', '.join(renderer_names())}"
            )
        # Only its view and projection are used: RGB and depth always rasterise with numpy.
        self.camera = SegmentationCamera(self.camera_spec, renderer="numpy")
        view = self.camera.view
        # Camera-frame ray through every pixel centre, scaled to z = 1 (so t along it is depth).
        v, u = np.mgrid[0 : view.height, 0 : view.width] + 0.5
        self._rays = np.stack(
            [((u - view.cx) / view.fx).ravel(), ((v - view.cy) / view.fy).ravel()], axis=1
        )

    def scene_triangles(
        self, state: BackendState
    ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
        """(vertices, faces, face labels) in the mount frame: the robot's triangles, then the
        object's (the floor is not a triangle; see the class docstring)."""
        (_, robot, robot_faces), (_, obj, obj_faces) = self.layers(state)
        labels = np.repeat(
            np.array([ROBOT_LABEL, OBJECT_LABEL], np.int64), [len(robot_faces), len(obj_faces)]
        )
        return (
            np.concatenate([robot, obj]),
            np.concatenate([robot_faces, obj_faces + len(robot)]),
            labels,
        )

    def floor_plane(self, state: BackendState) -> tuple[NDArray[np.float64], float]:
        """The floor in the camera frame: unit normal n (world +z) and offset d, n . x = d."""
        mount = self.mount_pose(state)
        to_camera = self.camera.view.world_to_camera @ invert(mount)
        normal = to_camera[:3, :3] @ np.array([0.0, 0.0, 1.0])
        return normal, float(normal @ to_camera[:3, 3])

    def floor_depth(self, state: BackendState) -> NDArray[np.float64]:
        """(S * S,) depth of the floor at every pixel centre (m), +inf where it is not drawn
        (behind the camera, or outside [near, far])."""
        normal, offset = self.floor_plane(state)
        denom = self._rays @ normal[:2] + normal[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = offset / denom
        view = self.camera.view
        ok = (t >= view.near_m * (1.0 - 1e-9)) & (t <= view.far_m)
        return np.where(ok, t, np.inf)

    def _surface(
        self, state: BackendState
    ) -> tuple[CameraSurface, NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
        # An RGB and a depth camera with one pose rasterise the scene once per state.
        s = self.spec
        key = ("camera_surface", self.camera_spec, s.attach_to, s.include_floor, s.cull_back_faces)
        return self._bound().cache.get(state, key, lambda: self._compute_surface(state))

    def _compute_surface(
        self, state: BackendState
    ) -> tuple[CameraSurface, NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
        vertices, faces, face_labels = self.scene_triangles(state)
        view = self.camera.view
        # A mesh cut open by the near plane shows its inside, where culling is not exact.
        cull = self.spec.cull_back_faces and bool(
            (view.to_camera(vertices)[:, 2] >= view.near_m).all()
        )
        depth, face = perspective_surface(view, vertices, faces, cull_back_faces=cull)
        if self.spec.include_floor:
            floor = self.floor_depth(state).reshape(depth.shape)
            below = floor < depth
            np.copyto(depth, floor, where=below)
            np.copyto(face, len(faces), where=below)
        # Rows F (floor) and F + 1 (background, also picked by face == -1) follow the faces.
        table = np.concatenate([face_labels, [FLOOR_LABEL, BACKGROUND_LABEL]]).astype(np.uint8)
        return CameraSurface(depth, np.take(table, face), face), vertices, faces, face_labels

    def surface(self, state: BackendState) -> CameraSurface:
        """Depth, label and triangle of the nearest surface at every pixel of this frame."""
        return self._surface(state)[0]


@register_sensor("scene_rgb", RGBCameraSpec())
@register_sensor(
    "wrist_rgb", RGBCameraSpec(key="wrist_rgb", attach_to=WRIST_MOUNT, camera=WRIST_CAMERA)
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

    def _shade(
        self,
        albedo: NDArray[np.float64],
        normal: NDArray[np.float64],
        to_light: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        lambert = np.maximum(normal @ to_light, 0.0)
        shade = self.spec.ambient_intensity + self.spec.diffuse_intensity * lambert
        return np.minimum(albedo * shade[..., None], 1.0)

    def face_colours(
        self,
        state: BackendState,
        vertices: NDArray[np.float64],
        faces: NDArray[np.int64],
        face_labels: NDArray[np.int64],
    ) -> NDArray[np.float64]:
        """(F + 2, 3) colours in [0, 1]: each shaded mount-frame triangle, then the shaded
        floor, then the background (the rows that :attr:`CameraSurface.face` picks)."""
        scene = self._bound()
        # Albedo by label (0, the background, has no triangles).
        palette = np.array([self._background, self.spec.robot_rgb, scene.object.color_rgba[:3]])
        tri = vertices[faces]
        e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        normal = e1[:, [1, 2, 0]] * e2[:, [2, 0, 1]] - e1[:, [2, 0, 1]] * e2[:, [1, 2, 0]]
        length = np.linalg.norm(normal, axis=1)
        normal /= np.where(length > 0.0, length, 1.0)[:, None]
        # Turn each normal towards the camera, so a surface is lit as it is seen.
        eye = np.asarray(self.camera_spec.position_m)
        facing = np.einsum("ij,ij->i", normal, eye - tri[:, 0])
        normal *= np.where(facing < 0.0, -1.0, 1.0)[:, None]
        mount = self.mount_pose(state)
        meshes = self._shade(palette[face_labels], normal, mount[:3, :3].T @ self._to_light_world)
        # The floor's normal in the world: up, or down for a camera below it.
        eye_z = mount[2, :3] @ eye + mount[2, 3]
        floor_up = np.array([0.0, 0.0, 1.0 if eye_z >= 0.0 else -1.0])
        floor = self._shade(np.asarray(self.spec.floor_rgb), floor_up, self._to_light_world)
        return np.vstack([meshes, floor, self._background])

    def _palette(
        self, state: BackendState
    ) -> tuple[NDArray[np.uint8], NDArray[np.int64], CameraSurface]:
        # uint8 colour table, the row of it that every pixel shows, and the surface.
        surface, vertices, faces, face_labels = self._surface(state)
        table = self.face_colours(state, vertices, faces, face_labels)
        # face == -1 picks the last row, the background.
        return np.rint(table * 255.0).astype(np.uint8), surface.face, surface

    def render(self, state: BackendState) -> tuple[NDArray[np.uint8], CameraSurface]:
        """(S, S, 3) uint8 colour image of this frame, and the surface it shows."""
        table, rows, surface = self._palette(state)
        return np.take(table, rows, axis=0), surface

    def observe(self, state: BackendState) -> NDArray[np.uint8]:
        table, rows, _ = self._palette(state)
        return np.take(np.ascontiguousarray(table.T), rows, axis=1)  # (3, S, S); fast gather


@register_sensor("scene_depth", DepthCameraSpec())
@register_sensor(
    "wrist_depth", DepthCameraSpec(key="wrist_depth", attach_to=WRIST_MOUNT, camera=WRIST_CAMERA)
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
        depth = self.surface(state).depth_m.astype(np.float32)
        near, far = self.camera_spec.near_m, self.camera_spec.far_m
        # No surface (+inf) becomes far; clipped in float32, so rounding never leaves the space.
        return np.clip(depth, np.float32(near), np.float32(far))[None]

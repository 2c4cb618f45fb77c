"""The fixed scene camera that renders the segmentation observation."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tactile_core.sensing.render import AUTO, Layer, PinholeView, make_camera_renderer
from tactile_core.sensors.tactile import check_faces, check_vertices
from tactile_core.specs import CameraSpec

BACKGROUND_LABEL = 0
ROBOT_LABEL = 1
OBJECT_LABEL = 2


def look_at(position: ArrayLike, target: ArrayLike, up: ArrayLike) -> NDArray[np.float64]:
    """World-to-camera transform (4x4) of a camera at ``position`` looking at ``target``.

    Camera frame in the OpenCV convention: x right, y down (image rows), z forward (depth),
    with ``up`` pointing towards the top of the image.
    """
    pos = np.asarray(position, dtype=np.float64)
    forward = np.asarray(target, dtype=np.float64) - pos
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(up, dtype=np.float64))
    norm = float(np.linalg.norm(right))
    if norm < 1e-9:
        shown = tuple(cast("Iterable[Any]", up))  # iterable: np.cross took it as a vector
        raise ValueError(f"up {shown} must not be parallel to the viewing direction")
    right /= norm
    down = np.cross(forward, right)
    m = np.eye(4)
    m[:3, :3] = np.stack([right, down, forward])
    m[:3, 3] = -m[:3, :3] @ pos
    return m


class SegmentationCamera:
    """A fixed pinhole camera rendering a label image by z-buffer (the nearest surface wins).

    The camera sits at ``spec.position_m`` looking at ``spec.target_m`` with ``spec.up``
    towards the top of the image; square image of ``image_size_px`` with vertical field of view
    ``fov_y_deg``; surfaces are clipped to ``near_m <= depth <= far_m`` (triangles crossing the
    near plane are clipped, by both renderers). Background is 0; each layer paints its own label
    (conventionally :data:`ROBOT_LABEL` = 1 and :data:`OBJECT_LABEL` = 2).

    Args:
        spec: pose, field of view, size and clip range.
        renderer: ``"auto"``, ``"numpy"``, ``"pyrender"`` or a registered name; see
            :class:`tactile_core.sensors.TactileSensor`.
    """

    def __init__(self, spec: CameraSpec, renderer: str = AUTO) -> None:
        if not isinstance(spec, CameraSpec):
            raise ValueError(f"spec must be a CameraSpec, got {type(spec).__name__}")
        self.spec = spec
        size = spec.image_size_px
        focal = 0.5 * size / math.tan(math.radians(spec.fov_y_deg) / 2.0)
        self.view = PinholeView(
            width=size,
            height=size,
            fx=focal,
            fy=focal,
            cx=0.5 * size,
            cy=0.5 * size,
            near_m=spec.near_m,
            far_m=spec.far_m,
            world_to_camera=look_at(spec.position_m, spec.target_m, spec.up),
        )
        self._renderer = make_camera_renderer(renderer, self.view)

    @property
    def renderer_name(self) -> str:
        """The renderer in use (what ``"auto"`` resolved to)."""
        return self._renderer.name

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape (height, width)."""
        return self.view.height, self.view.width

    @property
    def intrinsics(self) -> NDArray[np.float64]:
        """3x3 camera matrix K (pixels); pixel (row r, column c) spans u in [c, c + 1)."""
        return self.view.intrinsics

    @property
    def view_matrix(self) -> NDArray[np.float64]:
        """4x4 world-to-camera transform, OpenCV camera axes (x right, y down, z forward)."""
        return self.view.world_to_camera.copy()

    def project(self, points_world: ArrayLike) -> NDArray[np.float64]:
        """Continuous pixel coordinates (u, v) of (N, 3) world points, shape (N, 2).

        ``floor(u)`` is the column and ``floor(v)`` the row of the pixel the point falls in
        (pixel centres at half-integers). Points at or behind the camera plane give NaN.
        """
        pts = check_vertices("points_world", points_world)
        cam = self.view.to_camera(pts)
        uv = np.full((len(pts), 2), np.nan)
        front = cam[:, 2] > 0.0
        uvw = cam[front] @ self.view.intrinsics.T
        uv[front] = uvw[:, :2] / uvw[:, 2:3]
        return uv

    def render(self, layers: Sequence[Layer]) -> NDArray[np.uint8]:
        """Label image (H, W) uint8 of (label, vertices_world (N, 3), faces (F, 3)) layers.

        Labels must be integers in [1, 255] (0 is the background). Where layers overlap, the
        surface nearest the camera wins.
        """
        checked: list[Layer] = []
        for i, layer in enumerate(layers):
            if not isinstance(layer, Sequence) or len(layer) != 3:
                raise ValueError(f"layers[{i}] must be a (label, vertices, faces) tuple")
            label, vertices, faces = layer
            if isinstance(label, bool) or not isinstance(label, int | np.integer):
                raise ValueError(f"layers[{i}] label must be an integer, got {label!r}")
            if not 1 <= int(label) <= 255:
                raise ValueError(f"layers[{i}] label must be in [1, 255], got {label}")
            v = check_vertices(f"layers[{i}] vertices", vertices)
            f = check_faces(f"layers[{i}] faces", faces, len(v))
            checked.append((int(label), v, f))
        return self._renderer.labels(checked)

    def close(self) -> None:
        """Release the renderer's resources (its GL context, if any)."""
        self._renderer.close()

"""``gel_markers``: the displacement field of a marker grid printed on each pad's gel.

Markers. ``marker_rows x marker_cols`` markers per pad sit at the centres of the cells of a grid
tiling the sensing area (row 0 at the pad's +y edge, column 0 at its -x edge, as in the
``gel_depth`` image). Each marker's displacement ``(dx, dy, dz)`` is given in the pad frame
(metres):

- in-plane ``(dx, dy)``: the displacement, since their contact began, of the object's surface
  points in contact with the pad (:mod:`tactile_core.sensors.tracking`: the points are the same
  bits of the object at every step, so slip and shear show), averaged at the marker with
  Gaussian weights of the points' *current* distances to it (sigma =
  ``interpolation_radius_m / 2``; a point counts only within ``interpolation_radius_m`` of the
  marker along x and along y); zero where no contact point lies that close. A marker thus moves
  the way the touching surface moved relative to the pad, and relaxes when the surface leaves
  it;
- normal ``dz``: minus the mean gel penetration over the marker's cell (the gel surface is
  pushed towards the pad, along -z), in ``[-gel_depth_m, 0]``, from the ``gel_depth`` renderer:
  by default the indentation of the gel carrying the pad's force, or with
  ``gel_model="proximity"`` how far into the gel the nearest surface reaches.

In-plane components are clipped to ``[-max_displacement_m, max_displacement_m]``.

Outputs (``output``):

- ``"field"``: float32 ``(P, marker_rows, marker_cols, 3)``, P = 1 or 2 observed pads (left
  first), inside ``Box(low=(-D, -D, -gel_depth_m), high=(D, D, 0))`` per marker,
  D = ``max_displacement_m``;
- ``"image"``: uint8 ``(1, S, S/2 x P)``, the pads side by side like ``gel_depth``: a dark gel
  with a bright dot (255, anti-aliased) at every marker's displaced position; a dot's radius is
  ``dot_radius_m``, growing by up to half of it with the penetration (x ``1 + 0.5 |dz| /
  gel_depth_m``). Dots clip at the pad's edges.

For both, give two specs with different keys (they share one tracker: the work is done once).
The sensor has memory: ``reset()`` forgets every contact (the env calls it after every
``bind``). Engine-free: it reads only ``BackendState`` and the bound ``SceneGeometry``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Literal

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from tactile_core.base.validation import require_choice, require_range
from tactile_core.physics.backend import BackendState
from tactile_core.sensors.base import SensorContext, SensorSpec, register_sensor
from tactile_core.sensors.gel_depth import image_side_px
from tactile_core.sensors.taxel_grid import TaxelGridSensor
from tactile_core.sensors.tracking import TrackedPadSpec, require_grid

MAX_MARKERS_PER_AXIS = 128


@dataclass(frozen=True)
class GelMarkersSpec(TrackedPadSpec):
    """A marker grid on each pad's gel (see the module doc)."""

    key: str = "gel_markers"
    # 2.5 mm pitch; the same 16 x 8 grid as pad_pressure's taxels, so the two share one render.
    marker_rows: int = 16
    """Markers along the pad's length (y), in [1, 128]."""
    marker_cols: int = 8
    """Markers across the pad's width (x), in [1, 128]."""
    output: Literal["field", "image"] = "field"
    """``"field"``: (P, rows, cols, 3) float32 displacements (m); ``"image"``: (1, S, S/2 x P)
    uint8 dots at the displaced marker positions."""
    max_displacement_m: float = 0.005
    """Bound of the in-plane displacement (m), in (0, 0.05]; larger ones are clipped."""
    samples_per_cell: int = 4
    """Depth samples per marker cell along each axis for the normal component, in [1, 8]."""
    dot_radius_m: float = 0.0005
    """Radius of a marker dot in the image (m), in (0, 0.01]."""

    def __post_init__(self) -> None:
        super().__post_init__()
        require_grid("marker_rows", self.marker_rows, MAX_MARKERS_PER_AXIS)
        require_grid("marker_cols", self.marker_cols, MAX_MARKERS_PER_AXIS)
        require_choice("output", self.output, ("field", "image"))
        require_range("max_displacement_m", self.max_displacement_m, 0.0, 0.05, low_inclusive=False)
        require_grid("samples_per_cell", self.samples_per_cell, 8)
        require_range("dot_radius_m", self.dot_radius_m, 0.0, 0.01, low_inclusive=False)


@register_sensor("gel_markers")
class GelMarkersSensor(TaxelGridSensor):
    """Marker displacement field (or marker image) of each observed pad."""

    spec_type: ClassVar[type[SensorSpec]] = GelMarkersSpec
    spec: GelMarkersSpec

    def __init__(self, spec: SensorSpec, context: SensorContext) -> None:
        super().__init__(spec, context)
        s = self.spec
        self.side_px = image_side_px(s.image_size_px, context)
        if s.output == "image" and self.side_px % 2:
            raise ValueError(f"gel_markers needs an even image size, got {self.side_px}")
        self.markers_xy = self.cell_xy_m
        """(rows, cols, 2) rest positions (x, y) of the markers in the pad frame (m)."""
        self.last_field: NDArray[np.float32] | None = None
        """The displacement field of the last ``observe`` (whatever the output)."""
        d, gel = s.max_displacement_m, s.gel_depth_m
        self._low = np.array([-d, -d, -gel], dtype=np.float32)
        self._high = np.array([d, d, 0.0], dtype=np.float32)

    def grid_shape(self) -> tuple[int, int, int]:
        s = self.spec
        return s.marker_rows, s.marker_cols, s.samples_per_cell

    @property
    def observation_space(self) -> gym.spaces.Box:
        s, n = self.spec, len(self.spec.pads)
        if s.output == "image":
            return gym.spaces.Box(0, 255, (1, self.side_px, self.side_px // 2 * n), np.uint8)
        shape = (n, s.marker_rows, s.marker_cols, 3)
        return gym.spaces.Box(
            np.broadcast_to(self._low, shape), np.broadcast_to(self._high, shape), dtype=np.float32
        )

    def reset(self) -> None:
        super().reset()
        self.last_field = None

    def displacement_field(self, state: BackendState) -> NDArray[np.float32]:
        """(P, rows, cols, 3) float32 marker displacements (m), clipped to the bounds."""
        frame = self.contact_frame(state)
        scene = self._bound()
        s = self.spec
        out = np.zeros((len(s.pads), s.marker_rows, s.marker_cols, 3))
        if frame.finite:
            for k, pad in enumerate(s.pads):
                out[k, ..., :2] = self.in_plane_displacement_m(frame, pad)
                penetration, _ = self.penetration(scene, state, pad)
                out[k, ..., 2] = -penetration
        return np.clip(out, self._low, self._high).astype(np.float32)

    def observe(self, state: BackendState) -> NDArray[np.float32] | NDArray[np.uint8]:
        field = self.displacement_field(state)
        self.last_field = field
        if self.spec.output == "field":
            return field
        return self.marker_image(field)

    def marker_image(self, field: NDArray[np.float32]) -> NDArray[np.uint8]:
        """(1, S, S/2 x P) uint8 dots at the displaced marker positions of ``field``."""
        s = self.spec
        rows, cols = self.side_px, self.side_px // 2
        w, length = s.resolved_pad_size_m
        px, py = w / cols, length / rows
        r_max = 1.5 * s.dot_radius_m
        hx, hy = int(np.ceil(r_max / px)) + 1, int(np.ceil(r_max / py)) + 1
        oy, ox = np.mgrid[-hy : hy + 1, -hx : hx + 1]
        pads = []
        for k in range(field.shape[0]):
            image = np.zeros(rows * cols)
            centre = self.markers_xy + field[k, ..., :2].astype(np.float64)
            x, y = centre[..., 0].reshape(-1), centre[..., 1].reshape(-1)
            radius = s.dot_radius_m * (
                1.0 + 0.5 * np.abs(field[k, ..., 2].reshape(-1)) / s.gel_depth_m
            )
            # Continuous pixel coordinates of the dot centres (pixel centres at integers).
            col = (x + 0.5 * w) / px - 0.5
            row = (0.5 * length - y) / py - 0.5
            c = np.rint(col).astype(np.int64)[:, None, None] + ox
            r = np.rint(row).astype(np.int64)[:, None, None] + oy
            dist = np.hypot((c - col[:, None, None]) * px, (r - row[:, None, None]) * py)
            value = np.clip((radius[:, None, None] - dist) / min(px, py) + 0.5, 0.0, 1.0)
            ok = (c >= 0) & (c < cols) & (r >= 0) & (r < rows) & (value > 0.0)
            np.maximum.at(image, (r * cols + c)[ok], value[ok])
            pads.append(image.reshape(rows, cols))
        return np.round(np.hstack(pads) * 255.0).astype(np.uint8)[None]

"""Contact tracking shared by the gel-pad sensors with memory (``gel_markers``, ``pad_pressure``).

What is tracked. The tracker follows *material points* of the surface the sensors render
(``SceneGeometry.object_faces`` over :meth:`SceneGeometry.object_surface_vertices`: the
object's sensing surface, or the FEM mesh's boundary, whose nodes are about 2 cm apart next
to a pad of 2 x 4 cm): its vertices plus points at fixed barycentric coordinates on every
triangle (a triangular lattice of ``n`` steps per edge, with
``n = ceil(longest surface edge / tracking_spacing_m)`` fixed from the surface as first
observed after ``bind``, each lattice point stored once: vertices, points inside edges, points
inside triangles). A point moves with the vertices of its triangle, which move with the FEM
nodes, so it is the same bit of the object's surface at every step: slip shows as the point
moving in the pad frame.

Contact. A point touches a pad when, in that pad's frame (see
:class:`tactile_core.specs.TactileSensorSpec`), it lies over the sensing area
(``|x| <= width / 2``, ``|y| <= length / 2``) and within the gel band that the ``gel_depth``
image sees (``-max_penetration_m <= z <= gel_depth_m``).

Memory. When a point comes into contact with a pad, its pad-frame position is recorded (its
*anchor*); while it stays in contact its displacement is its position now minus the anchor;
when it leaves the pad's contact it is forgotten, and it starts afresh if it comes back.
:meth:`ContactTracker.reset` forgets everything. A state with a non-finite number (a blown-up
simulation) has no contact and forgets everything too.

Sharing. :func:`shared_tracker` hands out one tracker per bound scene and
:class:`TrackingGeometry`, and :meth:`ContactTracker.update` computes once per state object (the
same object again returns the cached result), so every sensor bound to one scene shares the
memory and the work. Since the memory is shared, ``reset()`` of one such sensor resets it for
all; the env resets every sensor at once, after every ``bind``.

Also here: :func:`kernel_average` (the Gaussian interpolation of point displacements to grid
positions) and :class:`CellPenetration` (mean gel penetration over the cells of a grid, rendered
by :class:`~tactile_core.sensors.tactile.TactileSensor`, the renderer of ``gel_depth``).
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from tactile_core.base.geometry import invert
from tactile_core.base.validation import require_int_range, require_range
from tactile_core.physics.backend import BackendState
from tactile_core.sensors.base import SceneGeometry
from tactile_core.sensors.gel_depth import GelPadSpec, pad_depths_m, pad_penetration
from tactile_core.sensors.tactile import TactileSensor
from tactile_core.specs import TactileSensorSpec

MAX_LATTICE_STEPS = 64
"""Upper limit of ``n`` (lattice steps per triangle edge), whatever the spacing asks."""


@dataclass(frozen=True)
class TrackedPadSpec(GelPadSpec):
    """Fields shared by the gel-pad sensors built on contact tracking."""

    tracking_spacing_m: float = 0.0015
    """Target distance between tracked material points on the object's surface (m), in
    [0.0002, 0.02]; keep it well below ``interpolation_radius_m``."""
    interpolation_radius_m: float = 0.003
    """Reach of the Gaussian kernel that carries point displacements to grid positions (m), in
    (0, 0.02]: sigma = radius / 2, and a point counts only within the radius along x and along
    y; a grid position with no contact point that close gets no displacement."""

    def __post_init__(self) -> None:
        super().__post_init__()
        require_range("tracking_spacing_m", self.tracking_spacing_m, 0.0002, 0.02)
        require_range(
            "interpolation_radius_m", self.interpolation_radius_m, 0.0, 0.02, low_inclusive=False
        )

    @property
    def tracking(self) -> TrackingGeometry:
        """The tracker parameters of this spec (sensors with equal ones share a tracker)."""
        return TrackingGeometry(
            pad_size_m=self.resolved_pad_size_m,
            gel_depth_m=self.gel_depth_m,
            max_penetration_m=self.max_penetration_m,
            spacing_m=self.tracking_spacing_m,
        )


@dataclass(frozen=True)
class TrackingGeometry:
    """What decides contact and which points are tracked."""

    pad_size_m: tuple[float, float]
    gel_depth_m: float
    max_penetration_m: float
    spacing_m: float


@dataclass(frozen=True)
class PadContact:
    """The tracked points touching one pad, in that pad's frame (m)."""

    point_ids: NDArray[np.int64]
    """(K,) ids of the material points in contact."""
    position_m: NDArray[np.float64]
    """(K, 3) where they are now."""
    anchor_m: NDArray[np.float64]
    """(K, 3) where they were when their contact began."""

    @property
    def displacement_m(self) -> NDArray[np.float64]:
        """(K, 3) position minus anchor."""
        return self.position_m - self.anchor_m

    @classmethod
    def empty(cls) -> PadContact:
        return cls(np.empty(0, np.int64), np.empty((0, 3)), np.empty((0, 3)))


@dataclass(frozen=True)
class ContactFrame:
    """The result of one :meth:`ContactTracker.update`."""

    finite: bool
    """False when the state held a non-finite number (then nothing is in contact)."""
    pads: tuple[PadContact, PadContact]
    """Left and right pad contacts."""
    nodes_in_pads: tuple[NDArray[np.float64], NDArray[np.float64]]
    """Every vertex of the tracked surface in the left and right pad frames (m)."""


class ContactTracker:
    """Tracks the object's surface material points over both pads (see the module doc)."""

    def __init__(
        self,
        faces: NDArray[np.int64],
        geometry: TrackingGeometry,
        surface_vertices: Callable[[BackendState], NDArray[np.float64]] | None = None,
    ) -> None:
        """``faces`` index the vertices that ``surface_vertices(state)`` gives (world, m);
        without it, ``state.object_vertices`` (the FEM nodes)."""
        self.faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
        self.geometry = geometry
        self._surface_vertices = surface_vertices
        self.lattice_steps: int | None = None
        """``n`` of the lattice, fixed at the first update (None until then)."""
        self._corners: NDArray[np.int64] = np.empty((0, 3), np.int64)
        self._weights: NDArray[np.float64] = np.empty((0, 3))
        self._owner: NDArray[np.int64] = np.empty(0, np.int64)
        self._anchors: list[NDArray[np.float64]] = []
        self._active: list[NDArray[np.bool_]] = []
        self._last_state: BackendState | None = None
        self._last: ContactFrame | None = None

    @property
    def n_points(self) -> int:
        """How many material points are tracked (0 before the first update)."""
        return len(self._owner)

    def reset(self) -> None:
        """Forget every contact (and the cached result)."""
        for a in self._active:
            a[:] = False
        self._last_state = None
        self._last = None

    def update(self, state: BackendState) -> ContactFrame:
        """Advance the memory to ``state`` (once per state object) and report the contacts."""
        if state is self._last_state and self._last is not None:
            return self._last
        nodes = np.asarray(state.object_vertices, dtype=np.float64)
        vertices = nodes
        if self._surface_vertices is not None:
            vertices = np.asarray(self._surface_vertices(state), dtype=np.float64)
        poses = np.asarray(state.pad_poses, dtype=np.float64)
        finite = np.isfinite(nodes).all() and np.isfinite(vertices).all()
        if not (finite and np.isfinite(poses).all()):
            self.reset()
            zeros = np.zeros_like(vertices)
            frame = ContactFrame(False, (PadContact.empty(), PadContact.empty()), (zeros, zeros))
        else:
            self._build(vertices)
            pads, in_pads = [], []
            for i in range(2):
                inv = invert(poses[i])
                local = vertices @ inv[:3, :3].T + inv[:3, 3]
                in_pads.append(local)
                pads.append(self._update_pad(i, local))
            frame = ContactFrame(True, (pads[0], pads[1]), (in_pads[0], in_pads[1]))
        self._last_state, self._last = state, frame
        return frame

    # -- internals -----------------------------------------------------------------------------

    def _update_pad(self, pad: int, vertices: NDArray[np.float64]) -> PadContact:
        g = self.geometry
        hx, hy = 0.5 * g.pad_size_m[0], 0.5 * g.pad_size_m[1]
        lo = np.array([-hx, -hy, -g.max_penetration_m])
        hi = np.array([hx, hy, g.gel_depth_m])
        # A point is a convex combination of its owner triangle's corners: if that triangle's
        # box misses the contact box, so does the point. So only candidates are computed.
        # Per axis, "some corner >= lo" and "some corner <= hi": the corners' max and min
        # compared, from six per-vertex tests packed into the bits of one integer (numpy's
        # reductions over three corners, and gathers of rows of three, are slow for the tens
        # of thousands of triangles of a sensing surface).
        bits = np.zeros(len(vertices), np.uint8)
        for k in range(3):
            bits |= (vertices[:, k] >= lo[k]).view(np.uint8) << k
            bits |= (vertices[:, k] <= hi[k]).view(np.uint8) << (k + 3)
        f0, f1, f2 = self.faces.T
        near = (bits[f0] | bits[f1] | bits[f2]) == 63
        candidates = np.flatnonzero(near[self._owner])
        corners = vertices[self._corners[candidates]]
        pos = np.einsum("mk,mkj->mj", self._weights[candidates], corners)
        ok = (pos >= lo) & (pos <= hi)
        inside = ok[:, 0] & ok[:, 1] & ok[:, 2]
        ids, pos = candidates[inside], pos[inside]
        active, anchors = self._active[pad], self._anchors[pad]
        new = ids[~active[ids]]
        now = np.zeros_like(active)
        now[ids] = True
        active[:] = now
        anchors[new] = pos[np.searchsorted(ids, new)]  # ids are sorted
        return PadContact(ids, pos, anchors[ids].copy())

    def _build(self, vertices: NDArray[np.float64]) -> None:
        if self.lattice_steps is not None:
            return
        n = _lattice_steps(vertices, self.faces, self.geometry.spacing_m)
        self._corners, self._weights, self._owner = _lattice(self.faces, n)
        self.lattice_steps = n
        m = len(self._owner)
        self._anchors = [np.zeros((m, 3)), np.zeros((m, 3))]
        self._active = [np.zeros(m, bool), np.zeros(m, bool)]


def _lattice_steps(vertices: NDArray[np.float64], faces: NDArray[np.int64], spacing: float) -> int:
    if not len(faces):
        return 1
    tri = vertices[faces]
    edges = np.linalg.norm(tri[:, [1, 2, 0]] - tri, axis=-1)
    return int(min(MAX_LATTICE_STEPS, max(1, math.ceil(float(edges.max()) / spacing - 1e-9))))


def _lattice(
    faces: NDArray[np.int64], n: int
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.int64]]:
    """Corner nodes (M, 3), barycentric weights (M, 3) and owner triangle (M,) of every lattice
    point of the surface, each point once: nodes, then edge points, then interior points."""
    corners, weights, owners = [], [], []
    if not len(faces):
        return np.empty((0, 3), np.int64), np.empty((0, 3)), np.empty(0, np.int64)
    # Nodes: owned by the first triangle that uses them.
    flat = faces.reshape(-1)
    nodes, first = np.unique(flat, return_index=True)
    corners.append(np.stack([nodes, nodes, nodes], 1))
    weights.append(np.tile([1.0, 0.0, 0.0], (len(nodes), 1)))
    owners.append(first // 3)
    if n > 1:
        # Edges (a < b), each owned by the first triangle that has it.
        pairs = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
        tri_of = np.concatenate([np.arange(len(faces))] * 3)
        pairs = np.sort(pairs, axis=1)
        uniq, idx = np.unique(pairs, axis=0, return_index=True)
        t = np.arange(1, n) / n
        corners.append(np.repeat(np.column_stack([uniq, uniq[:, :1]]), n - 1, axis=0))
        w = np.column_stack([1.0 - t, t, np.zeros_like(t)])
        weights.append(np.tile(w, (len(uniq), 1)))
        owners.append(np.repeat(tri_of[idx], n - 1))
    if n > 2:
        ij = [(i, j) for i in range(1, n) for j in range(1, n - i)]
        w = np.array([(n - i - j, i, j) for i, j in ij], dtype=np.float64) / n
        corners.append(np.repeat(faces, len(ij), axis=0))
        weights.append(np.tile(w, (len(faces), 1)))
        owners.append(np.repeat(np.arange(len(faces)), len(ij)))
    return (
        np.concatenate(corners).astype(np.int64),
        np.concatenate(weights),
        np.concatenate(owners).astype(np.int64),
    )


_TRACKERS: dict[tuple[int, TrackingGeometry], ContactTracker] = {}


def shared_tracker(scene: SceneGeometry, geometry: TrackingGeometry) -> ContactTracker:
    """The tracker of ``scene`` with ``geometry``, made on first request; it lives as long as
    the scene object does."""
    key = (id(scene), geometry)
    tracker = _TRACKERS.get(key)
    if tracker is None:
        tracker = ContactTracker(scene.object_faces, geometry, scene.object_surface_vertices)
        _TRACKERS[key] = tracker
        weakref.finalize(scene, _TRACKERS.pop, key, None)
    return tracker


def kernel_average(
    xs_m: NDArray[np.float64],
    ys_m: NDArray[np.float64],
    points_xy: NDArray[np.float64],
    values: NDArray[np.float64],
    radius_m: float,
) -> NDArray[np.float64]:
    """Gaussian-weighted mean of ``values`` (K, D) of points at ``points_xy`` (K, 2), at every
    node of the grid ``ys_m`` (R,) x ``xs_m`` (C,): sigma = radius / 2, and a point counts only
    within ``radius_m`` of the node along x and along y. Zero where no point counts. Returns
    (R, C, D). The weight is separable (x times y), so the sums are two small products."""
    out = np.zeros((len(ys_m), len(xs_m), values.shape[1]))
    if not len(points_xy):
        return out
    inv = 0.5 / (0.5 * radius_m) ** 2

    def axis_weights(grid: NDArray[np.float64], coord: NDArray[np.float64]) -> NDArray:
        d = grid[:, None] - coord[None, :]
        return np.where(np.abs(d) <= radius_m, np.exp(-inv * d * d), 0.0)

    wx = axis_weights(xs_m, points_xy[:, 0])  # (C, K)
    wy = axis_weights(ys_m, points_xy[:, 1])  # (R, K)
    total = wy @ wx.T  # (R, C)
    hit = total > 0.0
    for d in range(values.shape[1]):
        num = (wy * values[:, d]) @ wx.T
        out[..., d][hit] = num[hit] / total[hit]
    return out


def grid_axes_m(
    pad_size_m: tuple[float, float], rows: int, cols: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Pad-frame x of the columns (cols,) and y of the rows (rows,) of the cell centres of a
    grid tiling the pad (row 0 at +y, column 0 at -x)."""
    w, length = pad_size_m
    xs = -0.5 * w + (np.arange(cols) + 0.5) * w / cols
    ys = 0.5 * length - (np.arange(rows) + 0.5) * length / rows
    return xs, ys


class CellPenetration:
    """Mean gel penetration (m) over each cell of a rows x cols grid tiling a pad.

    The pad's depth image is rendered at ``k`` pixels per cell along each axis by a
    :class:`TactileSensor` (the ``gel_depth`` renderer, noise-free). Penetration, in [0,
    gel_depth_m] and averaged per cell, follows the spec's ``gel_model``: the indentation of
    the gel carrying the pad's force (``"indentation"``), or how far into the gel the nearest
    surface reaches (``"proximity"``, ``gel_depth_m x`` the proximity pixel value). ``k`` is
    ``samples_per_cell``, raised where needed so the render has at least 8 pixels a side.
    Cells follow the image convention: row 0 at the pad's +y edge, column 0 at its -x edge.
    """

    MAX_RENDER_PX: ClassVar[int] = 1024

    def __init__(
        self, spec: GelPadSpec, rows: int, cols: int, samples_per_cell: int, renderer: str
    ) -> None:
        k = max(samples_per_cell, math.ceil(8 / min(rows, cols)))
        if max(rows, cols) * k > self.MAX_RENDER_PX:
            raise ValueError(
                f"a {rows} x {cols} grid at {k} samples per cell needs a "
                f"{rows * k} x {cols * k} render; at most {self.MAX_RENDER_PX} a side"
            )
        self.rows, self.cols, self.k = rows, cols, k
        self.spec = spec
        self.gel_depth_m = spec.gel_depth_m
        self.sensor = TactileSensor(
            TactileSensorSpec(
                pad_size_m=spec.resolved_pad_size_m,
                resolution_px=(rows * k, cols * k),
                gel_depth_m=spec.gel_depth_m,
            ),
            renderer=renderer,
            max_penetration_m=spec.max_penetration_m,
        )

    def __call__(
        self, scene: SceneGeometry, state: BackendState, pad: int
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(mean penetration (m), touched fraction) per cell of pad ``pad``, each (rows, cols).

        The render is shared (per state) with every sensor that renders the same pad view."""
        depth = pad_depths_m(scene, state, (pad,), self.sensor)[0]
        image = pad_penetration(self.spec, self.sensor, depth, float(state.pad_forces_n[pad]))
        blocks = image.reshape(self.rows, self.k, self.cols, self.k)
        penetration = blocks.mean(axis=(1, 3)) * self.gel_depth_m
        touched = (blocks > 0.0).mean(axis=(1, 3))
        return penetration, touched

    def close(self) -> None:
        self.sensor.close()


def cell_centres_m(pad_size_m: tuple[float, float], rows: int, cols: int) -> NDArray[np.float64]:
    """(rows, cols, 2) pad-frame (x, y) of the cell centres of a grid tiling the pad."""
    xs, ys = grid_axes_m(pad_size_m, rows, cols)
    x, y = np.meshgrid(xs, ys)
    return np.stack([x, y], axis=-1)


def require_grid(field: str, value: int, high: int) -> int:
    """A grid dimension in [1, high], or ValueError naming ``field``."""
    return require_int_range(field, value, 1, high)

"""Structured, graded tetrahedral meshes of the box and the round cylinder for the reference.

Frame: the object's centre line is the z axis, x is the closing axis, and z = 0 is the pad
centre (the grasp height), so the object spans ``z_bottom_m <= z <= z_top_m``. The load is
symmetric about x = 0 and y = 0, so only the quarter x >= 0, y >= 0 is meshed (symmetry
conditions there); when the pad is centred on the object's mid-height only z >= 0 too.

Each mesh is a union of structured hexahedral blocks, each hexahedron cut into six
tetrahedra along its main diagonal (Kuhn): every quadrilateral face then gets the diagonal
from its lowest to its highest local corner, so neighbouring hexahedra, and blocks whose
shared faces run the same way, match. Spacing along each axis is graded
(:func:`tactile_core.physics.grading.graded_axis`, which the simulation's graded meshes use too):
about ``h_min`` at the focus lines (the pad's edges, the contacting face), growing by
:data:`GROWTH` per unit distance up to ``h_max``; each ``level`` halves ``h_min``. The cylinder's
quarter cross-section is a square core with two curved blocks around it (no degenerate
elements at the axis), and its P2 midside nodes on the mantle lie on the true circle.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from tactile_core.physics.grading import GROWTH, graded_axis

from .fem import EDGES, Mesh

_MERGE_TOLERANCE_M = 1e-9  # blocks meet on computed coordinates that agree to round-off


@dataclass(frozen=True, eq=False)
class ReferenceMesh:
    """A symmetry-reduced mesh with what the reference needs to pose the squeeze."""

    mesh: Mesh
    symmetry_z: bool
    """True when only z >= 0 is meshed (uz = 0 on z = 0); x = 0 and y = 0 always are."""
    contact_nodes: NDArray[np.int64]
    """Nodes on the face that meets the +x pad (box face x = half width, cylinder mantle)."""
    surface_x_m: float
    """Largest x of the object: where the +x pad surface first touches it (m)."""


def _kuhn_tets(shape: tuple[int, int, int]) -> NDArray[np.int64]:
    """Tetrahedra (local node indices) of a structured block of ``shape`` nodes."""
    ni, nj, nk = shape
    idx = np.arange(ni * nj * nk).reshape(shape)
    base = idx[:-1, :-1, :-1].reshape(-1)
    step = np.array([nj * nk, nk, 1])
    tets = []
    for perm in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)):
        a = base
        b = a + step[perm[0]]
        c = b + step[perm[1]]
        d = c + step[perm[2]]
        tets.append(np.column_stack([a, b, c, d]))
    return np.concatenate(tets)


def _merge_blocks(blocks: Sequence[NDArray[np.float64]]) -> tuple[NDArray, NDArray]:
    """Nodes and positively oriented P1 tetrahedra of structured blocks (each (ni, nj, nk, 3))
    merged where they meet."""
    points, tets, offset = [], [], 0
    for block in blocks:
        points.append(block.reshape(-1, 3))
        tets.append(_kuhn_tets(block.shape[:3]) + offset)
        offset += points[-1].shape[0]
    pts, tet = np.concatenate(points), np.concatenate(tets)
    # Union of coincident nodes: each point maps to the smallest index within tolerance.
    label = np.arange(len(pts))
    for i, j in cKDTree(pts).query_pairs(_MERGE_TOLERANCE_M, output_type="ndarray"):
        lo, hi = min(label[i], label[j]), max(label[i], label[j])
        label[label == hi] = lo
    keep, inverse = np.unique(label, return_inverse=True)
    nodes, tet = pts[keep], inverse[tet]
    a, b, c, d = (nodes[tet[:, i]] for i in range(4))
    vol = np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a)
    tet[vol < 0] = tet[vol < 0][:, [0, 2, 1, 3]]
    return nodes, tet


def quadratic(
    nodes_m: NDArray[np.float64],
    tets: NDArray[np.int64],
    project: Callable[[NDArray, NDArray, NDArray], NDArray] | None = None,
) -> Mesh:
    """The P2 mesh of a P1 mesh: one midside node per edge, at the midpoint, or where
    ``project(midpoints, end_a, end_b)`` puts it (to follow a curved surface)."""
    pairs = np.sort(np.concatenate([tets[:, [a, b]] for a, b in EDGES]), axis=1)
    edges, inverse = np.unique(pairs, axis=0, return_inverse=True)
    mid = 0.5 * (nodes_m[edges[:, 0]] + nodes_m[edges[:, 1]])
    if project is not None:
        mid = project(mid, nodes_m[edges[:, 0]], nodes_m[edges[:, 1]])
    midside = inverse.reshape(len(EDGES), len(tets)).T + len(nodes_m)
    return Mesh(np.vstack([nodes_m, mid]), np.column_stack([tets, midside]))


H_MIN_M = 0.0024
"""Smallest element size at level 0 (m), at the pad edges and the contacting face."""
H_MAX_M = 0.008
"""Largest element size (m), far from the pads, at every level."""
ARC_MIN_M = 0.0012
"""Cylinder: least element size along the mantle over the pad (m); there the contact edge is
smooth (the pressure falls to zero like a square root), and 0.6 mm instead changes the
compression at 2-5 N by under 0.1 %."""


def _sizes(level: int) -> tuple[float, float]:
    """(smallest, largest) element size (m) of ``level``: the smallest halves per level (the
    solution is singular at the pad's edges, and the error of the squeeze there is about
    proportional to the smallest size); the far field keeps :data:`H_MAX_M`."""
    if isinstance(level, bool) or not isinstance(level, int) or not 0 <= level <= 6:
        raise ValueError(f"level must be an int in [0, 6], got {level!r}")
    return H_MIN_M / 2.0**level, H_MAX_M


def _check_sizes(sizes_m: tuple[float, float]) -> tuple[float, float]:
    h_min, h_max = (float(v) for v in sizes_m)
    if not 1e-5 <= h_min <= h_max <= 0.1:
        raise ValueError(
            f"sizes_m must be (h_min, h_max) with 1e-5 <= h_min <= h_max <= 0.1 m, got {sizes_m!r}"
        )
    return h_min, h_max


def _z_axis(
    z_bottom_m: float, z_top_m: float, pad_half_length_m: float, h: tuple[float, float]
) -> NDArray[np.float64]:
    """Graded z nodes: fine at the pad's ends, a node at the pad centre z = 0."""
    focus = [pad_half_length_m - z_bottom_m, -pad_half_length_m - z_bottom_m]
    axis = graded_axis(z_top_m - z_bottom_m, [*focus, -z_bottom_m], h[0], h[1], GROWTH)
    axis = axis + z_bottom_m
    return axis if np.any(np.abs(axis) < 1e-12) else np.sort(np.append(axis, 0.0))


def block_mesh(
    xs_m: NDArray[np.float64], ys_m: NDArray[np.float64], zs_m: NDArray[np.float64], order: int = 2
) -> Mesh:
    """The tensor-product mesh of node coordinates ``xs_m``, ``ys_m``, ``zs_m`` (increasing,
    m), each hexahedron cut into six tetrahedra; P1 (``order`` 1) or P2."""
    if order not in (1, 2):
        raise ValueError(f"order must be 1 or 2, got {order!r}")
    for name, axis in (("xs_m", xs_m), ("ys_m", ys_m), ("zs_m", zs_m)):
        if len(axis) < 2 or (np.diff(axis) <= 0).any():
            raise ValueError(f"{name} must hold at least 2 increasing coordinates")
    block = np.stack(np.meshgrid(xs_m, ys_m, zs_m, indexing="ij"), axis=-1)
    nodes, tets = _merge_blocks([block])
    return quadratic(nodes, tets) if order == 2 else Mesh(nodes, tets)


def box_mesh(
    size_m: tuple[float, float, float],
    z_bottom_m: float,
    pad_half_size_m: tuple[float, float],
    level: int,
    order: int = 2,
    sizes_m: tuple[float, float] | None = None,
) -> ReferenceMesh:
    """The quarter (x, y >= 0; z >= 0 too when ``z_bottom_m`` is minus half the height) of a
    box ``size_m`` (m), bottom at ``z_bottom_m`` below the pad centre, graded towards the pad
    edges (``pad_half_size_m``: half width along y, half length along z) and the face x = sx/2."""
    sx, sy, sz = size_m
    h = _sizes(level) if sizes_m is None else _check_sizes(sizes_m)
    z_top = z_bottom_m + sz
    symmetric = abs(z_top + z_bottom_m) < 1e-9
    xs = graded_axis(sx / 2, [sx / 2], *h, GROWTH)
    ys = graded_axis(sy / 2, [pad_half_size_m[0]], *h, GROWTH)
    if symmetric:
        zs = graded_axis(z_top, [pad_half_size_m[1]], *h, GROWTH)
    else:
        zs = _z_axis(z_bottom_m, z_top, pad_half_size_m[1], h)
    mesh = block_mesh(xs, ys, zs, order)
    on_face = np.flatnonzero(np.abs(mesh.nodes_m[:, 0] - sx / 2) < 1e-9)
    return ReferenceMesh(mesh, symmetric, on_face, sx / 2)


def cylinder_mesh(
    radius_m: float,
    height_m: float,
    z_bottom_m: float,
    pad_half_size_m: tuple[float, float],
    level: int,
    order: int = 2,
    sizes_m: tuple[float, float] | None = None,
    arc_min_m: float = ARC_MIN_M,
) -> ReferenceMesh:
    """The quarter of a vertical round cylinder (axis z), bottom at ``z_bottom_m``: square
    core of side 0.5 R plus two curved blocks, graded along the mantle (fine over the angles
    the pad can reach, a node line at the pad edge y = pad half width), radially towards the
    mantle and along z towards the pad ends (elements along the mantle over the pad: the
    smallest size, but at least ``arc_min_m``, default :data:`ARC_MIN_M`)."""
    r = radius_m
    h = _sizes(level) if sizes_m is None else _check_sizes(sizes_m)
    z_top = z_bottom_m + height_m
    symmetric = abs(z_top + z_bottom_m) < 1e-9
    if symmetric:
        zs = graded_axis(z_top, [pad_half_size_m[1]], *h, GROWTH)
    else:
        zs = _z_axis(z_bottom_m, z_top, pad_half_size_m[1], h)
    core = 0.5 * r
    # Along the mantle of the east block (arc length from the contact line): fine up to the
    # pad edge, growing beyond it up to 45 degrees.
    edge_angle = math.asin(min(pad_half_size_m[0] / r, 1.0))
    h_arc = min(max(h[0], arc_min_m), h[1])
    arc = graded_axis(r * math.pi / 4, [(0.0, r * edge_angle, h_arc), r * edge_angle], *h, GROWTH)
    t_east = arc / arc[-1]
    n_north = max(2, math.ceil(r * math.pi / 4 / h[1]))
    t_north = np.linspace(0.0, 1.0, n_north + 1)
    s = graded_axis(1.0, [1.0], h[0] / (r - core), h[1] / (r - core), GROWTH)

    def ring(t: NDArray, swap: bool) -> NDArray:
        theta = t * math.pi / 4
        inner = np.stack([np.full_like(t, core), core * t], axis=-1)
        outer = r * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
        xy = (1 - s[:, None, None]) * inner[None] + s[:, None, None] * outer[None]  # (s, t, 2)
        if swap:
            xy = xy[..., ::-1]
        return _extrude(xy, zs)

    cx, cy = core * t_north, core * t_east
    core_xy = np.stack(np.meshgrid(cx, cy, indexing="ij"), axis=-1)
    blocks = [_extrude(core_xy, zs), ring(t_east, False), ring(t_north, True)]
    nodes, tets = _merge_blocks(blocks)

    def onto_mantle(mid: NDArray, a: NDArray, b: NDArray) -> NDArray:
        ra, rb = np.hypot(a[:, 0], a[:, 1]), np.hypot(b[:, 0], b[:, 1])
        both = (np.abs(ra - r) < 1e-9) & (np.abs(rb - r) < 1e-9)
        out = mid.copy()
        rm = np.hypot(mid[both, 0], mid[both, 1])
        out[both, :2] *= (r / rm)[:, None]
        return out

    mesh = quadratic(nodes, tets, onto_mantle) if order == 2 else Mesh(nodes, tets)
    rad = np.hypot(mesh.nodes_m[:, 0], mesh.nodes_m[:, 1])
    return ReferenceMesh(mesh, symmetric, np.flatnonzero(np.abs(rad - r) < 1e-9), r)


def _extrude(xy: NDArray[np.float64], zs: NDArray[np.float64]) -> NDArray[np.float64]:
    """A structured block (ni, nj, nk, 3) from a grid of (ni, nj, 2) points and z nodes."""
    ni, nj, _ = xy.shape
    out = np.empty((ni, nj, len(zs), 3))
    out[..., :2] = xy[:, :, None, :]
    out[..., 2] = zs[None, None, :]
    return out


# Swapping corners 1 and 2 turns a mirrored tetrahedron right side out; its midsides follow.
_FLIP = {4: [0, 2, 1, 3], 10: [0, 2, 1, 3, 6, 5, 4, 7, 9, 8]}


def mirrored(mesh: Mesh, axis: int) -> Mesh:
    """``mesh`` united with its mirror image in the plane ``axis`` = 0 (nodes on the plane
    shared): the exact mirror-symmetric full mesh of a symmetry-reduced one."""
    if axis not in (0, 1, 2):
        raise ValueError(f"axis must be 0, 1 or 2, got {axis!r}")
    x = mesh.nodes_m
    on_plane = np.abs(x[:, axis]) < _MERGE_TOLERANCE_M
    if (x[~on_plane, axis] < 0).any():
        raise ValueError(f"mesh must lie on the positive side of the plane axis {axis} = 0")
    image = np.flatnonzero(~on_plane)
    index = np.arange(len(x))
    index[image] = len(x) + np.arange(len(image))
    reflected = x[image].copy()
    reflected[:, axis] *= -1.0
    tets = index[mesh.tets][:, _FLIP[mesh.tets.shape[1]]]
    return Mesh(np.vstack([x, reflected]), np.vstack([mesh.tets, tets]))

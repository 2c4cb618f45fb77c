"""Sensing surfaces: the fine triangle surface of an object that sensors render.

The simulation meshes an object coarsely (about 100 nodes: the catalogue cylinder is a
12-sided prism, the box a 3 x 3 grid per face), which is what keeps the physics fast; a touch
image rendered from that mesh shows its facets. A :class:`SensingSurface` is a second, fine
surface of the same object, made from its true shape at ``ObjectSpec.sensing_resolution_m``:

- box: each face a grid of squares no longer than the resolution on a side;
- cylinder: a round side (its vertices on the circle, a multiple of four around, so the
  width along x and y is exact) and round caps, at that spacing;
- ``shape="mesh"``: the file's or generator's closed surface as :func:`~tactile_core.meshing.
  object_surface` scales it, each edge longer than the resolution split at its middle
  (conforming splits, so it stays closed), stretched onto the tetrahedral mesh's bounding
  box (the mesher offsets the boundary along its normals by up to a millimetre, and the
  engines collide with that boundary).

Each fine vertex is embedded in the object's rest tetrahedral mesh: it stores the four node
indices of one tetrahedron and its four barycentric weights (summing to 1), so
``vertices = sum_k weights[:, k] * nodes[:, k]`` follows the simulation every step, with no
engine involved. Where the fine surface lies outside the coarse mesh (a round arc bulges past
the prism's chords, by up to ``r (1 - cos(pi / n))``), the weights of the nearest tetrahedron
are extrapolated (a few slightly negative ones); the tetrahedron is the one, among those whose
centroids are nearest, with the largest smallest weight (the point is inside it, or least far
outside). The rest positions are reproduced to :data:`REST_TOLERANCE_M`, checked when built.

``sensing_resolution_m=None`` gives the tetrahedral mesh's own boundary (vertex i is node i,
``faces`` are ``TetMesh.surface_faces``): the rendering before sensing surfaces, bit for bit.

:func:`sensing_surface` gives the env, the sensors and tests one shared, read-only surface per
geometry (as :func:`~tactile_core.meshing.object_mesh` does for the tetrahedral mesh). Only
sensors use it: physics (volume, compression, faults) reads the nodes.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse
from numpy.typing import NDArray
from scipy.spatial import Delaunay, cKDTree

from tactile_core.meshing import TetMesh, _disk_points, geometry_key, object_mesh, object_surface
from tactile_core.sensing.render import kernels
from tactile_core.specs import ObjectSpec

REST_TOLERANCE_M = 1e-9
"""Largest allowed distance (m) between a fine vertex and its embedding at rest."""
MAX_SENSING_FACES = 1_000_000
"""A sensing surface may have at most this many triangles (a camera frame of that many takes
about half a second with the numpy renderer); a finer resolution is refused with the count it
would give and the least resolution that fits."""
EMBED_CANDIDATES = 16
"""Tetrahedra (nearest centroids first) tried for each fine vertex."""
SENSING_CACHE_SIZE = 64
"""Shared surfaces :func:`sensing_surface` keeps (least recently used dropped first)."""
_EMBED_CHUNK = 20_000  # fine vertices embedded at a time: bounds the candidate arrays' memory
_MAX_SPLIT_ROUNDS = 30  # edge halvings; 2 m down to 0.5 mm takes 12


@dataclass(frozen=True, eq=False)
class SensingSurface:
    """A triangle surface whose vertices follow an object's tetrahedral nodes."""

    nodes: NDArray[np.int64]
    """(V, 4) node indices (rows of ``TetMesh.vertices``) of the tetrahedron carrying each
    vertex (for the tetrahedral boundary itself: node i four times, weights 1, 0, 0, 0)."""
    weights: NDArray[np.float64]
    """(V, 4) barycentric weights of each vertex in its tetrahedron, each row summing to 1
    (slightly negative ones where the vertex lies outside the coarse mesh)."""
    faces: NDArray[np.int64]
    """(F, 3) vertex indices, counter-clockwise seen from outside (outward normals)."""
    rest_vertices_m: NDArray[np.float64]
    """(V, 3) the vertices at rest (m, object frame): the true shape it was built from."""
    resolution_m: float | None
    """The ``sensing_resolution_m`` it was built at; None: the tetrahedral mesh's boundary."""
    _matrix: Any = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # The weights as a sparse (V, N) matrix: one product per frame, several times faster
        # than gathering the (V, 4, 3) corner positions.
        if self.follows_nodes:
            object.__setattr__(self, "_matrix", None)
            return
        rows = np.repeat(np.arange(len(self.nodes)), 4)
        n = int(self.nodes.max()) + 1 if self.nodes.size else 0
        shape = (len(self.nodes), n)
        matrix = scipy.sparse.csr_array((self.weights.ravel(), (rows, self.nodes.ravel())), shape)
        object.__setattr__(self, "_matrix", matrix)

    @property
    def matrix(self) -> Any:
        """The (V, N) scipy CSR matrix of the weights: ``vertices = matrix @ nodes`` (None
        with :attr:`follows_nodes`). Shared; do not change it."""
        return self._matrix

    @property
    def follows_nodes(self) -> bool:
        """True for the tetrahedral mesh's own boundary: vertex i is node i."""
        return self.resolution_m is None

    def vertices(self, object_vertices: NDArray[np.float64]) -> NDArray[np.float64]:
        """(V, 3) positions of the vertices for deformed nodes ``object_vertices`` (N, 3)
        (m, any frame: the map is affine). With :attr:`follows_nodes`, the nodes as given."""
        if self.follows_nodes:
            return object_vertices
        v = np.asarray(object_vertices, dtype=np.float64)
        if len(v) < self._matrix.shape[1]:
            raise ValueError(
                f"object_vertices has {len(v)} rows; this surface needs at least "
                f"{self._matrix.shape[1]} (the object's tetrahedral nodes)"
            )
        # scipy's sparse product, entry for entry (the same sums), without its ~0.1 ms of
        # per-call dispatch.
        m = self._matrix
        return kernels.csr_matvecs(
            m.indptr, m.indices, m.data, np.ascontiguousarray(v[: m.shape[1]])
        )

    def face_normals(self, vertices: NDArray[np.float64]) -> NDArray[np.float64]:
        """(F, 3) outward unit normals of the faces for ``vertices`` (from :meth:`vertices`);
        zero for a degenerate face."""
        a, b, c = (vertices[self.faces[:, i]] for i in range(3))
        n = np.cross(b - a, c - a)
        length = np.linalg.norm(n, axis=1, keepdims=True)
        return np.divide(n, length, out=np.zeros_like(n), where=length > 0)

    @property
    def max_extrapolation(self) -> float:
        """How far outside its tetrahedron the furthest vertex lies, as minus its most
        negative weight (0 when every vertex is inside the coarse mesh)."""
        return float(max(0.0, -self.weights.min())) if len(self.weights) else 0.0


_SHARED: OrderedDict[tuple[Any, ...], tuple[TetMesh, SensingSurface]] = OrderedDict()


def sensing_surface(spec: ObjectSpec, mesh: TetMesh | None = None) -> SensingSurface:
    """The sensing surface of ``spec`` embedded in ``mesh`` (default and usual: the shared
    :func:`~tactile_core.meshing.object_mesh`, whose nodes backends report).

    For the shared mesh it is one object per geometry in this process (specs that differ only
    in mass, material or colour share it), with read-only arrays; another mesh gets a surface
    of its own, not cached. ``ValueError`` when the resolution would give more than
    :data:`MAX_SENSING_FACES` triangles."""
    shared = object_mesh(spec)
    if mesh is not None and mesh is not shared:
        return build_sensing_surface(spec, mesh)
    key = (geometry_key(spec), spec.sensing_resolution_m)
    hit = _SHARED.get(key)
    # The mesh is compared too: a cleared or evicted mesh cache may remesh the object.
    if hit is not None and hit[0] is shared:
        _SHARED.move_to_end(key)
        return hit[1]
    surface = build_sensing_surface(spec, shared)
    for array in (surface.nodes, surface.weights, surface.faces, surface.rest_vertices_m):
        array.setflags(write=False)  # shared: a consumer that writes would move everyone's
    _SHARED[key] = (shared, surface)
    while len(_SHARED) > SENSING_CACHE_SIZE:
        _SHARED.popitem(last=False)
    return surface


def build_sensing_surface(spec: ObjectSpec, mesh: TetMesh) -> SensingSurface:
    """A new sensing surface of ``spec`` at ``spec.sensing_resolution_m``, embedded in
    ``mesh`` (the object's rest tetrahedral mesh, object frame); not cached."""
    h = spec.sensing_resolution_m
    if h is None:
        n = len(mesh.vertices)
        nodes = np.repeat(np.arange(n, dtype=np.int64)[:, None], 4, axis=1)
        weights = np.tile(np.array([1.0, 0.0, 0.0, 0.0]), (n, 1))
        # The mesh's own arrays: its surface faces are the faces, node for vertex.
        return SensingSurface(nodes, weights, mesh.surface_faces, mesh.vertices, None)
    points, faces = true_surface(spec, mesh, h)
    nodes, weights = embed_points(mesh, points)
    rest = np.einsum("vk,vkj->vj", weights, mesh.vertices[nodes])
    error = float(np.abs(rest - points).max()) if len(points) else 0.0
    if not error <= REST_TOLERANCE_M:  # also catches NaN from a degenerate tetrahedron
        raise RuntimeError(
            f"sensing surface of object {spec.name!r}: the embedding misses the rest shape by "
            f"{error:.3g} m (limit {REST_TOLERANCE_M:g} m); a degenerate tetrahedron?"
        )
    return SensingSurface(nodes, weights, faces, points, float(h))


def true_surface(
    spec: ObjectSpec, mesh: TetMesh, resolution_m: float
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """(V, 3) vertices (m, object frame) and (F, 3) outward faces of the object's true shape
    at edge length ``resolution_m``: see the module docstring. ``mesh`` places a
    ``shape="mesh"`` surface (stretched onto its bounding box)."""
    sx, sy, sz = spec.resolved_size_m
    if spec.shape == "box":
        estimate = 2.0 * 2.0 * (sx * sy + sx * sz + sy * sz) / resolution_m**2
        _check_face_count(spec, estimate, resolution_m)
        return _box_surface((sx, sy, sz), resolution_m)
    if spec.shape == "cylinder":
        r = sx / 2.0
        estimate = 2.0 * (2.0 * math.pi * r * sz + 2.0 * math.pi * r * r) / resolution_m**2
        _check_face_count(spec, estimate, resolution_m)
        return _cylinder_surface(r, sz, resolution_m)
    surface = object_surface(spec)
    # Split edges end up between h / 2 and h long: at least this many triangles (an
    # equilateral one of edge h covers 0.433 h^2), fewer than four times as many.
    _check_face_count(spec, surface.area / (0.433 * resolution_m**2), resolution_m)
    vertices = np.asarray(surface.vertices, dtype=np.float64)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    mlo, mhi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    # Onto the tetrahedral mesh's bounding box, axis by axis: the mesher's envelope lies up to
    # a millimetre outside the file's surface, and the engines collide with the envelope. A
    # surface only centred in it would sit that far inside where the pads first touch, so
    # touch would start late and the baseline squeeze harder (it broke the capsule on
    # PyBullet); stretched, the extremes where pads touch coincide.
    vertices = mlo + (vertices - lo) * ((mhi - mlo) / (hi - lo))
    return split_long_edges(vertices, np.asarray(surface.faces, dtype=np.int64), resolution_m)


def _check_face_count(spec: ObjectSpec, estimate: float, resolution_m: float) -> None:
    if estimate > MAX_SENSING_FACES:
        least = resolution_m * math.sqrt(estimate / MAX_SENSING_FACES)
        raise ValueError(
            f"sensing_resolution_m={resolution_m:g} m gives object {spec.name!r} about "
            f"{estimate:.3g} triangles, more than {MAX_SENSING_FACES}; use at least "
            f"{least:.2g} m (or None for the tetrahedral mesh's surface)"
        )


# -- shapes ------------------------------------------------------------------------------


def _box_surface(
    size_m: tuple[float, float, float], h: float
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    # One coordinate array per axis, shared by the faces: points on a shared edge are then the
    # same numbers on both faces and merge exactly.
    coords = [np.linspace(-size_m[0] / 2, size_m[0] / 2, max(1, math.ceil(size_m[0] / h)) + 1)]
    coords.append(np.linspace(-size_m[1] / 2, size_m[1] / 2, max(1, math.ceil(size_m[1] / h)) + 1))
    coords.append(np.linspace(0.0, size_m[2], max(1, math.ceil(size_m[2] / h)) + 1))
    points, faces, offset = [], [], 0
    for k in range(3):
        a, b = (k + 1) % 3, (k + 2) % 3  # e_a x e_b = e_k
        for side, (u, v) in ((-1, (a, b)), (0, (b, a))):  # the +e_k face, then the -e_k face
            cu, cv = coords[u], coords[v]
            grid = np.zeros((len(cu), len(cv), 3))
            grid[..., u], grid[..., v] = np.meshgrid(cu, cv, indexing="ij")
            grid[..., k] = coords[k][side]
            points.append(grid.reshape(-1, 3))
            faces.append(_grid_faces(len(cu) - 1, len(cv) - 1) + offset)
            offset += grid.shape[0] * grid.shape[1]
    return _merged(np.vstack(points), np.vstack(faces))


def _grid_faces(nu: int, nv: int) -> NDArray[np.int64]:
    """Two triangles per cell of an (nu + 1) x (nv + 1) point grid (index i * (nv + 1) + j),
    counter-clockwise in the (u, v) plane."""
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = (i * (nv + 1) + j).ravel()
    b, c, d = a + nv + 1, a + nv + 2, a + 1
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).astype(np.int64)


def _merged(
    points: NDArray[np.float64], faces: NDArray[np.int64]
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    unique, inverse = np.unique(points, axis=0, return_inverse=True)
    return unique, inverse.reshape(-1)[faces]


def _cylinder_surface(
    radius: float, height: float, h: float
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    # The caps are the meshing module's disk points (rings at most h apart); their outer ring
    # has a multiple of four points from angle 0 (on the x and y axes) and is shared with the
    # side, whose rings repeat it at every height.
    disk = _disk_points(radius, h)
    m = len(disk)
    n = 4 * max(2, math.ceil(2 * math.pi * radius / h / 4))  # _disk_points' outer ring
    ring = disk[m - n :]
    cap = Delaunay(disk).simplices.astype(np.int64)
    p = disk[cap]
    ccw = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (p[:, 2, 0] - p[:, 0, 0]) * (
        p[:, 1, 1] - p[:, 0, 1]
    ) > 0
    cap[~ccw] = cap[~ccw][:, [0, 2, 1]]
    layers = max(1, math.ceil(height / h))
    zs = np.linspace(0.0, height, layers + 1)
    points = [np.column_stack([disk, np.zeros(m)]), np.column_stack([disk, np.full(m, height)])]
    points += [np.column_stack([ring, np.full(n, z)]) for z in zs[1:-1]]

    def ring_index(layer: NDArray[np.int64], i: NDArray[np.int64]) -> NDArray[np.int64]:
        i = i % n
        inner = 2 * m + (layer - 1) * n + i
        return np.where(layer == 0, m - n + i, np.where(layer == layers, 2 * m - n + i, inner))

    layer, i = (g.ravel() for g in np.meshgrid(np.arange(layers), np.arange(n), indexing="ij"))
    a, b = ring_index(layer, i), ring_index(layer, i + 1)
    c, d = ring_index(layer + 1, i + 1), ring_index(layer + 1, i)
    # Angle then height: tangent x z points outward.
    side = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    faces = [cap[:, [0, 2, 1]], cap + m, side]  # the bottom cap faces down
    return np.vstack(points), np.vstack(faces).astype(np.int64)


def split_long_edges(
    vertices: NDArray[np.float64], faces: NDArray[np.int64], max_edge_m: float
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Split every edge longer than ``max_edge_m`` at its middle, and again, until none is;
    a triangle with 1, 2 or 3 split edges becomes 2, 3 or 4 (orientation kept). Both
    triangles of an edge split it at the same new vertex, so a closed surface stays closed."""
    v = np.array(vertices, dtype=np.float64)
    f = np.array(faces, dtype=np.int64).reshape(-1, 3)
    for _ in range(_MAX_SPLIT_ROUNDS):
        edges = np.sort(f[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
        unique, inverse = np.unique(edges, axis=0, return_inverse=True)
        long = np.linalg.norm(v[unique[:, 0]] - v[unique[:, 1]], axis=1) > max_edge_m
        if not long.any():
            break
        middle = np.full(len(unique), -1, dtype=np.int64)
        middle[long] = len(v) + np.arange(int(long.sum()))
        v = np.vstack([v, 0.5 * (v[unique[long, 0]] + v[unique[long, 1]])])
        f = _split_faces(f, middle[inverse.reshape(-1, 3)], v)
    return v, f


def _split_faces(
    f: NDArray[np.int64], mid: NDArray[np.int64], v: NDArray[np.float64]
) -> NDArray[np.int64]:
    """Faces (a, b, c) with ``mid[:, k]`` the new vertex on edge (k, k + 1), or -1."""
    split = mid >= 0
    count = split.sum(axis=1)
    out = [f[count == 0]]

    def rotated(rows: NDArray[np.bool_], first: NDArray[np.int64]) -> tuple[NDArray, NDArray]:
        order = (first[:, None] + np.arange(3)) % 3
        return np.take_along_axis(f[rows], order, 1), np.take_along_axis(mid[rows], order, 1)

    one = count == 1  # rotate the split edge to (a, b)
    if one.any():
        t, m = rotated(one, np.argmax(split[one], axis=1))
        a, b, c, m0 = t[:, 0], t[:, 1], t[:, 2], m[:, 0]
        out += [np.stack([a, m0, c], 1), np.stack([m0, b, c], 1)]
    two = count == 2  # rotate the whole edge to (c, a): (a, b) and (b, c) are split
    if two.any():
        t, m = rotated(two, (np.argmin(split[two], axis=1) + 1) % 3)
        a, b, c, m0, m1 = t[:, 0], t[:, 1], t[:, 2], m[:, 0], m[:, 1]
        out.append(np.stack([m0, b, m1], 1))
        # The quad (a, m0, m1, c) is cut along its shorter diagonal.
        via_a = np.linalg.norm(v[a] - v[m1], axis=1) <= np.linalg.norm(v[m0] - v[c], axis=1)
        out += [
            np.where(via_a[:, None], np.stack([a, m0, m1], 1), np.stack([a, m0, c], 1)),
            np.where(via_a[:, None], np.stack([a, m1, c], 1), np.stack([m0, m1, c], 1)),
        ]
    three = count == 3
    if three.any():
        a, b, c = f[three].T
        m0, m1, m2 = mid[three].T
        out += [np.stack(t, 1) for t in ((a, m0, m2), (m0, b, m1), (m2, m1, c), (m0, m1, m2))]
    return np.vstack(out).astype(np.int64)


# -- embedding ----------------------------------------------------------------------------


def embed_points(
    mesh: TetMesh, points: NDArray[np.float64]
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """(P, 4) node indices and (P, 4) barycentric weights of ``points`` (P, 3) in the rest
    mesh: for each point, of the :data:`EMBED_CANDIDATES` tetrahedra with the nearest
    centroids, the one with the largest smallest weight (containing the point if any does,
    else the one it lies least far outside, whose weights are then extrapolated)."""
    corners = mesh.vertices[mesh.tets]  # (M, 4, 3)
    origin = corners[:, 0]
    # Columns are the edges from corner 0: lambda = inverse @ (p - origin) gives weights 1-3.
    inverse = np.linalg.inv(np.transpose(corners[:, 1:] - origin[:, None], (0, 2, 1)))
    k = min(EMBED_CANDIDATES, len(mesh.tets))
    tree = cKDTree(corners.mean(axis=1))
    nodes = np.empty((len(points), 4), dtype=np.int64)
    weights = np.empty((len(points), 4))
    for start in range(0, len(points), _EMBED_CHUNK):
        p = points[start : start + _EMBED_CHUNK]
        _, candidates = tree.query(p, k=k)
        candidates = np.asarray(candidates, dtype=np.int64).reshape(len(p), k)
        lam = np.einsum("pkij,pkj->pki", inverse[candidates], p[:, None] - origin[candidates])
        w = np.concatenate([1.0 - lam.sum(axis=2, keepdims=True), lam], axis=2)
        best = np.argmax(w.min(axis=2), axis=1)
        rows = np.arange(len(p))
        nodes[start : start + len(p)] = mesh.tets[candidates[rows, best]]
        weights[start : start + len(p)] = w[rows, best]
    return nodes, weights

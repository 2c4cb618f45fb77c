"""Tetrahedral meshes of deformable objects, built from an :class:`ObjectSpec`.

Cylinders and boxes are meshed by extruding a 2-D triangulation of their cross-section into
layers of prisms, each cut into three tetrahedra by a global vertex-order rule (so neighbouring
prisms share their diagonals and the mesh is conforming, with no slivers). A watertight triangle
mesh is meshed by a constrained Delaunay fill: its vertices plus interior grid points, keeping the
tetrahedra whose centroids are inside.

The node order is the contract with the backends: a backend reports the deformed positions of
``TetMesh.vertices`` in this order, and the core renders ``surface_faces`` over them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from numpy.typing import NDArray
from scipy.spatial import Delaunay

from .specs import ObjectSpec


@dataclass(frozen=True, eq=False)
class TetMesh:
    """Nodes, tetrahedra and the outward-oriented boundary triangles, in the object frame."""

    vertices: NDArray[np.float64]
    """(N, 3) node positions (m), object frame (bottom-centre origin, z up)."""
    tets: NDArray[np.int64]
    """(M, 4) node indices, each tetrahedron positively oriented."""
    surface_faces: NDArray[np.int64]
    """(F, 3) node indices of the boundary triangles, counter-clockwise seen from outside."""

    @property
    def surface_vertex_indices(self) -> NDArray[np.int64]:
        """Indices of the nodes that lie on the boundary."""
        return np.unique(self.surface_faces)

    def tet_volumes(self, vertices: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Signed volumes (m^3) of every tetrahedron, at rest or for given node positions."""
        v = self.vertices if vertices is None else vertices
        a, b, c, d = (v[self.tets[:, i]] for i in range(4))
        return np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) / 6.0

    def volume(self, vertices: NDArray[np.float64] | None = None) -> float:
        return float(self.tet_volumes(vertices).sum())

    def edges(self) -> NDArray[np.int64]:
        """(E, 2) unique node pairs joined by a tetrahedron edge, sorted per row."""
        pairs = np.stack([self.tets[:, [0, 0, 0, 1, 1, 2]], self.tets[:, [1, 2, 3, 2, 3, 3]]], -1)
        pairs = np.sort(pairs.reshape(-1, 2), axis=1)
        return np.unique(pairs, axis=0)

    def surface_mesh(self, vertices: NDArray[np.float64] | None = None) -> trimesh.Trimesh:
        """The boundary as a trimesh (all nodes kept, so indices match ``vertices``)."""
        v = self.vertices if vertices is None else vertices
        return trimesh.Trimesh(v, self.surface_faces, process=False, validate=False)


def tetrahedralize(spec: ObjectSpec) -> TetMesh:
    """Mesh the object's volume at ``spec.mesh_resolution_m``."""
    sx, sy, sz = spec.size_m
    h = spec.mesh_resolution_m
    layers = max(2, math.ceil(sz / h))
    if spec.shape == "box":
        nx, ny = max(2, math.ceil(sx / h)), max(2, math.ceil(sy / h))
        xs, ys = np.linspace(-sx / 2, sx / 2, nx + 1), np.linspace(-sy / 2, sy / 2, ny + 1)
        points = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
        return _extrude(points, _grid_triangles(nx, ny), sz, layers)
    if spec.shape == "cylinder":
        points = _disk_points(sx / 2, h)
        return _extrude(points, Delaunay(points).simplices, sz, layers)
    assert spec.mesh_file is not None  # guaranteed by ObjectSpec
    return tetrahedralize_mesh(load_scaled_mesh(spec.mesh_file, spec.size_m), h)


def load_scaled_mesh(path: str | Path, size_m: tuple[float, float, float]) -> trimesh.Trimesh:
    """Load a watertight mesh and scale/translate it to the bounding box ``size_m`` with the
    bottom-centre at the origin."""
    mesh = trimesh.load(str(path), force="mesh")
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"mesh_file {str(path)!r} holds no triangle mesh")
    if not mesh.is_watertight:
        raise ValueError(f"mesh_file {str(path)!r} is not watertight; it cannot bound a volume")
    lo, hi = mesh.bounds
    scale = np.asarray(size_m) / (hi - lo)
    vertices = (mesh.vertices - [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]]) * scale
    return trimesh.Trimesh(vertices, mesh.faces, process=True)


def tetrahedralize_mesh(mesh: trimesh.Trimesh, resolution_m: float) -> TetMesh:
    """Fill a watertight mesh with tetrahedra: Delaunay of its vertices plus interior grid
    points, keeping well-shaped tetrahedra whose centroids are inside."""
    lo, hi = mesh.bounds
    axes = [np.arange(lo[i] + resolution_m / 2, hi[i], resolution_m) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    if len(grid):
        # Keep interior points away from the surface so they do not make slivers with it.
        inside = mesh.contains(grid)
        dist = np.abs(trimesh.proximity.signed_distance(mesh, grid)) if inside.any() else None
        grid = grid[inside][dist[inside] > 0.3 * resolution_m] if dist is not None else grid[:0]
    points = np.vstack([mesh.vertices, grid])
    # A micrometre-scale jitter (fixed seed) breaks the exact co-planarity of mesh vertices,
    # which would otherwise give zero-volume tetrahedra.
    points = points + np.random.default_rng(0).normal(scale=1e-4 * resolution_m, size=points.shape)
    tets = Delaunay(points).simplices
    centroids = points[tets].mean(axis=1)
    # Flat tetrahedra on the hull have centroids on the surface itself: keep those too.
    depth = trimesh.proximity.signed_distance(mesh, centroids)  # > 0 inside
    tets = tets[depth > -0.02 * resolution_m]
    # Keep the flat tetrahedra that Delaunay makes on a curved hull: dropping them would open
    # holes in the boundary. Only exactly degenerate ones go.
    return _finish(points, tets, min_volume_fraction=0.0)


def _grid_triangles(nx: int, ny: int) -> NDArray[np.int64]:
    def idx(i: int, j: int) -> int:
        return i * (ny + 1) + j

    tris = []
    for i in range(nx):
        for j in range(ny):
            a, b, c, d = idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)
            tris += [(a, b, c), (a, c, d)]
    return np.asarray(tris, dtype=np.int64)


def _disk_points(radius: float, h: float) -> NDArray[np.float64]:
    rings = max(1, math.ceil(radius / h))
    points = [np.zeros((1, 2))]
    for k in range(1, rings + 1):
        r = radius * k / rings
        # A multiple of 4 puts outer vertices on the x and y axes: the width is exact.
        n = 4 * max(2, math.ceil(2 * math.pi * r / h / 4))
        # Offset alternate inner rings by half a segment: better-shaped triangles.
        theta = (np.arange(n) + 0.5 * ((rings - k) % 2)) * 2 * math.pi / n
        points.append(np.stack([r * np.cos(theta), r * np.sin(theta)], -1))
    return np.vstack(points)


def _extrude(
    points2d: NDArray[np.float64], tris: NDArray[np.int64], height: float, layers: int
) -> TetMesh:
    n = len(points2d)
    zs = np.linspace(0.0, height, layers + 1)
    vertices = np.vstack([np.column_stack([points2d, np.full(n, z)]) for z in zs])
    tets = []
    for tri in np.sort(tris, axis=1):
        a, b, c = (int(v) for v in tri)
        for k in range(layers):
            lo, up = k * n, (k + 1) * n
            # Diagonal rule: each quad face is cut from its lower-index bottom vertex to the
            # higher-index top vertex, the same choice on both sides of the face.
            tets += [
                (a + lo, b + lo, c + lo, c + up),
                (a + lo, b + lo, b + up, c + up),
                (a + lo, a + up, b + up, c + up),
            ]
    return _finish(vertices, np.asarray(tets, dtype=np.int64))


def _finish(
    vertices: NDArray[np.float64], tets: NDArray[np.int64], min_volume_fraction: float = 1e-3
) -> TetMesh:
    vertices = np.asarray(vertices, dtype=np.float64)
    tets = np.asarray(tets, dtype=np.int64)
    vol = _signed_volumes(vertices, tets)
    tets[vol < 0] = tets[vol < 0][:, [0, 2, 1, 3]]
    vol = np.abs(vol)
    tets = tets[vol > min_volume_fraction * vol.mean()]
    # Drop nodes that no tetrahedron uses (possible after the Delaunay filter).
    used, inverse = np.unique(tets, return_inverse=True)
    vertices, tets = vertices[used], inverse.reshape(-1, 4)
    return TetMesh(vertices, tets, _boundary_faces(tets))


def _signed_volumes(v: NDArray[np.float64], tets: NDArray[np.int64]) -> NDArray[np.float64]:
    a, b, c, d = (v[tets[:, i]] for i in range(4))
    return np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) / 6.0


def _boundary_faces(tets: NDArray[np.int64]) -> NDArray[np.int64]:
    # Faces of a positively oriented tet (a, b, c, d), each counter-clockwise from outside.
    faces = tets[:, [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]].reshape(-1, 3)
    key = np.sort(faces, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return faces[counts[inverse.ravel()] == 1]


def write_vtk(mesh: TetMesh, path: str | Path, transform_scale: float = 1.0) -> Path:
    """Write a legacy ASCII VTK unstructured grid of tetrahedra (the format PyBullet reads)."""
    path = Path(path)
    lines = [
        "# vtk DataFile Version 2.0",
        "tetrahedral mesh",
        "ASCII",
        "DATASET UNSTRUCTURED_GRID",
        f"POINTS {len(mesh.vertices)} double",
    ]
    lines += [f"{x:.9g} {y:.9g} {z:.9g}" for x, y, z in mesh.vertices * transform_scale]
    lines.append(f"CELLS {len(mesh.tets)} {5 * len(mesh.tets)}")
    lines += [f"4 {a} {b} {c} {d}" for a, b, c, d in mesh.tets]
    lines.append(f"CELL_TYPES {len(mesh.tets)}")
    lines += ["10"] * len(mesh.tets)
    path.write_text("\n".join(lines) + "\n")
    return path

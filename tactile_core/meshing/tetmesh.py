"""The tetrahedral mesh type and the helpers that finish, orient and write one."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
import trimesh
from numpy.typing import NDArray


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
        tets = np.ascontiguousarray(self.tets, dtype=np.int64)
        return _tet_volumes(np.ascontiguousarray(v, dtype=np.float64), tets)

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


def save_tet_mesh(path: str | Path, mesh: TetMesh) -> Path:
    """Write ``mesh`` as the cache does (``.npz``: ``vertices`` float64, ``tets`` int64)."""
    path = Path(path)
    with open(path, "wb") as f:
        np.savez(f, vertices=mesh.vertices, tets=mesh.tets)
    return path


@numba.njit(cache=True, error_model="numpy", nogil=True)
def _tet_volumes(v, tets):
    """``(b - a) x (c - a) . (d - a) / 6`` per tetrahedron, term for term as ``np.cross`` and
    ``np.einsum("ij,ij->i", ...)`` computed it here (numpy 2, x86-64), the dot product summed
    as ``(x0 g0 + x2 g2) + x1 g1``. Compiled because the env judges every step's volume and
    numpy's per-call cost was most of it at a few hundred tetrahedra."""
    out = np.empty(tets.shape[0])
    for t in range(tets.shape[0]):
        a, b, c, d = tets[t, 0], tets[t, 1], tets[t, 2], tets[t, 3]
        e0, e1, e2 = v[b, 0] - v[a, 0], v[b, 1] - v[a, 1], v[b, 2] - v[a, 2]
        f0, f1, f2 = v[c, 0] - v[a, 0], v[c, 1] - v[a, 1], v[c, 2] - v[a, 2]
        g0, g1, g2 = v[d, 0] - v[a, 0], v[d, 1] - v[a, 1], v[d, 2] - v[a, 2]
        x0 = e1 * f2 - e2 * f1
        x1 = e2 * f0 - e0 * f2
        x2 = e0 * f1 - e1 * f0
        out[t] = (x0 * g0 + x2 * g2 + x1 * g1) / 6.0
    return out

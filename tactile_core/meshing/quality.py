"""Quality measures of a tetrahedral mesh against the closed surface it was made from, and
the limits a ``shape="mesh"`` object's mesh must meet."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import trimesh
from numpy.typing import NDArray

from tactile_core.meshing.tetmesh import TetMesh


@dataclass(frozen=True)
class QualityLimits:
    """What a tetrahedral mesh of a ``shape="mesh"`` object must satisfy, else ``ValueError``."""

    node_tolerance: float = 0.25
    """Node count within ``node_budget * (1 +- node_tolerance)``."""
    volume_error: float = 0.03
    """|volume / input volume - 1| at most this."""
    area_error: float = 0.03
    """|boundary area / input area - 1| at most this."""
    raw_volume_error: float = 0.15
    """Before the boundary offset: a larger loss means parts thinner than the target edge
    length vanished, or the surface intersects itself (overlaps count twice in its volume)."""
    min_dihedral_deg: float = 5.0
    """No tetrahedron with a dihedral angle below this (a sliver: stiff, tiny time steps)."""


QUALITY_LIMITS = QualityLimits()


@dataclass(frozen=True)
class MeshQuality:
    """Measures of a tetrahedral mesh against the closed surface it was made from."""

    nodes: int
    tets: int
    surface_nodes: int
    volume_error: float
    """Signed relative volume error (mesh / input - 1)."""
    area_error: float
    """Signed relative boundary-area error (mesh / input - 1)."""
    surface_deviation_m: float
    """Two-sided distance between the boundary and the input surface (vertices, edge midpoints
    and face centroids of each, projected on the other), m: an estimate of the Hausdorff
    distance."""
    min_dihedral_deg: float
    max_dihedral_deg: float
    inverted: int
    """Tetrahedra of non-positive volume."""
    open_edges: int
    """Boundary edges on one boundary triangle only (holes)."""
    nonmanifold_edges: int
    """Boundary edges on more than two boundary triangles."""

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def dihedral_angles_deg(vertices: NDArray[np.float64], tets: NDArray[np.int64]) -> NDArray:
    """(M, 6) interior dihedral angles (degrees) of every tetrahedron, one per edge."""
    p = vertices[tets]
    normals = []
    for i in range(4):
        a, b, c = p[:, [j for j in range(4) if j != i]].transpose(1, 0, 2)
        n = np.cross(b - a, c - a)
        # Outward: away from the vertex opposite the face.
        n *= np.sign(np.einsum("ij,ij->i", n, a - p[:, i]))[:, None]
        normals.append(n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300))
    angles = [
        np.pi - np.arccos(np.clip(np.einsum("ij,ij->i", normals[i], normals[j]), -1.0, 1.0))
        for i in range(4)
        for j in range(i + 1, 4)
    ]
    return np.degrees(np.stack(angles, axis=1))


def mesh_quality(
    mesh: TetMesh, reference: trimesh.Trimesh, *, deviation: bool = True
) -> MeshQuality:
    """Measure ``mesh`` against the closed surface ``reference`` it was made from (the
    surface deviation is NaN with ``deviation=False``: it costs the most)."""
    vol = mesh.tet_volumes()
    faces = mesh.surface_faces
    edges = np.sort(faces[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    boundary = mesh.surface_mesh()
    dihedral = dihedral_angles_deg(mesh.vertices, mesh.tets)
    return MeshQuality(
        nodes=len(mesh.vertices),
        tets=len(mesh.tets),
        surface_nodes=len(mesh.surface_vertex_indices),
        volume_error=float(vol.sum() / reference.volume - 1.0),
        area_error=float(boundary.area / reference.area - 1.0),
        surface_deviation_m=_two_sided_distance(boundary, reference) if deviation else math.nan,
        min_dihedral_deg=float(dihedral.min()),
        max_dihedral_deg=float(dihedral.max()),
        inverted=int((vol <= 0).sum()),
        open_edges=int((counts == 1).sum()),
        nonmanifold_edges=int((counts > 2).sum()),
    )


def _probe_points(mesh: trimesh.Trimesh) -> NDArray[np.float64]:
    v = np.asarray(mesh.vertices)
    corners = v[np.unique(mesh.faces)]  # not the interior nodes of a boundary mesh
    return np.vstack([corners, v[mesh.edges_unique].mean(axis=1), mesh.triangles_center])


def _two_sided_distance(a: trimesh.Trimesh, b: trimesh.Trimesh) -> float:
    d_ab = trimesh.proximity.closest_point(b, _probe_points(a))[1]
    d_ba = trimesh.proximity.closest_point(a, _probe_points(b))[1]
    return float(max(d_ab.max(), d_ba.max()))


def _problems(
    mesh: TetMesh, surface: trimesh.Trimesh, budget: int, limits: QualityLimits
) -> list[str]:
    """What keeps ``mesh`` from :data:`QUALITY_LIMITS` (empty: nothing)."""
    q = mesh_quality(mesh, surface, deviation=False)
    problems = []
    if abs(q.nodes / budget - 1.0) > limits.node_tolerance:
        problems.append(
            f"{q.nodes} nodes, outside node_budget={budget} +-{100 * limits.node_tolerance:g}%"
        )
    if abs(q.volume_error) > limits.volume_error:
        problems.append(
            f"volume off by {100 * q.volume_error:+.1f}% (limit +-{100 * limits.volume_error:g}%)"
        )
    if abs(q.area_error) > limits.area_error:
        problems.append(
            f"surface area off by {100 * q.area_error:+.1f}% (limit +-{100 * limits.area_error:g}%)"
        )
    if q.open_edges or q.nonmanifold_edges:
        problems.append(
            f"boundary not watertight: {q.open_edges} open and {q.nonmanifold_edges} "
            "non-manifold edges"
        )
    if q.inverted:
        problems.append(f"{q.inverted} inverted tetrahedra")
    if q.min_dihedral_deg < limits.min_dihedral_deg:
        problems.append(
            f"a sliver tetrahedron (dihedral angle {q.min_dihedral_deg:.2g} deg, limit "
            f">= {limits.min_dihedral_deg:g} deg)"
        )
    return problems

"""Boxes and cylinders: a 2-D triangulation of the cross-section extruded into layers of
prisms, each cut into three tetrahedra by a global vertex-order rule (so neighbouring prisms
share their diagonals and the mesh is conforming, with no slivers)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import Delaunay

from tactile_core.meshing.tetmesh import TetMesh, _finish
from tactile_core.physics import grading
from tactile_core.specs import ObjectSpec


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
    points2d: NDArray[np.float64], tris: NDArray[np.int64], zs: NDArray[np.float64]
) -> TetMesh:
    """Prisms of the 2-D triangles between consecutive heights ``zs``, three tets each."""
    n, layers = len(points2d), len(zs) - 1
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


def extruded_mesh(spec: ObjectSpec) -> TetMesh:
    """A box's or cylinder's tetrahedral mesh: extruded at ``spec.mesh_resolution_m``, or
    graded under the pads (:mod:`tactile_core.physics.grading`) when ``spec.contact_resolution_m``
    is set."""
    sx, sy, sz = spec.resolved_size_m
    h, fine, patch = spec.mesh_resolution_m, spec.contact_resolution_m, spec.contact_patch_m
    uniform_zs = np.linspace(0.0, sz, max(2, math.ceil(sz / h)) + 1)
    if spec.shape == "box":
        if fine is None:
            xs, ys = (np.linspace(-e / 2, e / 2, max(2, math.ceil(e / h)) + 1) for e in (sx, sy))
            zs = uniform_zs
        else:
            xs, ys, zs = grading.box_axes((sx, sy, sz), fine, h, patch)
        points = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
        return _extrude(points, _grid_triangles(len(xs) - 1, len(ys) - 1), zs)
    if fine is None:
        points, zs = _disk_points(sx / 2, h), uniform_zs
    else:
        points, zs = grading.cylinder_axes(sx / 2, sz, fine, h, patch)
    return _extrude(points, Delaunay(points).simplices, zs)

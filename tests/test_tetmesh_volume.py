"""TetMesh's signed tetrahedron volumes: the compiled loop against numpy's cross and dot."""

from __future__ import annotations

import numpy as np
import pytest

from tactile_core import get_object
from tactile_core.meshing import object_mesh
from tactile_core.meshing.tetmesh import TetMesh


def numpy_tet_volumes(v: np.ndarray, tets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(the same sums in the kernel's order, np.einsum's own result)."""
    a, b, c, d = (v[tets[:, i]] for i in range(4))
    x, g = np.cross(b - a, c - a), d - a
    ordered = (x[:, 0] * g[:, 0] + x[:, 2] * g[:, 2] + x[:, 1] * g[:, 1]) / 6.0
    return ordered, np.einsum("ij,ij->i", x, g) / 6.0


@pytest.mark.parametrize("scale", [1e-3, 1.0, 1e3])
def test_tet_volumes_are_the_cross_and_dot_products(scale: float) -> None:
    rng = np.random.default_rng(4)
    v = rng.normal(0.0, scale, (500, 3))
    tets = rng.integers(0, 500, (3000, 4))
    mesh = TetMesh(v, tets, np.zeros((0, 3), np.int64))
    got = mesh.tet_volumes()
    ordered, einsum = numpy_tet_volumes(v, tets)
    assert got.tobytes() == ordered.tobytes()
    np.testing.assert_allclose(got, einsum, rtol=1e-12, atol=1e-15 * scale**3)
    moved = v + rng.normal(0.0, 0.1 * scale, v.shape)  # the vertices argument, not the rest
    assert mesh.tet_volumes(moved).tobytes() == numpy_tet_volumes(moved, tets)[0].tobytes()


def test_a_catalogue_mesh_has_positive_tets_and_its_shape_volume() -> None:
    mesh = object_mesh(get_object("box"))
    volumes = mesh.tet_volumes()
    assert (volumes > 0).all()
    assert mesh.volume() == pytest.approx(float(mesh.surface_mesh().volume), rel=1e-9)
    flipped = TetMesh(mesh.vertices, mesh.tets[:, [1, 0, 2, 3]], mesh.surface_faces)
    assert flipped.volume() == pytest.approx(-mesh.volume(), rel=1e-12)

"""FEM deformable objects: an :class:`ObjectSpec` becomes a PyBullet Neo-Hookean soft body.

The core's shared mesh of the object (:func:`~tactile_core.meshing.object_mesh`) and its node
order are the contract with the renderer, so this module writes exactly that mesh to a ``.vtk``
file, loads it, and checks (once per load) where PyBullet put every node, mapping a renumbered
node back. PyBullet 3.2.7 keeps the VTK order, but the check costs one comparison (a
nearest-neighbour query when it fails) and protects the contract against another engine build.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from tactile_core.base.scratch import scratch_dir
from tactile_core.meshing import TetMesh, object_mesh, write_vtk
from tactile_core.specs import ObjectSpec

COLLISION_MARGIN_M = 0.001
"""Soft-body collision margin (m). Nodes rest this far above the floor; smaller margins let
rigid pads tunnel into the mesh at 1 ms steps, larger ones leave a visible air gap."""

_VTK_FILES: dict[str, Path] = {}
"""``.vtk`` file of each shared mesh written so far, by a digest of its nodes and tets."""


def _mesh_key(mesh: TetMesh) -> str:
    # The file holds exactly the shared mesh: key it by what it holds, so a mesh rebuilt
    # after the core's cache dropped it never reuses a stale file.
    h = hashlib.sha1(np.ascontiguousarray(mesh.vertices).tobytes())
    h.update(np.ascontiguousarray(mesh.tets).tobytes())
    return h.hexdigest()[:16]


def mesh_and_vtk(spec: ObjectSpec) -> tuple[TetMesh, Path]:
    """The object's shared tetrahedral mesh and a ``.vtk`` file of it, written once."""
    mesh = object_mesh(spec)
    key = _mesh_key(mesh)
    path = _VTK_FILES.get(key)
    if path is None or not path.is_file():
        path = write_vtk(mesh, scratch_dir("tactile_pybullet_vtk_") / f"{spec.name}_{key}.vtk")
        _VTK_FILES[key] = path
    return mesh, path


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence C-level prints on file descriptor 1 (loadSoftBody prints node counts)."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        # No real descriptor (e.g. a captured stream): nothing to redirect.
        yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), fd)
        yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


@dataclass
class SoftObject:
    """A loaded soft body and what is needed to report its nodes in TetMesh order."""

    body_id: int
    mesh: TetMesh
    order: NDArray[np.int64] | None
    """PyBullet node index of each TetMesh node, or None when the orders agree."""

    def nodes(self, client: int) -> NDArray[np.float64]:
        """(N, 3) world node positions in TetMesh order (may hold NaN after a blow-up)."""
        _, verts = p.getMeshData(
            self.body_id, -1, flags=p.MESH_DATA_SIMULATION_MESH, physicsClientId=client
        )
        arr = np.asarray(verts, dtype=np.float64).reshape(-1, 3)
        if len(arr) != len(self.mesh.vertices):
            # A corrupted body would make the core's faces index out of range: report NaN
            # nodes so that the core's blow-up check ends the episode cleanly.
            return np.full((len(self.mesh.vertices), 3), np.nan)
        return arr if self.order is None else arr[self.order]


def rest_pose(spec_position: tuple[float, float, float], yaw: float) -> NDArray[np.float64]:
    """Object-to-world transform for a bottom-centre position and yaw, lifted by the margin."""
    m = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    m[:2, :2] = [[c, -s], [s, c]]
    m[:3, 3] = np.asarray(spec_position, dtype=float) + [0.0, 0.0, COLLISION_MARGIN_M]
    return m


def load_soft_object(
    spec: ObjectSpec,
    position_m: tuple[float, float, float],
    yaw_rad: float,
    client: int,
    modulus_factor: float = 1.0,
) -> SoftObject:
    """Load ``spec`` as a Neo-Hookean FEM body resting (margin included) at the given pose,
    its Lame parameters those of the spec's modulus times ``modulus_factor``."""
    mesh, vtk = mesh_and_vtk(spec)
    pose = rest_pose(position_m, yaw_rad)
    quat = p.getQuaternionFromEuler([0.0, 0.0, yaw_rad])
    mat = spec.material
    try:
        with quiet_stdout():
            body = p.loadSoftBody(
                str(vtk),
                basePosition=pose[:3, 3].tolist(),
                baseOrientation=quat,
                scale=1.0,
                mass=spec.mass_kg,
                collisionMargin=COLLISION_MARGIN_M,
                useMassSpring=0,
                useBendingSprings=0,
                useNeoHookean=1,
                NeoHookeanMu=modulus_factor * mat.lame_mu_pa,
                NeoHookeanLambda=modulus_factor * mat.lame_lambda_pa,
                NeoHookeanDamping=mat.damping,
                frictionCoeff=mat.friction,
                useFaceContact=1,
                useSelfCollision=0,
                physicsClientId=client,
            )
    except p.error as err:
        raise RuntimeError(
            f"PyBullet could not load object {spec.name!r} from {vtk}: {err}"
        ) from err
    if body < 0:
        raise RuntimeError(f"PyBullet could not load object {spec.name!r} from {vtk}")
    expected = mesh.vertices @ pose[:3, :3].T + pose[:3, 3]
    obj = SoftObject(body, mesh, None)
    raw = obj.nodes(client)
    if not np.allclose(raw, expected, atol=1e-7):
        obj.order = _match_nodes(raw, expected, spec.name)
    return obj


def _match_nodes(
    raw: NDArray[np.float64], expected: NDArray[np.float64], name: str
) -> NDArray[np.int64]:
    """Permutation ``order`` with ``raw[order] == expected`` (one-to-one, else an error)."""
    dist, order = cKDTree(raw).query(expected)
    if dist.max() > 1e-6 or len(np.unique(order)) != len(order):
        raise RuntimeError(
            f"PyBullet's nodes of {name!r} do not match the tetrahedral mesh "
            f"(largest mismatch {dist.max():.3g} m); cannot report them in TetMesh order"
        )
    return order.astype(np.int64)

"""Engine-free pad scenes for gel-sensor tests: an object mesh given straight in the left pad's
frame (its pose the identity), the right pad far away, and the pad forces set by hand."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import trimesh
from numpy.typing import ArrayLike

import tactile_core as tc
from tactile_core.physics.backend import BackendState
from tactile_core.sensors import SceneGeometry

FAR = np.eye(4)
FAR[:3, 3] = (1.0, 0.0, 0.0)  # a pad pose far from every object: no contact


def pad_scene(mesh: trimesh.Trimesh) -> SceneGeometry:
    """A scene whose object surface is ``mesh`` (no robot visuals)."""
    return SceneGeometry(
        object=tc.get_object("box"),
        object_faces=np.asarray(mesh.faces, dtype=np.int64),
        robot_vertices_local=np.zeros((0, 3)),
        robot_faces=np.zeros((0, 3), dtype=np.int64),
        robot_vertex_links=np.zeros(0, dtype=np.int64),
        link_names=(),
    )


def pad_state(
    mesh: trimesh.Trimesh | ArrayLike,
    left: np.ndarray | None = None,
    right: np.ndarray = FAR,
    pad_forces_n: Sequence[float] = (0.0, 0.0),
) -> BackendState:
    """The object at ``mesh``'s vertices (or at the (N, 3) vertices given), the left pad at
    ``left`` (default the identity)."""
    vertices = mesh.vertices if isinstance(mesh, trimesh.Trimesh) else mesh
    return BackendState(
        time_s=0.0,
        tcp_pose=np.eye(4),
        finger_positions_m=np.zeros(2),
        finger_velocities_mps=np.zeros(2),
        pad_gap_m=0.0,
        pad_forces_n=np.asarray(pad_forces_n, dtype=np.float64),
        pad_poses=np.stack([np.eye(4) if left is None else left, right]),
        link_poses=np.eye(4)[None],
        object_vertices=np.asarray(vertices, dtype=np.float64),
        object_com=np.zeros(3),
    )

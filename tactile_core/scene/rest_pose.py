"""Where an object rests, decided before any engine runs.

A ``shape="mesh"`` object is scaled to its ``size_m`` in the file's orientation,
then, with ``rest_pose="stable"`` (the default), turned onto its most stable face: the face of
its convex hull nearest the centre of mass (uniform density), i.e. the pose of least potential
energy, from which it cannot topple further. Among faces equally near (within
:data:`STABLE_TIE_TOLERANCE`), the one needing the smallest tilt from the file's orientation
wins. The tilt is the smallest rotation that puts that face down; a quarter turn about z then
puts the narrower horizontal extent along x, the closing axis. ``rest_pose="as_given"`` keeps
the file's orientation. Boxes and cylinders are built upright on their flat base, which is
their rest pose. Either way the object's bounding box is centred under the gripper (x = y = 0)
with its bottom on the floor. :func:`rest_object` gives the spec in that pose: for a turned
mesh, a copy whose ``mesh_file`` holds the turned mesh and whose ``size_m`` is the turned
bounding box, so the core's tetrahedral mesh and every backend's body are already in the rest
pose and backends need nothing.
"""

from __future__ import annotations

import functools
import hashlib
import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import trimesh
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

from tactile_core.base.atomic import atomic_write
from tactile_core.base.geometry import transform_points
from tactile_core.base.scratch import scratch_dir
from tactile_core.meshing.surface import note_derived_surface, object_surface
from tactile_core.specs import ObjectSpec

__all__ = [
    "STABLE_TIE_TOLERANCE",
    "rest_object",
    "rest_size_m",
    "rest_transform",
    "stable_rest_transform",
]

STABLE_TIE_TOLERANCE = 1e-3
"""Hull faces whose distance to the centre of mass is within this fraction of the least one
count as equally stable."""


def _tilt_onto(normal: NDArray[np.float64]) -> NDArray[np.float64]:
    """The smallest rotation taking the unit vector ``normal`` to -z (3x3)."""
    down = np.array([0.0, 0.0, -1.0])
    axis = np.cross(normal, down)
    s, c = float(np.linalg.norm(axis)), float(np.dot(normal, down))
    if s < 1e-12:
        # Already down, or straight up: a half turn about x.
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = axis / s
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + s * kx + (1.0 - c) * (kx @ kx)


def _supports(points: NDArray[np.float64], com: NDArray[np.float64]) -> bool:
    """Whether the centre of mass lies over the support polygon of ``points`` (already turned
    to rest, lowest points on the floor)."""
    z0 = points[:, 2].min()
    base = points[points[:, 2] <= z0 + 1e-7 * max(1.0, float(np.ptp(points)))][:, :2]
    if len(base) < 3:
        return False
    try:
        hull = ConvexHull(base)
    except QhullError:  # degenerate (collinear) support: an edge, not a face
        return False
    return bool((hull.equations[:, :2] @ com[:2] + hull.equations[:, 2] <= 1e-9).all())


def stable_rest_transform(mesh: trimesh.Trimesh) -> NDArray[np.float64]:
    """The 4x4 transform that puts a watertight ``mesh`` on its most stable face (see the
    module docstring), narrower horizontal extent along x, bounding box bottom-centred at the
    origin."""
    com = np.asarray(mesh.center_mass, dtype=np.float64)
    hull = mesh.convex_hull
    normals = np.asarray(hull.face_normals, dtype=np.float64)
    offsets = np.einsum("ij,ij->i", normals, hull.triangles[:, 0]) - normals @ com
    # One candidate per plane (coplanar hull triangles share it).
    _, first = np.unique(np.round(normals, 6), axis=0, return_index=True)
    normals, offsets = normals[first], offsets[first]
    least = float(offsets.min())
    candidates = []
    for n, d in zip(normals, offsets, strict=True):
        if d > least * (1.0 + STABLE_TIE_TOLERANCE) + 1e-12:
            continue
        rot = _tilt_onto(n / np.linalg.norm(n))
        angle = math.acos(float(np.clip(-n[2] / np.linalg.norm(n), -1.0, 1.0)))
        candidates.append((d > least, round(angle, 9), tuple(np.round(n, 6)), rot))
    # The nearest face always carries the centre of mass; a tied one must be checked.
    candidates.sort(key=lambda c: c[:3])
    vertices = np.asarray(hull.vertices, dtype=np.float64)
    rot = candidates[0][3]
    for _, _, _, r in sorted(candidates, key=lambda c: c[1:3]):
        if _supports(vertices @ r.T, r @ com):
            rot = r
            break
    turned = vertices @ rot.T
    ext = np.ptp(turned, axis=0)
    if ext[0] > ext[1] * (1.0 + 1e-9):
        quarter = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        rot = quarter @ rot
    return _bottom_centred(rot, np.asarray(mesh.vertices, dtype=np.float64))


def _bottom_centred(rot: NDArray[np.float64], vertices: NDArray[np.float64]) -> NDArray:
    m = np.eye(4)
    m[:3, :3] = rot
    turned = vertices @ rot.T
    lo, hi = turned.min(axis=0), turned.max(axis=0)
    m[:3, 3] = -np.array([(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, lo[2]])
    return m


@functools.lru_cache(maxsize=256)
def rest_transform(obj: ObjectSpec) -> NDArray[np.float64]:
    """The transform from the object as meshed from its spec (file orientation scaled to
    ``size_m``, bottom-centre origin) to its rest pose; the identity for boxes, cylinders and
    ``rest_pose="as_given"``. The returned array is read-only (it is cached)."""
    if obj.shape != "mesh" or obj.rest_pose == "as_given":
        out = np.eye(4)
    else:
        out = stable_rest_transform(object_surface(obj))
        if np.allclose(out, np.eye(4), atol=1e-12):
            out = np.eye(4)
    out.setflags(write=False)
    return out


@functools.lru_cache(maxsize=256)
def rest_object(obj: ObjectSpec) -> ObjectSpec:
    """The spec of ``obj`` in its rest pose: ``obj`` itself when that is the pose it is
    meshed in, else a copy (same name, ``rest_pose="as_given"``) whose ``mesh_file`` is the
    turned mesh and ``size_m`` its bounding box. ``mesh_resolution_m`` is capped at the
    smallest new extent."""
    transform = rest_transform(obj)
    if np.array_equal(transform, np.eye(4)):
        return obj
    mesh = object_surface(obj)  # a file's or a generator's surface, scaled
    turned = trimesh.Trimesh(transform_points(transform, mesh.vertices), mesh.faces)
    source = Path(obj.mesh_file).read_bytes() if obj.mesh_file is not None else b""
    key = hashlib.sha1(
        repr((obj.name, str(obj.mesh_file), obj.mesh_generator, obj.size_m)).encode()
        + source
        + transform.tobytes()
    ).hexdigest()[:16]
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", obj.name)
    path = scratch_dir("tactile_rest_pose_") / f"{stem}_{key}.ply"
    if not path.is_file():
        with atomic_write(path, unique=True) as fh:  # concurrent workers may race here
            turned.export(file_obj=fh, file_type="ply")
    note_derived_surface(path, obj)
    # The file as read back (float32 vertices) fixes size_m, so meshing it scales by 1.
    read = trimesh.load(str(path), force="mesh")
    lo, hi = read.bounds
    size = tuple(float(v) for v in hi - lo)
    return replace(
        obj,
        mesh_file=str(path),
        mesh_generator=None,
        size_m=size,  # type: ignore[arg-type]
        rest_pose="as_given",
        mesh_resolution_m=min(obj.mesh_resolution_m, min(size)),
    )


def rest_size_m(obj: ObjectSpec) -> tuple[float, float, float]:
    """Bounding box (x, y, z) of the object in its rest pose (m)."""
    size = rest_object(obj).size_m
    if size is None:  # rest_object always sets it; this narrows the type
        raise ValueError(f"object {obj.name!r}: rest_object gave no size_m")
    return size

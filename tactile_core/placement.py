"""Where an object rests and where the gripper can take it, decided before any engine runs.

Rest pose. A ``shape="mesh"`` object is scaled to its ``size_m`` in the file's orientation,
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

Reach. :class:`GraspLimits` reads from the robot's URDF (through :mod:`tactile_core.urdf`, the
one reader) how far the finger and pad geometry reaches below the TCP (engine-free, fingers
open) and decides the grasp height and whether an object can be grasped at all
(:meth:`GraspLimits.refusal`): at the grasp height the pads must press deep enough on its side,
with the fingertips clear of the floor (an object can be too low for that) and the palm clear
of its top (too tall, for a palm close to the TCP), and it must be narrower than the open
stroke.
"""

from __future__ import annotations

import functools
import hashlib
import math
import re
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import trimesh
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

from .atomic import atomic_write
from .geometry import transform_points
from .meshing import object_surface
from .specs import ObjectSpec, RobotSpec
from .urdf import (
    finger_link_names,
    link_geometry_points,
    robot_file,
    tcp_link,
    urdf_link_names,
    urdf_link_poses,
)

FLOOR_CLEARANCE_M = 0.003
"""Least height of the open fingertips above the floor at the grasp pose (m)."""
PALM_CLEARANCE_M = 0.005
"""Least gap between the palm's underside and the object's top at the grasp pose (m)."""
MIN_GRIP_DEPTH_M = 0.005
"""The TCP (the pads' centre) must be at least this far below the object's top (m), so that
more than half of each pad's length presses on the object."""
WIDTH_MARGIN_M = 0.005
"""The object's width along the closing axis must be at most the stroke minus this (m), so
that the open pads pass its sides on the way down."""
STABLE_TIE_TOLERANCE = 1e-3
"""Hull faces whose distance to the centre of mass is within this fraction of the least one
count as equally stable."""


# -- rest pose -------------------------------------------------------------------------------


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


_REST_DIR: Path | None = None


def _rest_dir() -> Path:
    global _REST_DIR
    if _REST_DIR is None or not _REST_DIR.is_dir():
        _REST_DIR = Path(tempfile.mkdtemp(prefix="tactile_rest_pose_"))
    return _REST_DIR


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
    path = _rest_dir() / f"{stem}_{key}.ply"
    if not path.is_file():
        with atomic_write(path, unique=True) as fh:  # concurrent workers may race here
            turned.export(file_obj=fh, file_type="ply")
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


# -- reach -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class GripperReach:
    """How far the open gripper's fingers reach below its TCP, read from its URDF (m)."""

    finger_reach_m: float
    """Depth below the TCP of the lowest point of the finger and pad geometry."""
    pad_reach_m: float
    """Depth below the TCP of the lowest point of the pad geometry (the pads' lower edge)."""


@functools.lru_cache(maxsize=32)
def gripper_reach(robot: RobotSpec) -> GripperReach:
    """The finger and pad reach below the TCP, from the collision geometry (the visual where a
    link has none) of the finger links and pad links, fingers open (joints at 0)."""
    tcp = tcp_link(robot)
    file = robot_file(robot)
    links = urdf_link_names(file)
    if tcp not in links:
        raise ValueError(f"robot {robot.name!r}: TCP link {tcp!r} is not in {str(file)!r}")
    poses = urdf_link_poses(file)
    to_tcp = np.linalg.inv(poses[tcp])

    def lowest(names: tuple[str, ...]) -> float:
        depth = -math.inf
        for name in names:
            if name not in links:
                continue
            pose = to_tcp @ poses[name]
            for origin, points in link_geometry_points(file, name):
                if len(points):
                    world = transform_points(pose @ origin, points)
                    depth = max(depth, float(-world[:, 2].min()))
        if depth == -math.inf:
            raise ValueError(
                f"robot {robot.name!r}: no geometry found on links {list(names)} of "
                f"{str(file)!r}, so the finger reach below the TCP is unknown"
            )
        return depth

    fingers = finger_link_names(robot)
    return GripperReach(
        finger_reach_m=lowest(fingers), pad_reach_m=lowest(tuple(robot.gripper.pad_links))
    )


@dataclass(frozen=True)
class GraspLimits:
    """What one robot can grasp, and where: built by :meth:`for_robot` from its specs and URDF.

    The grasp height (TCP z of the aligned pose) is the object's mid-height, raised where
    needed so that the fingertips clear the floor by ``floor_clearance_m`` and so that the
    palm's underside clears the object's top by ``palm_clearance_m``. At that height the TCP
    (the pads' centre) must lie ``min_grip_depth_m`` or more below the object's top. An object
    is refused when the floor bound breaks that (too low: below :attr:`min_height_m`), when
    the palm bound does (too tall: above :attr:`max_height_m`, which only a palm closer than
    ``palm_clearance_m + min_grip_depth_m`` above the TCP makes finite), or when its width
    along the closing axis exceeds ``stroke_m - width_margin_m`` (too wide). Objects are taken
    in their rest pose (:func:`rest_object`).
    """

    robot: str
    finger_reach_m: float
    palm_height_m: float
    stroke_m: float
    floor_clearance_m: float = FLOOR_CLEARANCE_M
    palm_clearance_m: float = PALM_CLEARANCE_M
    min_grip_depth_m: float = MIN_GRIP_DEPTH_M
    width_margin_m: float = WIDTH_MARGIN_M

    @classmethod
    def for_robot(cls, robot: RobotSpec) -> GraspLimits:
        reach = gripper_reach(robot)
        return cls(
            robot=robot.name,
            finger_reach_m=reach.finger_reach_m,
            palm_height_m=robot.gripper.palm_height_m,
            stroke_m=robot.gripper.stroke_m,
        )

    @property
    def min_height_m(self) -> float:
        """Lowest object the pads hold with the fingertips clear of the floor (m)."""
        return self.finger_reach_m + self.floor_clearance_m + self.min_grip_depth_m

    @property
    def max_height_m(self) -> float:
        """Tallest object the pads grip deep enough with the palm clear of its top (m): an
        object taller than ``2 (palm_height_m - palm_clearance_m)`` has the TCP raised to
        ``palm_height_m - palm_clearance_m`` below its top, which must be at least
        ``min_grip_depth_m``; unlimited (inf) when it is."""
        slack = self.palm_height_m - self.palm_clearance_m
        return math.inf if slack >= self.min_grip_depth_m else 2.0 * slack

    @property
    def max_width_m(self) -> float:
        """Widest object (along the closing axis) the open pads pass (m)."""
        return self.stroke_m - self.width_margin_m

    def grasp_height_m(self, obj: ObjectSpec) -> float:
        """TCP height of the aligned pose over ``obj`` in its rest pose (m)."""
        h = rest_size_m(obj)[2]
        floor_bound = self.finger_reach_m + self.floor_clearance_m
        palm_bound = h + self.palm_clearance_m - self.palm_height_m
        return max(h / 2.0, floor_bound, palm_bound)

    def refusal(self, obj: ObjectSpec) -> str | None:
        """Why the robot cannot grasp ``obj`` (with the numbers), or None if it can."""
        width, _, height = rest_size_m(obj)
        pose = "" if obj.shape != "mesh" else f" in its rest pose ({obj.rest_pose})"
        who = f"object {obj.name!r} is too {{}} for robot {self.robot!r}: "
        if height < self.min_height_m:
            return who.format("low") + (
                f"its height size_m.z{pose} is {height:.4g} m, below the minimum "
                f"{self.min_height_m:.4g} m: the fingertips reach {self.finger_reach_m:.4g} m "
                f"below the TCP and must stay {self.floor_clearance_m:.4g} m above the floor, "
                f"and the TCP (the pads' centre) must be {self.min_grip_depth_m:.4g} m or more "
                "below the object's top"
            )
        if height > self.max_height_m:
            return who.format("tall") + (
                f"its height size_m.z{pose} is {height:.4g} m, above the maximum "
                f"{self.max_height_m:.4g} m: with the palm's underside (palm_height_m "
                f"{self.palm_height_m:.4g} m above the TCP) {self.palm_clearance_m:.4g} m "
                f"above its top, the TCP is only "
                f"{self.palm_height_m - self.palm_clearance_m:.4g} m below the top, less than "
                f"the {self.min_grip_depth_m:.4g} m the pads need"
            )
        if width > self.max_width_m:
            return who.format("wide") + (
                f"its width along the closing axis size_m.x{pose} is {width:.4g} m, above "
                f"the limit {self.max_width_m:.4g} m (the gripper's stroke_m "
                f"{self.stroke_m:.4g} m less a {self.width_margin_m:.4g} m margin)"
            )
        return None

    def check(self, obj: ObjectSpec) -> None:
        """Raise ValueError with :meth:`refusal`'s reason if ``obj`` cannot be grasped."""
        reason = self.refusal(obj)
        if reason is not None:
            raise ValueError(reason)

    def can_grasp(self, obj: ObjectSpec) -> bool:
        return self.refusal(obj) is None


def grasp_limits(robot: RobotSpec) -> GraspLimits:
    """:meth:`GraspLimits.for_robot` (the URDF is read once per robot spec)."""
    return GraspLimits.for_robot(robot)

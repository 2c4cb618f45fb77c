"""The library's one URDF reader: engine-free reading of robot description files.

Every module that needs something from a URDF (the core's pad checks and visuals, the
placement code's finger reach, the engines' joint limits and physics-only copies) asks this
module; no other library module parses XML. The public functions:

* names: :func:`urdf_link_names`, :func:`robot_link_names`, :func:`finger_link_names`;
* frames: :func:`urdf_link_poses` (every link in the root frame, joints at 0),
  :func:`robot_file`, :func:`tcp_link`;
* geometry: :func:`pad_geometry`, :func:`urdf_pad_size`, :func:`link_geometry_points`
  (points bounding a link's collision or visual shapes), :func:`urdf_visuals` /
  :func:`robot_visuals` (triangles);
* joints: :func:`urdf_joint_limits`, :func:`finger_joint_limits`;
* checks: :func:`check_robot_urdf`, :func:`check_pad_spec`, :func:`sensor_pad_size`;
* copies for an engine's loader: :func:`write_urdf_without_visuals`.

Mesh paths (``<mesh filename>``) may be absolute, ``file://``, relative to the URDF's folder or
``package://PKG/...`` (looked up under the URDF's folder and its parents), the same for every
caller; a mesh file with no triangles is refused. Errors are ``ValueError`` naming the file.
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from tactile_core.physics.backend import VisualMesh
from tactile_core.scene.catalogue import resolve_robot_file
from tactile_core.specs import RobotSpec


def urdf_link_names(path: str | Path) -> tuple[str, ...]:
    """Names of the ``<link>`` elements of a URDF, in file order."""
    file = Path(path)
    try:
        root = ET.parse(file).getroot()
    except (OSError, ET.ParseError) as err:
        raise ValueError(f"robot file {str(file)!r} cannot be read as URDF: {err}") from None
    return tuple(str(link.get("name")) for link in root.iter("link") if link.get("name"))


def robot_link_names(robot: RobotSpec) -> tuple[str, ...]:
    """Links of the robot's description: the arm's file if it has an arm, else the gripper's."""
    return urdf_link_names(robot_file(robot))


def finger_link_names(robot: RobotSpec) -> tuple[str, ...]:
    """The pad links and the child links of the finger joints (what reaches down to the
    object), read from the robot's description."""
    file = robot_file(robot)
    root = read_urdf(file)
    # The env calls this at construction: refuse a file without the named pad links there.
    _require_links(file, "gripper.pad_links", robot.gripper.pad_links)
    children = []
    for joint in root.iter("joint"):
        child = joint.find("child")
        if joint.get("name") in robot.gripper.finger_joints and child is not None:
            children.append(str(child.get("link")))
    return tuple(dict.fromkeys([*robot.gripper.pad_links, *children]))


# ---------------------------------------------------------------------------- pad geometry
PAD_SIZE_TOLERANCE_M = 1e-6
"""Slack (m) when comparing a sensor's pad size with the URDF's pad box."""
STROKE_TOLERANCE_M = 5e-4
"""Largest difference (m) between ``GripperSpec.stroke_m`` and the URDF's open pad gap."""
PAD_AXIS_TOLERANCE = 1e-3
"""Largest deviation of a pad normal from the TCP closing axis (cosine units)."""


@dataclass(frozen=True)
class PadGeometry:
    """One pad link's box, as the URDF gives it (metres, in the pad link frame)."""

    link: str
    file: str
    size_m: tuple[float, float]
    """Extent of the box along the pad frame's x (width) and y (length)."""
    centre_m: tuple[float, float]
    """Centre of that footprint in the pad frame's x-y plane (0, 0 when centred)."""
    surface_z_m: float
    """Height of the box face nearest the object (its +z face) above the pad frame origin."""
    thickness_m: float
    """Extent of the box along the pad frame's z (the pad's depth behind its surface)."""
    pose_in_tcp: NDArray[np.float64]
    """Pad frame in the TCP frame with the jaws fully open (4x4)."""


def _floats(text: str | None, default: tuple[float, ...]) -> NDArray[np.float64]:
    """The numbers of a URDF attribute (``default`` when it is absent or empty)."""
    return np.array([float(v) for v in text.split()]) if text else np.array(default)


def _origin(element: ET.Element | None) -> NDArray[np.float64]:
    """4x4 transform of a URDF ``<origin xyz rpy>`` (identity when absent)."""
    m = np.eye(4)
    if element is None:
        return m
    m[:3, :3] = Rotation.from_euler("xyz", _floats(element.get("rpy"), (0.0, 0.0, 0.0))).as_matrix()
    m[:3, 3] = _floats(element.get("xyz"), (0.0, 0.0, 0.0))
    return m


def read_urdf(file: Path) -> ET.Element:
    """The root element of a URDF file; ValueError naming the file when it cannot be read."""
    try:
        return ET.parse(file).getroot()
    except (OSError, ET.ParseError) as err:
        raise ValueError(f"robot file {str(file)!r} cannot be read as URDF: {err}") from None


def urdf_link_poses(path: str | Path) -> dict[str, NDArray[np.float64]]:
    """Every link's frame in the root link's frame with all joints at 0 (the URDF's joint
    origins chained; for the project's grippers q = 0 is fully open)."""
    file = Path(path)
    root = read_urdf(file)
    parent_of: dict[str, tuple[str, NDArray[np.float64]]] = {}
    for joint in root.iter("joint"):
        parent, child = joint.find("parent"), joint.find("child")
        if parent is None or child is None:
            continue
        parent_of[str(child.get("link"))] = (str(parent.get("link")), _origin(joint.find("origin")))
    poses: dict[str, NDArray[np.float64]] = {}

    def pose(link: str, depth: int = 0) -> NDArray[np.float64]:
        if link in poses:
            return poses[link]
        if depth > len(parent_of) + 1:
            raise ValueError(f"robot file {str(file)!r}: the joints form a loop at {link!r}")
        if link not in parent_of:
            poses[link] = np.eye(4)
        else:
            parent, tf = parent_of[link]
            poses[link] = pose(parent, depth + 1) @ tf
        return poses[link]

    for link in urdf_link_names(file):
        pose(link)
    return poses


def _box_footprint(
    link: ET.Element,
) -> tuple[tuple[float, float], tuple[float, float], float, float]:
    """(size x, y), (centre x, y), top face z and extent along z of the link's largest box,
    collision boxes before visual ones."""
    for kind in ("collision", "visual"):
        boxes = []
        for element in link.findall(kind):
            geometry = element.find("geometry")
            box = geometry.find("box") if geometry is not None else None
            if box is None:
                continue
            size = np.array([float(s) for s in box.get("size", "0 0 0").split()])
            tf = _origin(element.find("origin"))
            extent = np.abs(tf[:3, :3]) @ size  # the box's extent along the link axes
            boxes.append((float(np.prod(size)), extent, tf[:3, 3]))
        if boxes:
            _, extent, centre = max(boxes, key=lambda b: b[0])
            return (
                (round(float(extent[0]), 9), round(float(extent[1]), 9)),
                (round(float(centre[0]), 9), round(float(centre[1]), 9)),
                round(float(centre[2] + extent[2] / 2.0), 9),
                round(float(extent[2]), 9),
            )
    raise ValueError(f"pad link {link.get('name')!r} has no <box> collision or visual geometry")


def robot_file(robot: RobotSpec) -> Path:
    """The robot's description: the arm's file if it has an arm, else the gripper's."""
    return resolve_robot_file(robot.arm.urdf if robot.arm is not None else robot.gripper.urdf)


def tcp_link(robot: RobotSpec) -> str:
    """The link whose frame is the TCP: the arm's ``ee_link``, else the gripper's base."""
    return robot.arm.ee_link if robot.arm is not None else robot.gripper.base_link


def _require_links(file: Path, field_name: str, wanted: tuple[str, ...]) -> None:
    links = urdf_link_names(file)
    missing = [n for n in wanted if n not in links]
    if missing:
        raise ValueError(
            f"{field_name} {missing} not found in robot file {str(file)!r}; its links are: "
            f"{', '.join(links)}"
        )


def pad_geometry(robot: RobotSpec) -> tuple[PadGeometry, PadGeometry]:
    """The (left, right) pad boxes and frames of the robot's description file.

    ``ValueError`` naming the file, the field and the links the file has when the pad links or
    the TCP link are missing; naming the link when a pad link has no box."""
    file = robot_file(robot)
    tcp = tcp_link(robot)
    _require_links(file, "gripper.pad_links", robot.gripper.pad_links)
    field_name = "arm.ee_link" if robot.arm is not None else "gripper.base_link"
    _require_links(file, field_name, (tcp,))
    root = read_urdf(file)
    elements = {str(link.get("name")): link for link in root.iter("link")}
    poses = urdf_link_poses(file)
    tcp_inv = np.linalg.inv(poses[tcp])
    out = []
    for name in robot.gripper.pad_links:
        try:
            size, centre, top, thickness = _box_footprint(elements[name])
        except ValueError as err:
            raise ValueError(f"{err} in robot file {str(file)!r}") from None
        out.append(
            PadGeometry(
                link=name,
                file=str(file),
                size_m=size,
                centre_m=centre,
                surface_z_m=top,
                thickness_m=thickness,
                pose_in_tcp=tcp_inv @ poses[name],
            )
        )
    return out[0], out[1]


@functools.lru_cache(maxsize=64)
def _pad_size_cached(file: str, mtime_ns: int, pad_links: tuple[str, ...]) -> tuple[float, float]:
    _require_links(Path(file), "gripper.pad_links", pad_links)
    root = read_urdf(Path(file))
    elements = {str(link.get("name")): link for link in root.iter("link")}
    try:
        size, _, _, _ = _box_footprint(elements[pad_links[0]])
    except ValueError as err:
        raise ValueError(f"{err} in robot file {file!r}") from None
    return size


def urdf_pad_size(urdf: str | Path, pad_links: tuple[str, ...]) -> tuple[float, float]:
    """(width, length) of the first pad link's box in a URDF (relative to the robots asset
    folder unless absolute)."""
    file = resolve_robot_file(str(urdf))
    return _pad_size_cached(str(file), _file_version(file), tuple(pad_links))


def check_pad_spec(robot: RobotSpec, pad_size_m: tuple[float, float]) -> None:
    """Refuse a gel sensor whose sensing area (``pad_size_m``: width along the pad's x, length
    along y, centred on the pad frame) reaches beyond either pad box of the robot's file.

    A smaller sensor is allowed (it senses part of the pad). ``ValueError`` names the link,
    the file and the numbers."""
    width, length = (float(v) for v in pad_size_m)
    for pad in pad_geometry(robot):
        (w, ln), (cx, cy) = pad.size_m, pad.centre_m
        half_x = min(cx + w / 2.0, w / 2.0 - cx)  # room on each side of the pad origin
        half_y = min(cy + ln / 2.0, ln / 2.0 - cy)
        tol = PAD_SIZE_TOLERANCE_M
        if width / 2.0 > half_x + tol or length / 2.0 > half_y + tol:
            raise ValueError(
                f"sensor pad_size_m ({width:.4g}, {length:.4g}) m does not fit pad link "
                f"{pad.link!r} of robot {robot.name!r} in {pad.file!r}: its box is "
                f"({w:.4g}, {ln:.4g}) m centred at ({cx:.4g}, {cy:.4g}) m in the pad frame; "
                f"use pad_size_m <= ({2 * half_x:.4g}, {2 * half_y:.4g})"
            )


def sensor_pad_size(robot: RobotSpec, pad_size_m: tuple[float, float] | None) -> tuple[float, ...]:
    """The gel sensor's pad size for ``robot``: the URDF pad's size when ``pad_size_m`` is
    None, else ``pad_size_m`` once :func:`check_pad_spec` accepts it."""
    if pad_size_m is None:
        return pad_geometry(robot)[0].size_m
    check_pad_spec(robot, pad_size_m)
    return tuple(float(v) for v in pad_size_m)


def check_robot_urdf(robot: RobotSpec) -> tuple[PadGeometry, PadGeometry]:
    """Engine-free checks of a robot's file against its spec; returns the pad geometry.

    The pad links and the TCP link exist and the pads carry boxes (see :func:`pad_geometry`);
    the finger joints exist and are prismatic; with the jaws open each pad's +z normal points
    along the TCP closing axis at the other pad (left along +x, right along -x), their
    surfaces lie ``gripper.stroke_m`` apart, and the TCP lies midway between them."""
    left, right = pad_geometry(robot)
    file = robot_file(robot)
    joints = {str(j.get("name")): j for j in read_urdf(file).iter("joint")}
    missing = [n for n in robot.gripper.finger_joints if n not in joints]
    if missing:
        raise ValueError(
            f"gripper.finger_joints {missing} not found in robot file {str(file)!r}; its "
            f"joints are: {', '.join(joints)}"
        )
    for name in robot.gripper.finger_joints:
        if joints[name].get("type") != "prismatic":
            raise ValueError(
                f"gripper.finger_joints: joint {name!r} in {str(file)!r} is "
                f"{joints[name].get('type')!r}, not prismatic"
            )
    for pad, sign in ((left, 1.0), (right, -1.0)):
        normal = pad.pose_in_tcp[:3, 2]
        if normal[0] * sign < 1.0 - PAD_AXIS_TOLERANCE:
            raise ValueError(
                f"pad link {pad.link!r} in {pad.file!r}: its +z axis (the pad normal) is "
                f"{np.round(normal, 4).tolist()} in the TCP frame; it must point at the other "
                f"pad along {'+' if sign > 0 else '-'}x"
            )
    left_surface, right_surface = (
        pad.pose_in_tcp[:3, 3] + pad.surface_z_m * pad.pose_in_tcp[:3, 2] for pad in (left, right)
    )
    gap = float(right_surface[0] - left_surface[0])
    if abs(gap - robot.gripper.stroke_m) > STROKE_TOLERANCE_M:
        raise ValueError(
            f"gripper.stroke_m {robot.gripper.stroke_m} of robot {robot.name!r} contradicts "
            f"{str(file)!r}: with the jaws open its pad surfaces are {gap:.4g} m apart"
        )
    mid = 0.5 * (left.pose_in_tcp[:3, 3] + right.pose_in_tcp[:3, 3])
    if np.linalg.norm(mid) > STROKE_TOLERANCE_M:
        raise ValueError(
            f"{tcp_link(robot)!r} in {str(file)!r} is not midway between the pads: their "
            f"midpoint is at {np.round(mid, 4).tolist()} m in its frame"
        )
    return left, right


# ---------------------------------------------------------------------------- visuals
CYLINDER_SECTIONS = 24
"""Facets around a cylinder visual (what the PyBullet backend rendered before the core read
the visuals: the golden observations were recorded with it)."""
SPHERE_SUBDIVISIONS = 2
"""Icosphere subdivisions of a sphere visual (320 triangles)."""
VISUAL_GEOMETRIES: tuple[str, ...] = ("box", "cylinder", "sphere", "capsule", "mesh")
"""``<visual><geometry>`` elements the core turns into triangles."""


def robot_visuals(robot: RobotSpec) -> tuple[VisualMesh, ...]:
    """The visual geometry of the robot's description file (the arm's if it has an arm, else
    the gripper's), one :class:`VisualMesh` per ``<visual>`` in file order, each in its link's
    frame. Engine-free and the same for every backend: the core poses them with the
    backend's :attr:`BackendState.link_poses`, matched by link name. Parsed once per file
    version; the meshes are shared and read-only."""
    return urdf_visuals(robot_file(robot))


def urdf_visuals(path: str | Path) -> tuple[VisualMesh, ...]:
    """Every ``<visual>`` of a URDF as a :class:`VisualMesh` (see :func:`robot_visuals`):
    boxes, cylinders, spheres, capsules and mesh files (any format trimesh reads, relative to
    the URDF's folder, ``<mesh scale>`` applied), placed by the ``<origin>``. ``ValueError``
    naming the file and the link for geometry it cannot build."""
    file = Path(path)
    return _urdf_visuals_cached(str(file), _file_version(file))


def _file_version(file: Path) -> int:
    """The file's modification time (ns): part of every per-file cache key here, so an edited
    robot file is read again."""
    try:
        return file.stat().st_mtime_ns
    except OSError:
        raise ValueError(
            f"robot file {str(file)!r} cannot be read as URDF: it does not exist"
        ) from None


@functools.lru_cache(maxsize=16)
def _urdf_visuals_cached(file: str, mtime_ns: int) -> tuple[VisualMesh, ...]:
    root = read_urdf(Path(file))
    out = []
    for link in root.iter("link"):
        name = str(link.get("name"))
        for visual in link.findall("visual"):
            geometry = visual.find("geometry")
            if geometry is None or len(geometry) == 0:
                continue  # a visual without geometry draws nothing
            mesh = _visual_geometry(geometry[0], Path(file), name)
            mesh.apply_transform(_origin(visual.find("origin")))
            for array in (mesh.vertices, mesh.faces):
                array.setflags(write=False)
            out.append(VisualMesh(link=name, mesh=mesh))
    return tuple(out)


def _visual_geometry(element: ET.Element, file: Path, link: str) -> trimesh.Trimesh:
    """Triangles of one ``<geometry>`` child in the visual frame."""
    where = f"link {link!r} of robot file {str(file)!r}"

    def number(attribute: str) -> float:
        try:
            return float(element.get(attribute, ""))
        except ValueError:
            raise ValueError(
                f"<{element.tag}> visual of {where} needs a number {attribute}=, got "
                f"{element.get(attribute)!r}"
            ) from None

    if element.tag == "box":
        size = [float(v) for v in element.get("size", "").split()]
        if len(size) != 3:
            raise ValueError(f"<box> visual of {where} needs size='x y z'")
        return trimesh.creation.box(extents=size)
    if element.tag == "cylinder":
        return trimesh.creation.cylinder(
            radius=number("radius"), height=number("length"), sections=CYLINDER_SECTIONS
        )
    if element.tag == "sphere":
        return trimesh.creation.icosphere(subdivisions=SPHERE_SUBDIVISIONS, radius=number("radius"))
    if element.tag == "capsule":
        return trimesh.creation.capsule(height=number("length"), radius=number("radius"))
    if element.tag == "mesh":
        mesh = _mesh_file(
            _mesh_path(element.get("filename", ""), file, f"the visual of {where}")
        ).copy()
        scale = [float(v) for v in element.get("scale", "1 1 1").split()]
        if len(scale) == 1:
            scale *= 3
        if len(scale) != 3:
            raise ValueError(f"<mesh> visual of {where} needs scale='x y z'")
        if scale != [1.0, 1.0, 1.0]:
            mesh.apply_scale(scale)
        return mesh
    raise ValueError(
        f"visual geometry <{element.tag}> of {where} is not supported; supported: "
        f"{', '.join(VISUAL_GEOMETRIES)}"
    )


def _mesh_path(name: str, file: Path, where: str) -> Path:
    """A ``<mesh filename>``: absolute, ``file://``, relative to the URDF's folder, or
    ``package://PKG/...`` looked up under the URDF's folder and its parents."""
    if name.startswith("file://"):
        name = name[len("file://") :]
    candidates = [Path(name) if Path(name).is_absolute() else file.parent / name]
    if name.startswith("package://"):
        package, _, rest = name[len("package://") :].partition("/")
        candidates = [file.parent / rest]
        candidates += [folder / package / rest for folder in file.parents]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise ValueError(
        f"mesh file {name!r} of {where} does not exist (looked in "
        f"{', '.join(str(c) for c in candidates[:3])})"
    )


@functools.lru_cache(maxsize=64)
def _mesh_file(path: Path) -> trimesh.Trimesh:
    try:
        mesh = trimesh.load(str(path), force="mesh")
    except Exception as err:  # trimesh raises many types for unreadable files
        raise ValueError(f"mesh file {str(path)!r} cannot be read: {err}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"mesh file {str(path)!r} holds no triangles")
    return mesh


def urdf_joint_limits(path: str | Path) -> dict[str, dict[str, float]]:
    """``{joint: {"lower", "upper", "effort", "velocity"}}`` of every joint of a URDF, in file
    order (``nan`` where the URDF leaves one out)."""
    out = {}
    for joint in read_urdf(Path(path)).iter("joint"):
        limit = joint.find("limit")
        out[str(joint.get("name"))] = {
            key: float(limit.get(key, "nan")) if limit is not None else float("nan")
            for key in ("lower", "upper", "effort", "velocity")
        }
    return out


def finger_joint_limits(robot: RobotSpec) -> dict[str, dict[str, float]]:
    """``{joint: {"lower", "upper", "effort", "velocity"}}`` of the finger joints, from the
    robot's file (``nan`` where the URDF leaves one out)."""
    limits = urdf_joint_limits(robot_file(robot))
    return {name: v for name, v in limits.items() if name in robot.gripper.finger_joints}


# ---------------------------------------------------------------------------- shape bounds
def link_geometry_points(
    path: str | Path, link: str
) -> tuple[tuple[NDArray[np.float64], NDArray[np.float64]], ...]:
    """Points bounding the shapes of one link: its ``<collision>`` elements, or its
    ``<visual>`` ones where it has no collision, as ``(origin, points)`` pairs, ``origin``
    the element's frame in the link frame (4x4) and ``points`` (N, 3) in that frame.

    A box gives its 8 corners, a cylinder 64 points on each rim, a sphere its 6 poles, a mesh
    its vertices (``<mesh scale>`` applied); other shapes give no points. An unknown link
    gives ``()``."""
    file = Path(path)
    element = next((e for e in read_urdf(file).iter("link") if e.get("name") == link), None)
    if element is None:
        return ()
    out = []
    for shape_element in element.findall("collision") or element.findall("visual"):
        origin = _origin(shape_element.find("origin"))
        geometry = shape_element.find("geometry")
        where = f"the {shape_element.tag} of link {link!r} of robot file {str(file)!r}"
        for shape in [] if geometry is None else list(geometry):
            out.append((origin, _shape_points(shape, file, where)))
    return tuple(out)


def _shape_points(shape: ET.Element, file: Path, where: str) -> NDArray[np.float64]:
    """Points bounding one URDF geometry in its own frame (see :func:`link_geometry_points`)."""
    if shape.tag == "box":
        half = _floats(shape.get("size"), (0.0, 0.0, 0.0)) / 2.0
        signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing="ij")).reshape(3, -1).T
        return signs * half
    if shape.tag == "cylinder":
        r, half_length = float(shape.get("radius", 0)), float(shape.get("length", 0)) / 2.0
        t = np.linspace(0.0, 2.0 * np.pi, 64, endpoint=False)
        ring = np.stack([r * np.cos(t), r * np.sin(t)], -1)
        return np.vstack(
            [np.column_stack([ring, np.full(64, z)]) for z in (-half_length, half_length)]
        )
    if shape.tag == "sphere":
        r = float(shape.get("radius", 0))
        return np.vstack([np.eye(3) * r, -np.eye(3) * r])
    if shape.tag == "mesh":
        mesh = _mesh_file(_mesh_path(shape.get("filename", ""), file, where))
        return np.asarray(mesh.vertices) * _floats(shape.get("scale"), (1.0, 1.0, 1.0))
    return np.zeros((0, 3))


# ---------------------------------------------------------------------------- engine copies
def write_urdf_without_visuals(path: str | Path, folder: str | Path) -> Path:
    """Write a copy of the URDF without its ``<visual>`` elements into ``folder`` (same file
    name) and return its path; relative mesh paths are made absolute so that the copy loads
    from anywhere (``package://`` paths are left to the engine's loader)."""
    file = Path(path)
    root = read_urdf(file)
    for link in root.iter("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
        for mesh in link.iter("mesh"):
            name = mesh.get("filename", "")
            if name and not name.startswith("package://") and not Path(name).is_absolute():
                mesh.set("filename", str((file.parent / name).resolve()))
    out = Path(folder) / file.name
    ET.ElementTree(root).write(out)
    return out

"""Frozen, validated specifications of everything a backend builds.

Units are SI throughout: metres, kilograms, pascals, newtons, seconds, radians. Each spec checks
itself at construction and raises ``ValueError`` naming the field and the allowed range, so a bad
number never reaches a physics engine. Specs are immutable: derive variants with
``dataclasses.replace``.

Specs are pure data: constructing one reads no file. What needs a file (a mesh object's own
size and closed surface, a gripper's pad size in its URDF) is filled in and checked by
:func:`tactile_core.scene.resolve.resolve_object` and
:func:`tactile_core.scene.resolve.resolve_robot`,
which the env calls once at construction (``gym.make``) and ``register_object`` calls when it
registers.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from numbers import Real
from typing import Literal

from tactile_core.base.validation import (
    require_choice,
    require_finite,
    require_instance,
    require_int_range,
    require_name,
    require_names,
    require_non_negative,
    require_path,
    require_positive,
    require_range,
    require_vector,
)

ObjectShape = Literal["cylinder", "box", "mesh"]
OBJECT_SHAPES: tuple[str, ...] = ("cylinder", "box", "mesh")
RestPose = Literal["stable", "as_given"]
REST_POSES: tuple[str, ...] = ("stable", "as_given")
ObjectStiffness = Literal["engine", "reference"]
OBJECT_STIFFNESS: tuple[str, ...] = ("engine", "reference")
MESH_EXTENT_RANGE_M: tuple[float, float] = (0.005, 2.0)
"""Allowed bounding-box extents of a ``shape="mesh"`` object (m): below, too small to mesh and
to grasp; above, most likely a file in millimetres read as metres."""
NODE_BUDGET_RANGE: tuple[int, int] = (20, 1000)
"""Allowed ``ObjectSpec.node_budget`` (FEM nodes): PyBullet's step cost grows with it."""
MESH_RESOLUTION_M = 0.02
"""Default ``ObjectSpec.mesh_resolution_m`` (m); an object whose smallest extent is smaller
gets that extent instead (the field's upper limit)."""
SENSING_RESOLUTION_M = 0.0015
"""Default ``ObjectSpec.sensing_resolution_m`` (m): about five pixels of a 20 x 40 mm pad at
128 px (0.31 mm pixels). A round side at this spacing deviates from its circle by
h^2 / (8 r), under 10 um for a 3 cm radius (below one uint8 step of a 3 mm gel, 12 um), so a
pad sees no facets; the catalogue objects then have 12,000-30,000 triangles."""
SENSING_RESOLUTION_RANGE_M: tuple[float, float] = (0.0005, 0.05)
"""Allowed ``ObjectSpec.sensing_resolution_m`` (m): below, the surface has hundreds of
thousands of triangles per object (render cost grows as 1 / h^2); above, use ``None``."""


@dataclass(frozen=True)
class MaterialSpec:
    """Bulk material of a deformable object."""

    youngs_modulus_pa: float
    """Young's modulus E (Pa), > 0. Backends derive their stiffness from it."""
    poisson_ratio: float
    """Poisson ratio nu, in [0, 0.5)."""
    friction: float
    """Coulomb friction coefficient against the gripper pads and the floor, >= 0."""
    damping: float
    """Stiffness-proportional (Rayleigh beta) damping coefficient (s), >= 0."""
    burst_force_n: float
    """Pad normal force (N) above which the object counts as broken, > 0."""
    compression_limit: float
    """Largest allowed squeeze, 1 - finger gap / rest width, in (0, 1); beyond it: broken."""

    def __post_init__(self) -> None:
        require_positive("youngs_modulus_pa", self.youngs_modulus_pa)
        require_range("poisson_ratio", self.poisson_ratio, 0.0, 0.5, high_inclusive=False)
        require_non_negative("friction", self.friction)
        require_non_negative("damping", self.damping)
        require_positive("burst_force_n", self.burst_force_n)
        require_range(
            "compression_limit",
            self.compression_limit,
            0.0,
            1.0,
            low_inclusive=False,
            high_inclusive=False,
        )

    @property
    def lame_mu_pa(self) -> float:
        """Shear modulus mu = E / (2 (1 + nu)) (Pa)."""
        return self.youngs_modulus_pa / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def lame_lambda_pa(self) -> float:
        """First Lame parameter lambda = E nu / ((1 + nu)(1 - 2 nu)) (Pa)."""
        nu = self.poisson_ratio
        return self.youngs_modulus_pa * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))


@dataclass(frozen=True)
class ObjectSpec:
    """A deformable object.

    The object's frame has its origin at the centre of its bounding box's bottom face, z up, so
    an object at the identity pose rests on the floor. ``size_m`` is the bounding box (x, y, z);
    the gripper closes along x.
    """

    name: str
    shape: ObjectShape
    size_m: tuple[float, float, float] | None
    """Bounding-box extents (x, y, z) in metres, each > 0. A cylinder's axis is z and needs
    x == y (its diameter). A ``shape="mesh"`` surface is scaled to it; each extent in
    :data:`MESH_EXTENT_RANGE_M`. ``None`` (mesh objects only): the surface's own size, its
    coordinates read as metres (refused outside that range, e.g. a file in millimetres),
    filled in when the spec is resolved (:func:`tactile_core.scene.resolve.resolve_object`: by
    ``register_object`` and at env construction)."""
    mass_kg: float
    """Total mass (kg), > 0."""
    material: MaterialSpec
    color_rgba: tuple[float, float, float, float] = (0.8, 0.3, 0.3, 1.0)
    """Display colour, each channel in [0, 1]."""
    mesh_file: str | None = None
    """Watertight triangle mesh (any trimesh format) for ``shape="mesh"``; scaled to size_m."""
    mesh_resolution_m: float = MESH_RESOLUTION_M
    """Target tetrahedral edge length (m) of a box or cylinder, in [0.001, smallest extent of
    ``size_m``]: smaller is more accurate and slower. With ``contact_resolution_m`` set, the
    largest edge length, away from the pads. The default, :data:`MESH_RESOLUTION_M`, is
    lowered to the object's smallest extent when that is smaller (and a ``shape="mesh"``
    object's value, unused by its meshing, is capped there too)."""
    contact_resolution_m: float | None = None
    """A box's or cylinder's tetrahedral edge length (m) where the pads press it, in
    [0.001, ``mesh_resolution_m``]: on the faces normal to the closing axis x (a cylinder's
    mantle about the x axis) over ``contact_patch_m``, growing away from it up to
    ``mesh_resolution_m`` (:mod:`tactile_core.physics.grading`), with node lines at the patch's
    edges. ``None`` (the default): uniform at ``mesh_resolution_m``. Its linear FEM
    approaches the reference steadily, where a uniform refinement's jumps with how its nodes
    fall against the pad; each step costs more (README, "Graded simulation meshes").
    ``SimulationSpec(object_contact_resolution_m=...)`` sets it for every box and cylinder
    of an env. Not for ``shape="mesh"`` (meshed to ``node_budget``)."""
    contact_patch_m: tuple[float, float] = (0.02, 0.04)
    """Extent (along y, along z; m, each > 0) of the patch on each x face, centred on y = 0 at
    mid-height, that ``contact_resolution_m`` refines: the pad's footprint (the 2F-85's
    20 x 40 mm by default). Unused when ``contact_resolution_m`` is None."""
    rest_pose: RestPose = "stable"
    """How a ``shape="mesh"`` object is set on the floor: ``"stable"`` turns it onto its most
    stable face (:mod:`tactile_core.scene.placement`; ``size_m`` is then the bounding box in the
    file's orientation, before the turn), ``"as_given"`` keeps the file's orientation. Boxes
    and cylinders always stand upright on their base."""
    group: str | None = None
    """Name of a group of objects that a scenario can draw from (e.g. ``"everyday"`` for
    ``novel_shapes``), or None."""
    mesh_generator: str | None = None
    """For ``shape="mesh"`` instead of ``mesh_file``: the name of a closed surface built in
    memory by code, registered in :data:`tactile_core.scene.shapes.SURFACES` (e.g. ``"ball"``);
    scaled to size_m."""
    node_budget: int = 100
    """Target number of FEM nodes (tetrahedral mesh vertices) of a ``shape="mesh"`` object, an
    integer in :data:`NODE_BUDGET_RANGE`; the mesh has it within 25%. Where no good mesh has
    that many nodes (parts too thin for so coarse a mesh), larger budgets are tried step by
    step (x1.5) up to the top of the range, and the first that passes the checks is used.
    Cost grows with it (PyBullet's step about linearly). Boxes and cylinders use
    ``mesh_resolution_m`` instead."""
    sensing_resolution_m: float | None = SENSING_RESOLUTION_M
    """Target edge length (m) of the object's sensing surface, the fine triangle surface that
    every sensor (tactile pads, cameras, segmentation) renders, in
    :data:`SENSING_RESOLUTION_RANGE_M` (:data:`SENSING_RESOLUTION_M` by default). It is built
    from the true shape (a round cylinder, flat box faces, the file's or generator's surface,
    subdivided) and moves with the simulation's tetrahedral nodes
    (:mod:`tactile_core.sensing.surface`), so touch images do not show the coarse mesh's
    facets. ``None``: render the boundary of the tetrahedral mesh itself (the behaviour before
    sensing surfaces). Physics never uses it."""

    def __post_init__(self) -> None:
        require_name("name", self.name)
        require_choice("shape", self.shape, OBJECT_SHAPES)
        if self.mesh_generator is not None:
            require_name("mesh_generator", self.mesh_generator)
        if self.shape == "mesh":
            self._check_mesh_source()
        # A mesh object's size_m=None stays None here: the surface's own size needs its file,
        # read by tactile_core.scene.resolve.resolve_object.
        size: tuple[float, ...] | None = None
        if self.size_m is not None or self.shape != "mesh":
            size = require_vector("size_m", self.size_m, 3)  # type: ignore[arg-type]
            for axis, extent in zip("xyz", size, strict=True):
                require_positive(f"size_m.{axis}", extent)
            object.__setattr__(self, "size_m", size)
            if self.shape == "cylinder" and abs(size[0] - size[1]) > 1e-9:
                raise ValueError(f"size_m of a cylinder needs x == y (its diameter), got {size}")
            if self.shape == "mesh":
                self._check_mesh_extents(size)
        require_positive("mass_kg", self.mass_kg)
        require_instance("material", self.material, MaterialSpec)
        rgba = require_vector("color_rgba", self.color_rgba, 4)
        for i, c in enumerate(rgba):
            require_range(f"color_rgba[{i}]", c, 0.0, 1.0)
        object.__setattr__(self, "color_rgba", rgba)
        if self.mesh_file is not None:
            require_path("mesh_file", self.mesh_file)
        require_int_range("node_budget", self.node_budget, *NODE_BUDGET_RANGE)
        if size is not None:
            self._check_mesh_resolution(min(size))
        else:
            # A mesh object of its own size: capped at its smallest extent once resolved.
            require_range("mesh_resolution_m", self.mesh_resolution_m, 1e-3, math.inf)
        patch = require_vector("contact_patch_m", self.contact_patch_m, 2)
        for axis, extent in zip("yz", patch, strict=True):
            require_positive(f"contact_patch_m.{axis}", extent)
        object.__setattr__(self, "contact_patch_m", patch)
        if self.contact_resolution_m is not None:
            if self.shape == "mesh":
                raise ValueError(
                    "contact_resolution_m grades box and cylinder meshes only; a shape='mesh' "
                    f"object is meshed to node_budget, got {self.contact_resolution_m!r}"
                )
            require_range(
                "contact_resolution_m (m, at most mesh_resolution_m)",
                self.contact_resolution_m,
                1e-3,
                self.mesh_resolution_m,
            )
        if self.sensing_resolution_m is not None:
            require_range(
                "sensing_resolution_m (None: the tetrahedral mesh's own surface)",
                self.sensing_resolution_m,
                *SENSING_RESOLUTION_RANGE_M,
            )
        require_choice("rest_pose", self.rest_pose, REST_POSES)
        if self.group is not None:
            require_name("group", self.group)

    def _check_mesh_source(self) -> None:
        if (self.mesh_file is None) == (self.mesh_generator is None):
            raise ValueError(
                'shape="mesh" needs exactly one of mesh_file (a closed triangle mesh file) and '
                "mesh_generator (a surface registered in tactile_core.scene.shapes.SURFACES), got "
                f"mesh_file={self.mesh_file!r}, mesh_generator={self.mesh_generator!r}"
            )

    def _check_mesh_extents(self, size: tuple[float, ...]) -> None:
        source = (
            f"mesh_generator {self.mesh_generator!r}"
            if self.mesh_generator is not None
            else f"mesh_file {str(self.mesh_file)!r}"
        )
        low, high = MESH_EXTENT_RANGE_M
        for axis, extent in zip("xyz", size, strict=True):
            if not low <= extent <= high:
                raise ValueError(
                    f"size_m.{axis} of mesh object {self.name!r} ({source}) must be in "
                    f"[{low}, {high}] m, got {extent!r}: "
                    + ("too small to mesh and to grasp" if extent < low else "absurdly large")
                )

    def _check_mesh_resolution(self, smallest_m: float) -> None:
        # The default (and any value of a mesh object, whose meshing does not use it) follows
        # a small object down to its smallest extent instead of refusing it.
        value = require_finite("mesh_resolution_m", self.mesh_resolution_m)
        if value > smallest_m and (self.shape == "mesh" or value == MESH_RESOLUTION_M):
            value = float(smallest_m)
            object.__setattr__(self, "mesh_resolution_m", value)
        if not 1e-3 <= value <= smallest_m:
            require_range(
                f"mesh_resolution_m (m, at most the smallest extent of size_m, e.g. "
                f"{max(1e-3, round(smallest_m / 2, 4)):g} for this object)",
                value,
                1e-3,
                smallest_m,
            )

    @property
    def resolved_size_m(self) -> tuple[float, float, float]:
        """``size_m`` of a resolved spec (:func:`tactile_core.scene.resolve.resolve_object` fills a
        mesh object's ``None`` with its surface's own size); this narrows its type."""
        if self.size_m is None:
            raise ValueError(
                f"object {self.name!r}: size_m is unset (None: the surface's own size); "
                "resolve the spec first with tactile_core.scene.resolve.resolve_object(spec)"
            )
        return self.size_m

    @property
    def rest_width_m(self) -> float:
        """Width along the closing axis (x) before any squeeze (m)."""
        return self.resolved_size_m[0]


@dataclass(frozen=True)
class TactileSensorSpec:
    """A gel-pad tactile sensor, rendered as a penetration-depth image.

    Pad frame: origin at the centre of the pad's rigid sensing surface; +z is the outward normal
    (the gel faces +z, towards the object); +y runs along the pad's length towards the palm; +x
    completes a right-handed frame. A virtual gel layer of thickness ``gel_depth_m`` lies on the
    surface (0 <= z <= gel_depth_m). Pixel value = (gel_depth_m - d) / gel_depth_m clipped to
    [0, 1], where d is the distance along +z from the surface to the nearest object surface:
    0 = no contact, 1 = the full gel depth (object on the rigid surface). Image: row 0 is the
    +y (palm) edge, column 0 the -x edge: the pad as seen from the object.
    """

    pad_size_m: tuple[float, float] = (0.02, 0.04)
    """Sensing area (width along x, length along y) in metres, each > 0."""
    resolution_px: tuple[int, int] = (128, 64)
    """Image (rows along y, columns along x), each in [8, 1024]."""
    gel_depth_m: float = 0.003
    """Virtual gel thickness (m) that maps to a pixel value of 1, > 0."""
    noise_std: float = 0.0
    """Std of additive Gaussian noise on the normalised image, >= 0 (0 = deterministic)."""

    def __post_init__(self) -> None:
        pad = require_vector("pad_size_m", self.pad_size_m, 2)
        for name, v in zip(("width", "length"), pad, strict=True):
            require_positive(f"pad_size_m.{name}", v)
        object.__setattr__(self, "pad_size_m", pad)
        resolution = self.resolution_px
        if isinstance(resolution, str | bytes) or not isinstance(resolution, Iterable):
            raise ValueError(f"resolution_px must be (rows, cols), got {resolution!r}")
        if len(tuple(resolution)) != 2:
            raise ValueError(f"resolution_px must be (rows, cols), got {resolution!r}")
        rows, cols = (
            require_int_range(f"resolution_px[{i}]", v, 8, 1024) for i, v in enumerate(resolution)
        )
        object.__setattr__(self, "resolution_px", (rows, cols))
        require_positive("gel_depth_m", self.gel_depth_m)
        require_non_negative("noise_std", self.noise_std)


@dataclass(frozen=True)
class CameraSpec:
    """A fixed pinhole scene camera (for the segmentation observation)."""

    # Framed to hold the object on the floor and the gripper at the goal, 30 cm up.
    position_m: tuple[float, float, float] = (0.26, -0.26, 0.24)
    target_m: tuple[float, float, float] = (0.0, 0.0, 0.21)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    fov_y_deg: float = 65.0
    """Vertical field of view (degrees), in (1, 170)."""
    image_size_px: int = 128
    """Square image side (pixels), in [16, 1024]."""
    near_m: float = 0.01
    far_m: float = 3.0

    def __post_init__(self) -> None:
        pos = require_vector("position_m", self.position_m, 3)
        tgt = require_vector("target_m", self.target_m, 3)
        object.__setattr__(self, "position_m", pos)
        object.__setattr__(self, "target_m", tgt)
        up = require_vector("up", self.up, 3)
        object.__setattr__(self, "up", up)
        if pos == tgt:
            raise ValueError("position_m and target_m must differ")
        view = [t - p for t, p in zip(tgt, pos, strict=True)]
        cross = (
            up[1] * view[2] - up[2] * view[1],
            up[2] * view[0] - up[0] * view[2],
            up[0] * view[1] - up[1] * view[0],
        )
        if math.hypot(*cross) <= 1e-9 * math.hypot(*up) * math.hypot(*view):
            raise ValueError(
                f"up must be a non-zero vector not parallel to target_m - position_m, got {up}"
            )
        require_range(
            "fov_y_deg", self.fov_y_deg, 1.0, 170.0, low_inclusive=False, high_inclusive=False
        )
        require_int_range("image_size_px", self.image_size_px, 16, 1024)
        require_positive("near_m", self.near_m)
        if self.far_m <= self.near_m:
            raise ValueError(f"far_m must be > near_m ({self.near_m}), got {self.far_m}")


@dataclass(frozen=True)
class GripperSpec:
    """A two-jaw parallel gripper with a tactile pad in each fingertip.

    The gripper (TCP) frame sits midway between the pad surfaces; the fingers point along -z
    and close along x. Finger joint position q is each jaw's travel from fully open (0) towards
    the centre (stroke_m / 2).
    """

    urdf: str
    """Robot description file, relative to ``tactile_core/assets/robots`` or absolute."""
    finger_joints: tuple[str, str]
    """Names of the (left, right) prismatic finger joints."""
    pad_links: tuple[str, str]
    """Names of the (left, right) pad links; each link frame is that pad's frame."""
    base_link: str = "palm"
    stroke_m: float = 0.085
    """Pad gap when fully open (m), > 0."""
    max_closing_speed_mps: float = 0.05
    """Speed of each jaw at action +1 (m/s), > 0."""
    force_limit_n: float = 60.0
    """Largest force each jaw's drive applies (N), > 0."""
    palm_height_m: float = 0.045
    """Height of the palm's underside above the TCP (m), > 0: the task keeps the object's top
    below it."""
    pad_size_m: tuple[float, float] | None = None
    """(width along x, length along y) of the left pad link's box in :attr:`urdf`, in the pad
    frame (m), each > 0; a gel sensor may not exceed it. ``None`` (the default): read from
    the file by :func:`tactile_core.scene.resolve.resolve_robot`, which also refuses a given value
    that differs from the file's."""

    def __post_init__(self) -> None:
        require_path("urdf", self.urdf)
        object.__setattr__(
            self,
            "finger_joints",
            require_names("finger_joints (left, right)", self.finger_joints, 2),
        )
        object.__setattr__(
            self, "pad_links", require_names("pad_links (left, right)", self.pad_links, 2)
        )
        require_name("base_link", self.base_link)
        require_positive("stroke_m", self.stroke_m)
        require_positive("palm_height_m", self.palm_height_m)
        require_positive("max_closing_speed_mps", self.max_closing_speed_mps)
        require_positive("force_limit_n", self.force_limit_n)
        if self.pad_size_m is not None:
            pad = require_vector("pad_size_m", self.pad_size_m, 2)
            for name, v in zip(("width", "length"), pad, strict=True):
                require_positive(f"pad_size_m.{name}", v)
            object.__setattr__(self, "pad_size_m", pad)

    @property
    def max_finger_travel_m(self) -> float:
        return self.stroke_m / 2.0

    @property
    def resolved_pad_size_m(self) -> tuple[float, float]:
        """``pad_size_m`` of a resolved gripper (:func:`tactile_core.scene.resolve.resolve_robot`
        reads it from the URDF); this narrows its type."""
        if self.pad_size_m is None:
            raise ValueError(
                f"gripper {self.urdf!r}: pad_size_m is unset (None: the URDF's pad box); "
                "resolve the robot first with tactile_core.scene.resolve.resolve_robot(robot)"
            )
        return self.pad_size_m


@dataclass(frozen=True)
class ArmSpec:
    """A serial arm that carries the gripper; ``None`` in a RobotSpec means a floating gripper."""

    urdf: str
    """Arm + gripper description file (relative to the robots asset folder, or absolute)."""
    joints: tuple[str, ...]
    """Arm joint names, base to tip."""
    ee_link: str
    """Link whose frame is the gripper TCP frame."""
    home_joint_positions_rad: tuple[float, ...]
    """Joint positions that IK starts from."""
    base_position_m: tuple[float, float, float] = (-0.4, 0.0, 0.0)

    def __post_init__(self) -> None:
        require_path("urdf", self.urdf)
        joints = require_names("joints", self.joints)
        if not joints:
            raise ValueError("joints must name at least one joint")
        object.__setattr__(self, "joints", joints)
        require_name("ee_link", self.ee_link)
        home = require_vector(
            "home_joint_positions_rad (one value per joint)",
            self.home_joint_positions_rad,
            len(joints),
        )
        object.__setattr__(self, "home_joint_positions_rad", home)
        object.__setattr__(
            self, "base_position_m", require_vector("base_position_m", self.base_position_m, 3)
        )


@dataclass(frozen=True)
class RobotSpec:
    """A gripper, optionally on an arm."""

    name: str
    gripper: GripperSpec
    arm: ArmSpec | None = None

    def __post_init__(self) -> None:
        require_name("name", self.name)
        require_instance("gripper", self.gripper, GripperSpec)
        if self.arm is not None:
            require_instance("arm", self.arm, ArmSpec)

    @property
    def floating(self) -> bool:
        return self.arm is None


PHYSICS_DT_S: tuple[tuple[str, float], ...] = (("pybullet", 0.001), ("sapien", 1.0 / 240.0))
"""Default physics step of each shipped engine (s): PyBullet's FEM sinks and explodes above
about 1 ms; SAPIEN's particle springs are calibrated at 240 Hz (at 1 kHz the same gain comes
out ~1.3x stiffer and costs ~4x as much)."""
DT_MULTIPLE_TOLERANCE = 1e-6
"""Largest distance of control_dt_s / step from an integer that still counts as a multiple."""


def _physics_steps(value: object, control_dt_s: float) -> tuple[tuple[str, float], ...]:
    """The given ``physics_dt_s`` entries as sorted (backend, step) pairs, each checked."""
    if isinstance(value, bool | str | bytes) or isinstance(value, Real):
        raise ValueError(
            f"physics_dt_s is one step per backend, a mapping like {{'pybullet': 0.001}}; got "
            f"{type(value).__name__} {value!r}. Backends left out keep their defaults "
            f"({', '.join(f'{n}: {dt:.6g}' for n, dt in PHYSICS_DT_S)})"
        )
    pairs: list[tuple[object, object]] | None = None
    if isinstance(value, Mapping):
        pairs = list(value.items())
    elif isinstance(value, Iterable):
        entries = list(value)
        if all(isinstance(e, tuple | list) and len(e) == 2 for e in entries):
            pairs = [(e[0], e[1]) for e in entries]
    if pairs is None:
        raise ValueError(
            f"physics_dt_s must map backend names to steps (s), e.g. {{'pybullet': 0.001}}, "
            f"got {type(value).__name__} {value!r}"
        )
    steps: dict[str, float] = {}
    for key, dt in pairs:
        name = require_name("physics_dt_s key (a backend name)", key)
        field_name = f"physics_dt_s[{name!r}]"
        steps[name] = require_range(
            field_name,
            dt,  # type: ignore[arg-type]  # require_range refuses what is not a number
            0.0,
            control_dt_s,
            low_inclusive=False,
        )
        ratio = control_dt_s / steps[name]
        if abs(ratio - round(ratio)) > DT_MULTIPLE_TOLERANCE:
            n = math.ceil(ratio)
            raise ValueError(
                f"control_dt_s ({control_dt_s}) must be a multiple of {field_name} "
                f"({steps[name]:.6g}); e.g. {control_dt_s / n:.6g} ({n} steps per control "
                f"period)"
            )
    return tuple(sorted(steps.items()))


def _fitted(control_dt_s: float, longest_s: float) -> float:
    """The longest step that divides ``control_dt_s`` into equal steps no longer than
    ``longest_s`` (``longest_s`` itself where control_dt_s is a multiple of it)."""
    ratio = control_dt_s / longest_s
    if round(ratio) >= 1 and abs(ratio - round(ratio)) <= DT_MULTIPLE_TOLERANCE:
        return longest_s
    return control_dt_s / max(1, math.ceil(ratio))


@dataclass(frozen=True)
class SimulationSpec:
    """Time stepping: one control period for every backend, and each engine's own physics
    step within it."""

    control_dt_s: float = 0.05
    """Duration of one env step (s), in (0, 1]."""
    physics_dt_s: Mapping[str, float] | tuple[tuple[str, float], ...] = ()
    """Physics steps (s) chosen per backend, given as a mapping ``{backend name: step}`` (or
    (name, step) pairs) and stored as sorted read-only pairs. Each lies in
    (0, control_dt_s], and control_dt_s must be a multiple of it. A backend without an entry
    runs at its default (:data:`PHYSICS_DT_S` for the shipped engines, else the backend's
    own), its longest step: shortened to the fewest equal steps per control period where
    control_dt_s is not a multiple of it. Read one with :meth:`physics_dt_for`, all the
    shipped ones with :attr:`physics_steps`."""
    gravity_mps2: float = 9.81
    stiffness: ObjectStiffness = "engine"
    """How an engine maps the object's Young's modulus onto its coarse mesh, one of
    :data:`OBJECT_STIFFNESS`. ``"engine"`` (the default): the engine's own mapping
    (PyBullet's FEM, SAPIEN's springs matched to it), too stiff on the catalogue meshes (they
    squeeze 0.5-0.8x as far as the converged FEM); what every result here used.
    ``"reference"``: the modulus scaled by the backend's factor fitted against that FEM
    (:mod:`tactile_core.physics.calibration`), so a catalogue object squeezes like the reference
    within 15 % from 1 N to 5 % strain, at no extra cost per step. Not the default because
    the scripted baseline's width-based squeeze, tuned on the stiffer objects, then drops
    the softened box on SAPIEN; retuned to hold it, it breaks the stiffer uncalibrated mesh
    shapes (README, "Each engine calibrated"). Objects with no fitted factor (mesh files,
    generated shapes) get 1.0 either way."""
    object_contact_resolution_m: float | None = None
    """A quality setting: when set (m, in [0.001, 0.02]), every box and cylinder object that
    does not set its own ``ObjectSpec.contact_resolution_m`` is meshed graded, this fine
    under the robot's pads (their footprint as the patch) and as coarse as its
    ``mesh_resolution_m`` away from them (:func:`tactile_core.physics.grading.graded_object`).
    ``None``
    (the default): the objects' meshes as registered. With ``stiffness="reference"`` and
    0.008 (the base box and cylinder have factors fitted for it) their compression follows
    the FEM reference within 15 % from 1 N to 10 N on both engines, at 3-9x the cost of a
    step (README, "Graded simulation meshes": nodes, error and ms per step of each setting)."""

    def __post_init__(self) -> None:
        require_range("control_dt_s", self.control_dt_s, 0.0, 1.0, low_inclusive=False)
        require_choice("stiffness", self.stiffness, OBJECT_STIFFNESS)
        if self.object_contact_resolution_m is not None:
            require_range(
                "object_contact_resolution_m (m)", self.object_contact_resolution_m, 1e-3, 0.02
            )
        object.__setattr__(
            self, "physics_dt_s", _physics_steps(self.physics_dt_s, self.control_dt_s)
        )
        require_non_negative("gravity_mps2", self.gravity_mps2)

    def physics_dt_for(self, backend: str, default: float | None = None) -> float:
        """The physics step (s) that backend ``backend`` takes: its :attr:`physics_dt_s`
        entry; else its default from :data:`PHYSICS_DT_S`, else ``default`` (a third-party
        backend's own longest step), fitted to the control period. ``ValueError`` naming the
        backend when there is none of these."""
        given = dict(self._given_steps)
        if backend in given:
            return given[backend]
        longest = dict(PHYSICS_DT_S).get(backend, default)
        if longest is None:
            raise ValueError(
                f"SimulationSpec has no physics step for backend {backend!r} (it has "
                f"{', '.join(self.physics_steps)}); give one, physics_dt_s={{{backend!r}: "
                f"...}}, or pass the backend's own default"
            )
        field_name = f"the default physics step of backend {backend!r}"
        return _fitted(self.control_dt_s, require_positive(field_name, longest))

    def substeps_for(self, backend: str, default: float | None = None) -> int:
        """Physics steps per control period of backend ``backend`` (see
        :meth:`physics_dt_for`)."""
        return round(self.control_dt_s / self.physics_dt_for(backend, default))

    @property
    def _given_steps(self) -> tuple[tuple[str, float], ...]:
        # __post_init__ stored the given entries as sorted, checked pairs.
        assert isinstance(self.physics_dt_s, tuple)
        return self.physics_dt_s

    @property
    def physics_steps(self) -> dict[str, float]:
        """The step (s) of every shipped backend and of every backend given an entry (a new
        dict each call)."""
        names = sorted({*dict(PHYSICS_DT_S), *dict(self._given_steps)})
        return {name: self.physics_dt_for(name) for name in names}


@dataclass(frozen=True)
class SceneSpec:
    """Everything a backend loads for one episode."""

    robot: RobotSpec
    object: ObjectSpec
    simulation: SimulationSpec = field(default_factory=SimulationSpec)
    object_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Where the object's bottom-centre rests (m)."""
    object_yaw_rad: float = 0.0
    gripper_start_pose: tuple[float, ...] = (0.0, 0.0, 0.2, 0.0, 0.0, 0.0)
    """Initial TCP pose (x, y, z, roll, pitch, yaw) in metres and radians."""
    seed: int = 0

    def __post_init__(self) -> None:
        require_instance("robot", self.robot, RobotSpec)
        require_instance("object", self.object, ObjectSpec)
        require_instance("simulation", self.simulation, SimulationSpec)
        object.__setattr__(
            self,
            "object_position_m",
            require_vector("object_position_m", self.object_position_m, 3),
        )
        object.__setattr__(
            self,
            "gripper_start_pose",
            require_vector("gripper_start_pose", self.gripper_start_pose, 6),
        )
        object.__setattr__(
            self, "object_yaw_rad", require_finite("object_yaw_rad", self.object_yaw_rad)
        )
        require_int_range("seed", self.seed, 0)

"""The objects and robots of the paper's benchmark, registered by name.

Objects: two shapes (cylinder, box) at three sizes. The base size weighs 0.5 kg (the two
training objects), 0.8x size 0.25 kg, 1.2x size 2 kg (the paper's figures); each has its own
colour. Burst forces grow with the weight that the grip has to carry.

Register your own under the spec's name with :func:`register_object` / :func:`register_robot`
(on a spec, or as a decorator of a zero-argument function returning one), with
``OBJECTS.add(name, spec)``, or from another distribution through the ``tactile_grasp.objects``
and ``tactile_grasp.robots`` entry points (a spec, or such a function)::

    @register_object
    def soft_box() -> ObjectSpec:
        return replace(get_object("box"), name="soft_box", mass_kg=0.3)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from tactile_core.base.registry import ENTRY_POINT_PREFIX, Registry, require_named
from tactile_core.meshing import resolve_object
from tactile_core.specs import ArmSpec, GripperSpec, MaterialSpec, ObjectSpec, RobotSpec

ASSETS_DIR = Path(__file__).resolve().parents[1] / "assets"
ROBOTS_DIR = ASSETS_DIR / "robots"


def _call_factory(name: str, loaded: Any) -> Any:
    # An entry point may name the spec or a zero-argument function that builds it.
    if isinstance(loaded, (ObjectSpec, RobotSpec)) or not callable(loaded):
        return loaded
    return loaded()


OBJECTS: Registry[ObjectSpec] = Registry(
    "object",
    ObjectSpec,
    group=ENTRY_POINT_PREFIX + "objects",
    adapt=_call_factory,
    check=require_named("object"),
)
"""Registered objects by name (each under its spec's own name)."""
ROBOT_CHECKS: list[Callable[[RobotSpec], object]] = []
"""Run on every robot registered from now on (``register_robot``, ``ROBOTS.add``, entry
points), each raising ``ValueError``: what ``gym.make`` would refuse. The robot-file checks are
added by :mod:`tactile_core.scene.robot_checks` (the URDF reader sits above this module)."""
_require_robot_name = require_named("robot")


def _check_robot(name: str, robot: RobotSpec) -> None:
    _require_robot_name(name, robot)
    for check in ROBOT_CHECKS:
        check(robot)


ROBOTS: Registry[RobotSpec] = Registry(
    "robot",
    RobotSpec,
    group=ENTRY_POINT_PREFIX + "robots",
    adapt=_call_factory,
    check=_check_robot,
)
"""Registered robots by name (each under its spec's own name)."""


def _register_spec(registry: Registry[Any], item: Any, overwrite: bool) -> Any:
    spec = _call_factory("", item)
    if isinstance(spec, ObjectSpec):
        # Checked now, as gym.make would: a missing or unreadable mesh file is refused here,
        # and a mesh object of its own size is registered with that size.
        spec = resolve_object(spec)
    registry.add(getattr(spec, "name", repr(spec)), spec, overwrite=overwrite)
    return spec if isinstance(item, ObjectSpec | RobotSpec) else item  # a factory: itself


def register_object(spec: Any = None, *, overwrite: bool = False) -> Any:
    """Register an object under its spec's name.

    ``register_object(spec)`` returns the spec; ``@register_object`` (or
    ``@register_object(overwrite=True)``) on a zero-argument function returning an
    :class:`ObjectSpec` registers what the function returns, and returns the function
    unchanged. A taken name is refused unless ``overwrite``; anything but a spec is refused.
    The spec is resolved first (:func:`tactile_core.scene.resolve.resolve_object`): a mesh file
    that is missing or unreadable is refused here, and ``size_m=None`` is registered as the
    surface's own size (the returned spec is the registered one).
    """
    if spec is None:
        return lambda factory: _register_spec(OBJECTS, factory, overwrite)
    return _register_spec(OBJECTS, spec, overwrite)


def register_robot(spec: Any = None, *, overwrite: bool = False) -> Any:
    """:func:`register_object` for robots: a :class:`RobotSpec`, or as a decorator of a
    zero-argument function returning one. The robot's files are checked first, as ``gym.make``
    checks them (:data:`ROBOT_CHECKS`): a URDF the env would refuse is refused here."""
    if spec is None:
        return lambda factory: _register_spec(ROBOTS, factory, overwrite)
    return _register_spec(ROBOTS, spec, overwrite)


# Neo-Hookean mu ~3e4 Pa, lambda ~4.5e4 Pa: the soft material that PyBullet's FEM holds stably.
SOFT_SHELL = MaterialSpec(
    youngs_modulus_pa=7.8e4,
    poisson_ratio=0.3,
    friction=1.0,
    damping=0.01,
    burst_force_n=20.0,
    compression_limit=0.3,
)

_BASE_CYLINDER = (0.06, 0.06, 0.08)
_BASE_BOX = (0.055, 0.055, 0.08)
# (suffix, scale, mass kg, burst force N). The mesh resolution scales with the size so every
# object keeps about 80-110 FEM nodes (the cost of a PyBullet step grows with the node count).
_SIZES = (("", 1.0, 0.5, 20.0), ("_small", 0.8, 0.25, 12.0), ("_large", 1.2, 2.0, 50.0))
_BASE_RESOLUTION_M = 0.02
_COLOURS = {
    "cylinder": (0.85, 0.25, 0.25, 1.0),
    "cylinder_small": (0.95, 0.6, 0.2, 1.0),
    "cylinder_large": (0.6, 0.15, 0.5, 1.0),
    "box": (0.2, 0.45, 0.85, 1.0),
    "box_small": (0.25, 0.75, 0.35, 1.0),
    "box_large": (0.85, 0.8, 0.2, 1.0),
}

for _shape, _base in (("cylinder", _BASE_CYLINDER), ("box", _BASE_BOX)):
    for _suffix, _scale, _mass, _burst in _SIZES:
        _name = f"{_shape}{_suffix}"
        OBJECTS.add(
            _name,
            ObjectSpec(
                name=_name,
                shape=_shape,  # type: ignore[arg-type]
                size_m=tuple(round(s * _scale, 6) for s in _base),  # type: ignore[arg-type]
                mass_kg=_mass,
                material=replace(SOFT_SHELL, burst_force_n=_burst),
                color_rgba=_COLOURS[_name],
                mesh_resolution_m=max(_BASE_RESOLUTION_M, _BASE_RESOLUTION_M * _scale),
            ),
        )

TRAIN_OBJECTS: tuple[str, ...] = ("cylinder", "box")
"""The two objects used in training (and in the ``basic`` scenario)."""
UNSEEN_OBJECTS: tuple[str, ...] = ("cylinder_small", "box_small", "cylinder_large", "box_large")
"""The four objects seen only in the ``more_objects`` test scenario."""

# pad_size_m is the pad box of each file, given so that the registered specs hold it without
# reading the file; tactile_core.scene.resolve.resolve_robot checks it against the file.
GRIPPER_2F85 = GripperSpec(
    urdf="gripper_2f85/gripper_2f85.urdf",
    finger_joints=("left_finger_joint", "right_finger_joint"),
    pad_links=("left_pad", "right_pad"),
    base_link="palm",
    stroke_m=0.085,
    max_closing_speed_mps=0.05,
    force_limit_n=60.0,
    pad_size_m=(0.02, 0.04),
)

ROBOTS.add("floating_2f85", RobotSpec(name="floating_2f85", gripper=GRIPPER_2F85))
ROBOTS.add(
    "arm6_2f85",
    RobotSpec(
        name="arm6_2f85",
        gripper=GRIPPER_2F85,
        arm=ArmSpec(
            urdf="arm6_2f85/arm6_2f85.urdf",
            joints=(
                "shoulder_pan_joint",
                "shoulder_lift_joint",
                "elbow_joint",
                "wrist_1_joint",
                "wrist_2_joint",
                "wrist_3_joint",
            ),
            ee_link="palm",
            home_joint_positions_rad=(0.0, 0.26, 1.79, 0.0, 1.09, 0.0),
            base_position_m=(-0.4, 0.0, 0.0),
        ),
    ),
)


# The Franka Emika Panda arm with its hand (model files from pybullet_data, Apache-2.0; see
# assets/robots/panda/README.md), tactile pads added on the inner faces of the fingertips.
# The finger limits are the URDF's (travel 0.04 m, 20 N, 0.2 m/s per finger); the palm's
# underside (the hand's lowest face) lies 37.2 mm above the TCP.
GRIPPER_PANDA_HAND = GripperSpec(
    urdf="panda/panda.urdf",
    finger_joints=("panda_finger_joint1", "panda_finger_joint2"),
    pad_links=("panda_left_pad", "panda_right_pad"),
    base_link="panda_tcp",
    stroke_m=0.08,
    max_closing_speed_mps=0.2,
    force_limit_n=20.0,
    palm_height_m=0.0372,
    pad_size_m=(0.016, 0.018),
)

ROBOTS.add(
    "panda",
    RobotSpec(
        name="panda",
        gripper=GRIPPER_PANDA_HAND,
        arm=ArmSpec(
            urdf="panda/panda.urdf",
            joints=tuple(f"panda_joint{i}" for i in range(1, 8)),
            ee_link="panda_tcp",
            # TCP 0.2 m above the origin, fingers down, closing along the world x axis.
            home_joint_positions_rad=(0.0, 0.0463, 0.0, -2.3764, 0.0, 2.4227, 2.3562),
            base_position_m=(-0.5, 0.0, 0.0),
        ),
    ),
)


def get_object(name: str) -> ObjectSpec:
    """The registered object spec ``name`` (ValueError listing valid names otherwise)."""
    return OBJECTS.get(name)


def get_robot(name: str) -> RobotSpec:
    """The registered robot spec ``name`` (ValueError listing valid names otherwise)."""
    return ROBOTS.get(name)


def resolve_robot_file(path: str) -> Path:
    """A robot file path, relative to the robots asset folder unless absolute."""
    p = Path(path)
    return p if p.is_absolute() else ROBOTS_DIR / p

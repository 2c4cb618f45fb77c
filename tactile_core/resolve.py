"""Resolution of specs against their files, once, above the pure-data specs.

:mod:`tactile_core.specs` reads no file. What needs one is filled in and checked here:

- :func:`resolve_object`: a ``shape="mesh"`` object's surface exists (a file, or a registered
  generator) and ``size_m=None`` becomes the surface's own size;
- :func:`resolve_robot`: the gripper's ``pad_size_m`` is read from its URDF (the left pad
  link's box), or a given one checked against it.

The env resolves its robot and every object at construction, so ``gym.make`` raises the
``ValueError`` that names the file and the field; :func:`tactile_core.register_object`
resolves what it registers.
"""

from __future__ import annotations

from dataclasses import replace

from .catalogue import resolve_robot_file
from .meshing import resolve_object
from .specs import RobotSpec
from .urdf import PAD_SIZE_TOLERANCE_M, urdf_pad_size

__all__ = ["resolve_object", "resolve_robot"]


def resolve_robot(robot: RobotSpec) -> RobotSpec:
    """``robot`` with ``gripper.pad_size_m`` read from its URDF (the left pad link's box, in
    the pad frame, m) when it is ``None``, else checked against the file. ``ValueError``
    naming the file and its links when the pad links or their boxes are missing, or naming
    both sizes when a given one differs from the file's."""
    gripper = robot.gripper
    in_file = urdf_pad_size(gripper.urdf, gripper.pad_links)
    given = gripper.pad_size_m
    if given is None:
        return replace(robot, gripper=replace(gripper, pad_size_m=in_file))
    if any(abs(a - b) > PAD_SIZE_TOLERANCE_M for a, b in zip(given, in_file, strict=True)):
        raise ValueError(
            f"robot {robot.name!r}: gripper.pad_size_m {given} m differs from the box of pad "
            f"link {gripper.pad_links[0]!r} in {str(resolve_robot_file(gripper.urdf))!r}, "
            f"{in_file} m; set pad_size_m=None to read it from the file"
        )
    return robot

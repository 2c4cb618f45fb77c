"""Resolution of specs against their files, once, above the pure-data specs.

:mod:`tactile_core.specs` reads no file. What needs one is filled in and checked here:

- :func:`resolve_object`: a ``shape="mesh"`` object's surface exists (a file, or a registered
  generator) and ``size_m=None`` becomes the surface's own size;
- :func:`resolve_robot`: the gripper's ``pad_size_m`` is read from its URDF (the left pad
  link's box), or a given one checked against it;
- :func:`check_object_for_backend`: input an engine is known to hang on is refused.

The env resolves its robot and every object at construction, so ``gym.make`` raises the
``ValueError`` that names the file and the field; :func:`tactile_core.register_object`
resolves what it registers.
"""

from __future__ import annotations

from dataclasses import replace

from tactile_core.meshing import mesh_source, resolve_object, surface_parts
from tactile_core.physics.backend import backend_class
from tactile_core.scene.catalogue import resolve_robot_file
from tactile_core.scene.urdf import PAD_SIZE_TOLERANCE_M, urdf_pad_size
from tactile_core.specs import ObjectSpec, RobotSpec

__all__ = ["check_object_for_backend", "resolve_object", "resolve_robot"]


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


def check_object_for_backend(backend: str, spec: ObjectSpec) -> None:
    """Refuse a ``shape="mesh"`` object whose surface has more disjoint parts than backend
    ``backend`` declares it can load (its class attribute ``max_object_mesh_parts``; no such
    attribute: no limit). PyBullet declares 1: its soft-body loader spins for minutes, in an
    uninterruptible C call, on a closed surface of several parts. ``ValueError`` naming the
    object, its file, the count and what to do."""
    if spec.shape != "mesh":
        return
    cls = backend_class(backend)
    limit = getattr(cls, "max_object_mesh_parts", None)
    if limit is None:
        return
    parts = surface_parts(spec)
    if parts > limit:
        raise ValueError(
            f"object {spec.name!r} ({mesh_source(spec)}) is a surface of {parts} disjoint "
            f"parts, and backend {backend!r} loads at most {limit} per object "
            f"({cls.__name__}.max_object_mesh_parts; its soft-body loader does not return on "
            "more); register each part as an object of its own, or use another backend"
        )

"""Where the gripper can take an object, decided before any engine runs.

:class:`GraspLimits` reads from the robot's URDF (through :mod:`tactile_core.scene.urdf`, the
one reader) how far the finger and pad geometry reaches below the TCP (engine-free, fingers
open) and decides the grasp height and whether an object can be grasped at all
(:meth:`GraspLimits.refusal`): at the grasp height the pads must overlap its side over a least
contact height, with the fingertips clear of the floor (an object can be too low for that) and
the palm clear of its top (too tall, for a palm close to the TCP), and it must be narrower than
the open stroke.

The rest pose itself is :mod:`tactile_core.scene.rest_pose`; its functions are importable from here
too.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from tactile_core.base.geometry import transform_points
from tactile_core.scene.catalogue import ROBOTS

# re-exported: placement was their home, and callers import them here
from tactile_core.scene.rest_pose import (
    STABLE_TIE_TOLERANCE as STABLE_TIE_TOLERANCE,
)
from tactile_core.scene.rest_pose import rest_object as rest_object
from tactile_core.scene.rest_pose import rest_size_m
from tactile_core.scene.rest_pose import rest_transform as rest_transform
from tactile_core.scene.rest_pose import stable_rest_transform as stable_rest_transform
from tactile_core.scene.urdf import (
    finger_link_names,
    link_geometry_points,
    robot_file,
    tcp_link,
    urdf_link_names,
    urdf_link_poses,
)
from tactile_core.specs import ObjectSpec, RobotSpec

FLOOR_CLEARANCE_M = 0.003
"""Least height of the open fingertips above the floor at the grasp pose (m)."""
PALM_CLEARANCE_M = 0.005
"""Least gap between the palm's underside and the object's top at the grasp pose (m)."""
MIN_GRIP_DEPTH_M = 0.005
"""Where the palm bounds the grasp height (a tall object), the TCP (the pads' centre) must be
at least this far below the object's top (m), so that more than half of each pad's length
presses on the object."""
MIN_CONTACT_HEIGHT_M = 0.01
"""Least height over which the pads overlap the object at the grasp pose (m): a low object is
taken with the lower part of the pads (as a real parallel gripper takes a flat stone with its
fingertips), and is refused only when less than this of the pads' length reaches it."""
WIDTH_MARGIN_M = 0.005
"""The object's width along the closing axis must be at most the stroke minus this (m), so
that the open pads pass its sides on the way down."""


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
    palm's underside clears the object's top by ``palm_clearance_m``. At that height the pads
    must overlap the object by ``min_contact_height_m`` or more (a low object raised to the
    floor bound is taken with the pads' lower part), and where the palm bounds it the TCP
    (the pads' centre) must lie ``min_grip_depth_m`` or more below the object's top. An object
    is refused when the floor bound breaks the first (too low: below :attr:`min_height_m`),
    when the palm bound breaks the second (too tall: above :attr:`max_height_m`, which only a
    palm closer than ``palm_clearance_m + min_grip_depth_m`` above the TCP makes finite), or
    when its width along the closing axis exceeds ``stroke_m - width_margin_m`` (too wide).
    Objects are taken in their rest pose (:func:`rest_object`).
    """

    robot: str
    finger_reach_m: float
    palm_height_m: float
    stroke_m: float
    pad_reach_m: float = 0.0
    """Depth of the pads' lower edge below the TCP (m); 0: the pads end at the TCP."""
    min_contact_height_m: float = MIN_CONTACT_HEIGHT_M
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
            pad_reach_m=reach.pad_reach_m,
        )

    @property
    def pad_floor_height_m(self) -> float:
        """Height of the pads' lower edge above the floor at the lowest grasp height, the one
        that keeps the fingertips ``floor_clearance_m`` above the floor (m)."""
        return self.finger_reach_m + self.floor_clearance_m - self.pad_reach_m

    @property
    def min_height_m(self) -> float:
        """Lowest object the pads overlap by ``min_contact_height_m`` with the fingertips clear
        of the floor (m). An object lower than twice the lowest grasp height is taken at that
        height, with the pads' lower part: they overlap it from :attr:`pad_floor_height_m` up
        to its top."""
        return self.pad_floor_height_m + self.min_contact_height_m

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

    def refusal(self, obj: ObjectSpec, *, alternatives: bool = True) -> str | None:
        """Why the robot cannot grasp ``obj`` (with the numbers), or None if it can; for an
        object too low, with ``alternatives``, the message names the registered robots that
        can take it."""
        width, _, height = rest_size_m(obj)
        pose = "" if obj.shape != "mesh" else f" in its rest pose ({obj.rest_pose})"
        who = f"object {obj.name!r} is too {{}} for robot {self.robot!r}: "
        if height < self.min_height_m:
            others = robots_that_can_grasp(obj, exclude=self.robot) if alternatives else ()
            return who.format("low") + (
                f"its height size_m.z{pose} is {height:.4g} m, below the least "
                f"{self.min_height_m:.4g} m: the fingertips reach {self.finger_reach_m:.4g} m "
                f"below the TCP and must stay {self.floor_clearance_m:.4g} m above the floor, "
                f"so the pads' lower edge ({self.pad_reach_m:.4g} m below the TCP) is "
                f"{self.pad_floor_height_m:.4g} m above it, and the pads must overlap the object "
                f"by at least {self.min_contact_height_m:.4g} m; registered robots that can "
                f"take it: {', '.join(repr(n) for n in others) if others else 'none'}"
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


def robots_that_can_grasp(obj: ObjectSpec, exclude: str | None = None) -> tuple[str, ...]:
    """The registered robots (other than ``exclude``) whose grasp limits accept ``obj``, in
    name order; a robot whose URDF cannot be read is left out (it can take nothing)."""
    names = []
    for name in ROBOTS.names():
        if name == exclude:
            continue
        try:
            limits = grasp_limits(ROBOTS.get(name))
        except (ValueError, OSError):  # an unreadable or broken robot file: not a candidate
            continue
        if limits.refusal(obj, alternatives=False) is None:
            names.append(name)
    return tuple(names)

"""The checks a robot spec must pass to be registered: what ``gym.make`` would refuse.

``register_robot`` (and ``ROBOTS.add``, and robots from the ``tactile_grasp.robots`` entry
points) run every function of :data:`tactile_core.scene.catalogue.ROBOT_CHECKS` on the spec. The
catalogue cannot read robot files itself (the URDF reader sits above it), so this module, which
``import tactile_core`` loads, adds the file checks there: a robot whose file the env would
refuse is refused when it is registered, with the env's message, instead of at ``gym.make``.
"""

from __future__ import annotations

from tactile_core.scene.catalogue import ROBOT_CHECKS
from tactile_core.scene.placement import GraspLimits
from tactile_core.scene.resolve import resolve_robot
from tactile_core.scene.urdf import pad_geometry, robot_link_names
from tactile_core.specs import RobotSpec

__all__ = ["check_robot_files"]


def check_robot_files(robot: RobotSpec) -> None:
    """Engine-free checks the env runs on a robot at construction: its description file
    reads, the pad links and the TCP link exist and the pads carry boxes (their size is the
    gel pads', and a given ``gripper.pad_size_m`` must match it), and the fingers' reach
    below the TCP can be measured. ``ValueError`` naming the file, the field and what the
    file holds."""
    resolve_robot(robot)
    robot_link_names(robot)
    pad_geometry(robot)
    GraspLimits.for_robot(robot)


if check_robot_files not in ROBOT_CHECKS:
    ROBOT_CHECKS.append(check_robot_files)

"""Engine-free reading of robot description files (what the core needs before any engine)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from .catalogue import resolve_robot_file
from .specs import RobotSpec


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
    urdf = robot.arm.urdf if robot.arm is not None else robot.gripper.urdf
    return urdf_link_names(resolve_robot_file(urdf))


def finger_link_names(robot: RobotSpec) -> tuple[str, ...]:
    """The pad links and the child links of the finger joints (what reaches down to the
    object), read from the robot's description."""
    urdf = robot.arm.urdf if robot.arm is not None else robot.gripper.urdf
    file = resolve_robot_file(urdf)
    try:
        root = ET.parse(file).getroot()
    except (OSError, ET.ParseError) as err:
        raise ValueError(f"robot file {str(file)!r} cannot be read as URDF: {err}") from None
    children = []
    for joint in root.iter("joint"):
        child = joint.find("child")
        if joint.get("name") in robot.gripper.finger_joints and child is not None:
            children.append(str(child.get("link")))
    return tuple(dict.fromkeys([*robot.gripper.pad_links, *children]))

"""A robot to copy: a :class:`~tactile_core.RobotSpec` built from a robot description file.

A robot is data: a URDF (the gripper's, or an arm's that carries the gripper) and the spec that
names its finger joints, pad links and limits. To add yours: copy this file anywhere (it
imports only public names), set ``ROBOT_NAME``, point ``URDF_FILE`` at your URDF (an absolute
path; a relative one is read from the library's shipped robots folder) and set the fields of
:func:`robot` to what the file holds. Then register it, and check it::

    import tactile_core as tc
    import my_robot

    tc.register_robot(my_robot.robot())  # the URDF is checked now, as gym.make checks it
    env = gym.make("TactileGrasp-v0", robot=my_robot.ROBOT_NAME)  # or robot=my_robot.robot()

or let a package register it by entry point (a zero-argument function returning the spec)::

    [project.entry-points."tactile_grasp.robots"]
    my_2f85 = "my_package.my_robot:robot"

The file must follow the library's frames: the ``base_link`` frame is the TCP, midway between
the pad surfaces, fingers along -z, closing along x, the left finger on -x; each pad link has a
box whose +z face is the pad surface, +z pointing at the other pad (see
``tactile_core.scene.urdf.check_robot_urdf``). Importing this module registers nothing. As shipped,
it describes the library's own 2F-85-like gripper.
"""

from __future__ import annotations

from tactile_core import GripperSpec, RobotSpec

ROBOT_NAME = "template_2f85"
"""The registered name: the line a copy must change."""
URDF_FILE = "gripper_2f85/gripper_2f85.urdf"
"""Your robot's URDF: an absolute path, or relative to the library's shipped robots folder."""


def robot() -> RobotSpec:
    """The robot's spec; every field says what it must match in ``URDF_FILE``."""
    return RobotSpec(
        name=ROBOT_NAME,
        gripper=GripperSpec(
            urdf=URDF_FILE,
            # Prismatic joints, travel from fully open (0) towards the centre.
            finger_joints=("left_finger_joint", "right_finger_joint"),
            # Links with a box each, the tactile pads (left first).
            pad_links=("left_pad", "right_pad"),
            base_link="palm",  # the TCP frame
            stroke_m=0.085,  # pad surfaces apart with the jaws open (m)
            max_closing_speed_mps=0.05,  # per jaw (m/s)
            force_limit_n=60.0,  # per jaw drive (N)
            palm_height_m=0.045,  # the palm's underside above the TCP (m)
        ),
        # arm=ArmSpec(urdf=..., joints=(...), ee_link=..., home_joint_positions_rad=(...))
        # for a robot on an arm; None: a floating gripper.
    )

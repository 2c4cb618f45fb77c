"""A serial arm carrying the gripper, on SAPIEN: the robot's URDF (arm and hand in one file) as
a fixed-base articulation driven through its own joints, no floating base.

The TCP follows the commanded pose by inverse kinematics computed with SAPIEN's kinematics:
the articulation's Pinocchio model solves closed-loop IK (CLIK, damped least squares on the
TCP link's Jacobian) at every PhysX substep for the TCP pose interpolated along the control
period (straight line, slerp for the orientation), seeded with the previous solution so that
the arm stays on one branch (a redundant arm takes the least-norm step). The arm joints'
position drives get that solution as their targets and its rate as their velocity targets,
force-clamped at the URDF's effort limits. Gravity is off on the robot's links (a perfectly
gravity-compensated arm): the drives carry only the object and the contact forces.

The start posture is the IK solution of the start pose from the arm's home posture
(:attr:`tactile_core.specs.ArmSpec.home_joint_positions_rad`); a start pose that the arm cannot
reach is refused with ``ValueError``. The jaws are those of the floating gripper
(:class:`.gripper.GripperArticulation`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import sapien
import sapien.physx as physx
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from tactile_core.scene.urdf import urdf_joint_limits
from tactile_core.specs import RobotSpec

from .gripper import DriveGains, GripperArticulation, finger_drive_gains, load_urdf_builder

DEFAULT_EFFORT_NM = 100.0
"""Drive force limit (N m or N) of an arm joint whose URDF gives no effort limit."""


@dataclass(frozen=True)
class ArmGains:
    """Arm joint drives and IK settings (SI units)."""

    stiffness: float = 2.0e4
    """Joint position drives (N m/rad): ~0.5 mrad of sag under a 10 N m load."""
    damping: float = 400.0
    """Joint velocity drives (N m s/rad), about critical for ~2 kg m^2 at the shoulder."""
    ik_max_iterations: int = 100
    ik_tolerance: float = 1e-8
    """CLIK stops once the TCP pose error (se(3) norm) is below this."""
    ik_damping: float = 1e-6
    start_tolerance_m: float = 0.005
    """Largest TCP position error (m) of the start posture before the start pose is refused."""


def urdf_joint_efforts(urdf_path: Path) -> dict[str, float]:
    """``{joint: effort limit}`` of the joints of a URDF that declare a positive one."""
    limits = urdf_joint_limits(urdf_path)
    # nan (no limit or no effort given) compares False: those joints are left out.
    return {name: v["effort"] for name, v in limits.items() if v["effort"] > 0}


class ArmGripper(GripperArticulation):
    """The arm + gripper articulation with the same command interface as the floating gripper
    (:meth:`base_target`, :meth:`plan_base`, :meth:`track_base`, jaws, poses): here the "base
    target" is the TCP pose itself."""

    def __init__(
        self,
        scene: sapien.Scene,
        urdf_path: Path,
        robot: RobotSpec,
        material: physx.PhysxMaterial,
        collision_groups: list[int],
        start_pose: NDArray[np.float64],
        root_collision_groups: list[int] | None = None,
        gains: DriveGains | None = None,
        arm_gains: ArmGains | None = None,
        solver_iterations: tuple[int, int] = (20, 1),
        substep_s: float | None = None,
    ) -> None:
        if robot.arm is None:
            raise ValueError(f"robot {robot.name!r} has no arm (RobotSpec.arm is None)")
        arm = robot.arm
        self.robot = robot
        self.spec = robot.gripper
        self.gains = gains or DriveGains()
        self.arm_gains = arm_gains or ArmGains()
        builder = load_urdf_builder(scene, urdf_path, material)
        names = [lb.name for lb in builder.link_builders]
        for field_name, wanted in (
            ("arm.ee_link", (arm.ee_link,)),
            ("gripper.pad_links", tuple(self.spec.pad_links)),
        ):
            missing = [n for n in wanted if n not in names]
            if missing:
                raise ValueError(f"{field_name} {missing} not found in {urdf_path}; links: {names}")
        for lb in builder.link_builders:
            groups = collision_groups
            if lb.parent is None and root_collision_groups is not None:
                groups = root_collision_groups
            # Keep the loader's ignore-group words (SRDF pairs), set what collides with what.
            lb.collision_groups = [*groups[:2], *lb.collision_groups[2:]]
        self.articulation = builder.build(fix_root_link=True)
        self.articulation.set_root_pose(sapien.Pose(p=np.asarray(arm.base_position_m)))
        self.articulation.set_solver_position_iterations(solver_iterations[0])
        self.articulation.set_solver_velocity_iterations(solver_iterations[1])
        for link in self.articulation.links:
            link.set_disable_gravity(True)

        self._active = self.articulation.active_joints
        joints = {j.name: j for j in self._active}
        for field_name, wanted in (
            ("arm.joints", tuple(arm.joints)),
            ("gripper.finger_joints", tuple(self.spec.finger_joints)),
        ):
            missing = [n for n in wanted if n not in joints]
            if missing:
                raise ValueError(
                    f"{field_name} {missing} not found in {urdf_path}; movable joints: "
                    f"{list(joints)}"
                )
        self.arm_joints = [joints[n] for n in arm.joints]
        self.finger_joints = [joints[n] for n in self.spec.finger_joints]
        self._arm_idx = [self._active.index(j) for j in self.arm_joints]
        self._finger_idx = [self._active.index(j) for j in self.finger_joints]
        links = {link.name: link for link in self.articulation.links}
        self.palm = links[arm.ee_link]
        self.pads = [links[n] for n in self.spec.pad_links]
        self.fingers = [lk.parent for lk in self.pads]
        self.visual_links = list(self.articulation.links)

        g = self.arm_gains
        efforts = urdf_joint_efforts(urdf_path)
        for j in self.arm_joints:
            j.set_drive_properties(g.stiffness, g.damping, efforts.get(j.name, DEFAULT_EFFORT_NM))
        limits = np.asarray(self.articulation.get_qlimits(), dtype=np.float64).reshape(-1, 2)
        self._q_low = limits[self._arm_idx, 0]
        self._q_high = limits[self._arm_idx, 1]

        self._model = self.articulation.create_pinocchio_model()
        self._tcp_index = [lk.name for lk in self.articulation.links].index(arm.ee_link)
        mask = np.zeros(self.articulation.dof, dtype=np.int32)
        mask[self._arm_idx] = 1
        self._mask = mask
        base = np.eye(4)
        base[:3, 3] = arm.base_position_m
        self._base_inv = np.linalg.inv(base)

        home = np.zeros(self.articulation.dof)
        home[self._arm_idx] = arm.home_joint_positions_rad
        q = self._ik(start_pose, home)
        self._model.compute_forward_kinematics(q)
        reached = base @ self._model.get_link_pose(self._tcp_index).to_transformation_matrix()
        miss = float(np.linalg.norm(reached[:3, 3] - start_pose[:3, 3]))
        if miss > g.start_tolerance_m:
            raise ValueError(
                f"gripper start pose {np.round(start_pose[:3, 3], 4).tolist()} is out of reach "
                f"of robot {robot.name!r} (base at {arm.base_position_m}): the arm ends "
                f"{1e3 * miss:.1f} mm away"
            )
        self.articulation.set_qpos(q.astype(np.float32))
        self.articulation.set_qvel(np.zeros(self.articulation.dof, dtype=np.float32))
        self._q = q
        self._pose = np.array(start_pose, dtype=np.float64)
        self._fraction = 0.0
        self._set_arm_targets(q[self._arm_idx], np.zeros(len(self._arm_idx)))
        self._init_jaws(*finger_drive_gains(self.gains, self.spec, substep_s))

    # -- kinematics ---------------------------------------------------------------------------

    def _ik(self, pose: NDArray[np.float64], seed: NDArray[np.float64]) -> NDArray[np.float64]:
        """Joint positions (all dofs; only the arm's change) that put the TCP at ``pose``."""
        g = self.arm_gains
        rel = self._base_inv @ pose
        q, _, _ = self._model.compute_inverse_kinematics(
            self._tcp_index,
            sapien.Pose(rel.astype(np.float32)),
            initial_qpos=seed,
            active_qmask=self._mask,
            eps=g.ik_tolerance,
            max_iterations=g.ik_max_iterations,
            dt=1.0,
            damp=g.ik_damping,
        )
        q = np.asarray(q, dtype=np.float64).copy()
        q[self._arm_idx] = np.clip(q[self._arm_idx], self._q_low, self._q_high)
        return q

    def _set_arm_targets(self, q: NDArray[np.float64], qd: NDArray[np.float64]) -> None:
        for j, target, vel in zip(self.arm_joints, q, qd, strict=True):
            j.set_drive_target(float(target))
            j.set_drive_velocity_target(float(vel))

    def arm_q(self) -> NDArray[np.float64]:
        """Measured arm joint positions (rad), base to tip."""
        return np.asarray(self.articulation.get_qpos(), dtype=np.float64)[self._arm_idx]

    # -- command interface (as FloatingGripper) -----------------------------------------------

    def base_target(self) -> NDArray[np.float64]:
        """The TCP pose targeted at the last substep (where the next move starts)."""
        return self._pose.copy()

    def plan_base(self, target_pose: NDArray[np.float64]) -> NDArray[np.float64]:
        """The end of the next move: the commanded TCP pose itself."""
        return np.array(target_pose, dtype=np.float64)

    def track_base(
        self, start: NDArray[np.float64], end: NDArray[np.float64], fraction: float, period: float
    ) -> None:
        """Aim the arm at the IK solution of the TCP pose a ``fraction`` of the way from
        ``start`` to ``end`` (a move lasting ``period`` seconds), with the solution's rate
        since the previous substep as the drives' velocity target."""
        step = fraction - self._fraction if fraction > self._fraction else fraction
        self._fraction = 0.0 if fraction >= 1.0 else fraction
        pose = _interpolate(start, end, fraction)
        q = self._ik(pose, self._q)
        dt = max(step * period, 1e-9)
        self._set_arm_targets(q[self._arm_idx], (q - self._q)[self._arm_idx] / dt)
        self._q = q
        self._pose = pose


def _interpolate(
    start: NDArray[np.float64], end: NDArray[np.float64], fraction: float
) -> NDArray[np.float64]:
    """The pose a ``fraction`` of the way from ``start`` to ``end`` (lerp + slerp)."""
    out = np.eye(4)
    out[:3, 3] = start[:3, 3] + fraction * (end[:3, 3] - start[:3, 3])
    r0 = Rotation.from_matrix(start[:3, :3])
    delta = (r0.inv() * Rotation.from_matrix(end[:3, :3])).as_rotvec()
    out[:3, :3] = (r0 * Rotation.from_rotvec(fraction * delta)).as_matrix()
    return out

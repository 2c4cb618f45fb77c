"""A serial arm that carries the gripper: the TCP follows its target by inverse kinematics.

Every physics step the TCP target (interpolated over the control period) is turned into arm
joint targets by PyBullet's damped-least-squares IK, seeded by the current joint state and
pulled towards the home posture in the null space (so the arm stays in one elbow branch), and
the joints track them with position-controlled motors of the URDF's effort limits.
"""

from __future__ import annotations

import numpy as np
import pybullet as p
from numpy.typing import NDArray

from tactile_core.specs import ArmSpec

from .gripper import link_frame, pos_quat, require_names

IK_ITERATIONS = 30
IK_RESIDUAL_M = 1e-5
PLACE_ROUNDS = 20
"""IK rounds (each ending with a joint reset) to put the arm exactly at its start pose."""
POSITION_GAIN = 0.3
VELOCITY_GAIN = 1.0


class ArmDrive:
    """Position-controlled IK tracking of the TCP for an arm + gripper body."""

    def __init__(
        self,
        client: int,
        body: int,
        arm: ArmSpec,
        tcp_link: int,
        joints: dict[str, int],
        urdf: str,
    ) -> None:
        self.client = client
        self.body = body
        self.tcp_link = tcp_link
        self.arm_joints = require_names("arm joints", arm.joints, joints, urdf)
        # calculateInverseKinematics works on every movable joint in index order (fingers
        # included); remember where the arm's joints sit in that list.
        movable: list[int] = []
        lower, upper, efforts = [], [], {}
        for j in range(p.getNumJoints(body, physicsClientId=client)):
            info = p.getJointInfo(body, j, physicsClientId=client)
            if info[2] == p.JOINT_FIXED:
                continue
            movable.append(j)
            lo, hi = float(info[8]), float(info[9])
            if hi < lo:  # no limit in the URDF
                lo, hi = -2 * np.pi, 2 * np.pi
            lower.append(lo)
            upper.append(hi)
            efforts[j] = float(info[10]) if info[10] > 0 else 100.0
        self.dof_of = {j: k for k, j in enumerate(movable)}
        self.arm_dofs = [self.dof_of[j] for j in self.arm_joints]
        self.lower = lower
        self.upper = upper
        self.ranges = [hi - lo for lo, hi in zip(lower, upper, strict=True)]
        home = np.zeros(len(movable))
        home[self.arm_dofs] = arm.home_joint_positions_rad
        self.home = home.tolist()
        self.forces = [efforts[j] for j in self.arm_joints]

    def _ik(self, pos: list[float], quat: list[float], null_space: bool) -> NDArray[np.float64]:
        # A 6-joint arm has no null space for a full pose target, so the rest-pose pull only
        # picks the elbow branch when starting from home; afterwards it would bias the
        # solution by about a millimetre, and plain damped least squares seeded by the
        # current joints stays on the branch.
        extra = (
            {
                "lowerLimits": self.lower,
                "upperLimits": self.upper,
                "jointRanges": self.ranges,
                "restPoses": self.home,
            }
            if null_space
            else {}
        )
        sol = p.calculateInverseKinematics(
            self.body,
            self.tcp_link,
            pos,
            quat,
            maxNumIterations=IK_ITERATIONS,
            residualThreshold=IK_RESIDUAL_M,
            physicsClientId=self.client,
            **extra,
        )
        q = np.asarray(sol, dtype=np.float64)[self.arm_dofs]
        lo = np.asarray(self.lower)[self.arm_dofs]
        hi = np.asarray(self.upper)[self.arm_dofs]
        return np.clip(q, lo, hi)

    def place(self, tcp_pose: NDArray[np.float64]) -> float:
        """Reset the arm (from home) to the IK solution of ``tcp_pose``; returns the
        remaining TCP position error (m)."""
        for j, q in zip(self.arm_joints, self.home_arm(), strict=True):
            p.resetJointState(self.body, j, q, 0.0, physicsClientId=self.client)
        pos, quat = pos_quat(tcp_pose)
        for k in range(PLACE_ROUNDS):
            q = self._ik(pos, quat, null_space=k < PLACE_ROUNDS // 2)
            for j, qj in zip(self.arm_joints, q, strict=True):
                p.resetJointState(self.body, j, float(qj), 0.0, physicsClientId=self.client)
        self._command(q)
        reached = link_frame(self.body, self.tcp_link, self.client)
        return float(np.linalg.norm(reached[:3, 3] - tcp_pose[:3, 3]))

    def home_arm(self) -> list[float]:
        return [self.home[k] for k in self.arm_dofs]

    def track(self, pos: list[float], quat: list[float]) -> None:
        """Aim the arm joints at the IK solution of one TCP pose."""
        self._command(self._ik(pos, quat, null_space=False))

    def _command(self, q: NDArray[np.float64]) -> None:
        p.setJointMotorControlArray(
            self.body,
            self.arm_joints,
            p.POSITION_CONTROL,
            targetPositions=q.tolist(),
            forces=self.forces,
            positionGains=[POSITION_GAIN] * len(q),
            velocityGains=[VELOCITY_GAIN] * len(q),
            physicsClientId=self.client,
        )

"""The two-jaw gripper: name lookup, jaw drive, floating-base drive and link frames (the core
reads the visuals from the URDF and poses them with these frames).

Jaw drive. PyBullet's built-in joint motors (velocity or position control) stop pushing once a
soft body resists, so they never squeeze it. The jaws therefore run a hand-written servo on
torque control, evaluated every physics step: a position target integrates the commanded
speed, and a PD law on (target - position, speed - velocity) gives the jaw force, clamped at
the gripper's force limit. The target may lead the measured position by at most
``WINDUP_M``, so a blocked jaw presses with at most ``KP * WINDUP_M`` (chosen >= the force
limit: full-speed closing squeezes until the clamp) and a zero command keeps the force that
was reached, while free jaws hold their opening. Both jaws get the same command and the same
gains, so at rest on an object their forces are equal (symmetric control, no gear joint).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

JAW_MASS_KG = 0.06
"""Finger + pad mass of one jaw in the project's 2F-85 URDF (kg); the default of the servo
gains (the backend passes each robot's own, read from the loaded body)."""
WINDUP_M = 0.003
"""Largest lead of the jaw target over the measured position (m)."""
JAW_DAMPING_RATIO = 0.7


def pose_from_pos_quat(pos: tuple[float, ...], quat: tuple[float, ...]) -> NDArray[np.float64]:
    """4x4 transform from a PyBullet position and (x, y, z, w) quaternion."""
    m = np.eye(4)
    m[:3, :3] = np.asarray(p.getMatrixFromQuaternion(quat), dtype=np.float64).reshape(3, 3)
    m[:3, 3] = pos
    return m


def joint_and_link_indices(body: int, client: int) -> tuple[dict[str, int], dict[str, int]]:
    """Name -> joint index and name -> link index (the base link is -1)."""
    joints: dict[str, int] = {}
    links: dict[str, int] = {p.getBodyInfo(body, physicsClientId=client)[0].decode(): -1}
    for j in range(p.getNumJoints(body, physicsClientId=client)):
        info = p.getJointInfo(body, j, physicsClientId=client)
        joints[info[1].decode()] = j
        links[info[12].decode()] = j
    return joints, links


def require_names(kind: str, names: tuple[str, ...], table: dict[str, int], urdf: str) -> list[int]:
    """Indices of ``names``, or a ValueError that lists what the URDF has."""
    missing = [n for n in names if n not in table]
    if missing:
        raise ValueError(
            f"{kind} {missing} not found in {urdf}; it has: {', '.join(sorted(table))}"
        )
    return [table[n] for n in names]


def link_frame(body: int, link: int, client: int) -> NDArray[np.float64]:
    """World pose of a link's URDF frame (not its inertial frame); ``link=-1`` is the base."""
    if link == -1:
        pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=client)
        com = pose_from_pos_quat(pos, quat)
        info = p.getDynamicsInfo(body, -1, physicsClientId=client)
        inertial = pose_from_pos_quat(info[3], info[4])
        # PyBullet reports the base at its centre of mass; undo the URDF inertial offset.
        return com @ np.linalg.inv(inertial)
    state = p.getLinkState(body, link, computeForwardKinematics=1, physicsClientId=client)
    return pose_from_pos_quat(state[4], state[5])


def link_frames(body: int, client: int) -> NDArray[np.float64]:
    """(1 + J, 4, 4): the base frame then every link frame, in PyBullet link order."""
    n = p.getNumJoints(body, physicsClientId=client)
    out = np.empty((n + 1, 4, 4))
    out[0] = link_frame(body, -1, client)
    if n:
        states = p.getLinkStates(
            body, list(range(n)), computeForwardKinematics=1, physicsClientId=client
        )
        for j, s in enumerate(states):
            out[j + 1] = pose_from_pos_quat(s[4], s[5])
    return out


def jaw_mass_kg(body: int, finger_links: tuple[int, int], client: int) -> float:
    """Mass (kg) that one jaw's drive moves: the finger link and the links fixed to it (the
    pad), left jaw; rounded to the milligram so equal URDF masses give equal gains."""
    links = {finger_links[0]}
    for j in range(p.getNumJoints(body, physicsClientId=client)):
        info = p.getJointInfo(body, j, physicsClientId=client)
        if info[2] == p.JOINT_FIXED and info[16] in links:
            links.add(j)
    mass = sum(p.getDynamicsInfo(body, k, physicsClientId=client)[0] for k in links)
    return round(float(mass), 6)


@dataclass
class JawDrive:
    """Symmetric torque-controlled servo on the two prismatic finger joints."""

    client: int
    body: int
    joints: tuple[int, int]
    travel_m: float
    force_limit_n: float
    dt_s: float
    jaw_mass_kg: float = JAW_MASS_KG
    """Mass that one jaw drive moves (kg): the servo gains are set for it."""

    def __post_init__(self) -> None:
        # Stiff enough that a blocked jaw reaches the force clamp within the wind-up limit,
        # but an explicit PD on a 60 g jaw is only stable for omega * dt < 2: cap there (with
        # margin) and let the wind-up grow instead, so the clamp stays reachable.
        kp_max = (1.5 / self.dt_s) ** 2 * self.jaw_mass_kg
        self.kp = min(1.2 * self.force_limit_n / WINDUP_M, kp_max)
        self.kd = 2.0 * JAW_DAMPING_RATIO * np.sqrt(self.kp * self.jaw_mass_kg)
        self.windup_m = max(WINDUP_M, 1.2 * self.force_limit_n / self.kp)
        # Built-in velocity motors are on by default and would fight the torque drive.
        p.setJointMotorControlArray(
            self.body,
            list(self.joints),
            p.VELOCITY_CONTROL,
            forces=[0.0, 0.0],
            physicsClientId=self.client,
        )
        self.target = np.zeros(2)
        self.force = np.zeros(2)

    def read(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(positions, velocities) of the two jaws, travel from open (m, m/s)."""
        states = p.getJointStates(self.body, list(self.joints), physicsClientId=self.client)
        return (np.array([states[0][0], states[1][0]]), np.array([states[0][1], states[1][1]]))

    def reset(self) -> None:
        q, _ = self.read()
        self.target = q.copy()
        self.force = np.zeros(2)

    def apply(self, speed_mps: float) -> None:
        """Integrate the target by one physics step and set the clamped jaw forces."""
        q, v = self.read()
        target = self.target + speed_mps * self.dt_s
        lo = np.maximum(q - self.windup_m, 0.0)
        hi = np.minimum(q + self.windup_m, self.travel_m)
        clipped = np.clip(target, lo, hi)
        # A saturated target does not move, so it asks for no speed either.
        v_ref = np.where(clipped == target, speed_mps, 0.0)
        self.target = clipped
        force = self.kp * (clipped - q) + self.kd * (v_ref - v)
        self.force = np.clip(force, -self.force_limit_n, self.force_limit_n)
        p.setJointMotorControlArray(
            self.body,
            list(self.joints),
            p.TORQUE_CONTROL,
            forces=self.force.tolist(),
            physicsClientId=self.client,
        )


class FloatingBase:
    """Drives a free gripper base along a pose path with a fixed constraint to the world."""

    MAX_FORCE_N = 2000.0
    """Constraint force limit: enough to carry the 2 kg objects at lift accelerations."""

    def __init__(self, client: int, body: int, tcp_pose: NDArray[np.float64]) -> None:
        self.client = client
        self.body = body
        info = p.getDynamicsInfo(body, -1, physicsClientId=client)
        # Constraint frames are given in the base's centre-of-mass frame: the TCP (URDF base
        # frame) sits at the inverse of the inertial offset there.
        inertial_inv = np.linalg.inv(pose_from_pos_quat(info[3], info[4]))
        pos, quat = pos_quat(inertial_inv)
        tpos, tquat = pos_quat(tcp_pose)
        self.cid = p.createConstraint(
            body,
            -1,
            -1,
            -1,
            p.JOINT_FIXED,
            [0, 0, 0],
            parentFramePosition=pos,
            childFramePosition=tpos,
            parentFrameOrientation=quat,
            childFrameOrientation=tquat,
            physicsClientId=client,
        )
        p.changeConstraint(self.cid, maxForce=self.MAX_FORCE_N, physicsClientId=client)

    def set_target(self, pos: list[float], quat: list[float]) -> None:
        """Move the constraint's world frame to the TCP pose (position, x-y-z-w quaternion)."""
        p.changeConstraint(
            self.cid,
            jointChildPivot=pos,
            jointChildFrameOrientation=quat,
            maxForce=self.MAX_FORCE_N,
            physicsClientId=self.client,
        )


def pos_quat(m: NDArray[np.float64]) -> tuple[list[float], list[float]]:
    """Position and (x, y, z, w) quaternion lists of a 4x4 transform, as PyBullet takes them."""
    return m[:3, 3].tolist(), Rotation.from_matrix(m[:3, :3]).as_quat().tolist()

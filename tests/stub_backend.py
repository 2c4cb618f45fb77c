"""Backends that the conformance kit must tell apart (tests/test_conformance_kit.py).

:class:`StubBackend` implements the Protocol with no physics: kinematic jaws at the clamped
speed, the object a rigid set of nodes that never moves, a constant force on a jaw past the
object's side. It passes every interface check of ``tactile_core.testing`` and no physics one.
:class:`ToyPhysicsBackend` adds physics in closed form (gravity, a linear spring per jaw
clamped at the force limit, nodes pushed in by the pads, carrying when gripped); it passes
every check, so a variant that breaks one law fails exactly that law's check.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

import tactile_core as tc
from tactile_core import BackendState, GripperCommand, SceneSpec
from tactile_core.base.geometry import pose_from_rpy
from tactile_core.physics.backend import pad_gap

LINKS = ("palm", "left_pad", "right_pad")


class StubBackend:
    name: ClassVar[str] = "stub"

    def load(self, scene: SceneSpec) -> None:
        self.scene, g = scene, scene.robot.gripper
        self.rest = tc.tetrahedralize(scene.object).vertices + scene.object_position_m
        self.nodes = self.rest.copy()
        self.tcp = pose_from_rpy(scene.gripper_start_pose[:3], scene.gripper_start_pose[3:])
        self.travel, self.speed, self.time_s = np.zeros(2), np.zeros(2), 0.0
        self.contact_travel = (g.stroke_m - scene.object.rest_width_m) / 2

    def speed_limit(self) -> float:
        return self.scene.robot.gripper.max_closing_speed_mps

    def jaw_limit(self) -> np.ndarray:
        return np.full(2, self.scene.robot.gripper.max_finger_travel_m)

    def forces(self) -> np.ndarray:
        low, high = self.nodes[:, 2].min(), self.nodes[:, 2].max()
        between = low <= self.tcp[2, 3] <= high  # the pads are level with the object
        touching = between & (self.travel > self.contact_travel)
        return np.where(touching, 0.5 * self.scene.robot.gripper.force_limit_n, 0.0)

    def move_object(self, dt: float) -> None:
        """The object never moves."""

    def step(self, command: GripperCommand) -> None:
        dt, vmax = self.scene.simulation.control_dt_s, self.speed_limit()
        speed = float(np.clip(command.finger_speed_mps, -vmax, vmax))
        before = self.travel.copy()
        self.travel = np.clip(self.travel + speed * dt, 0.0, self.jaw_limit())
        self.speed = (self.travel - before) / dt
        self.tcp = np.array(command.tcp_target, dtype=float)
        self.move_object(dt)
        self.time_s += dt

    def pad_poses(self) -> np.ndarray:
        g, x, z = self.scene.robot.gripper, self.tcp[:3, 0], self.tcp[:3, 2]
        poses = np.repeat(np.eye(4)[None], 2, axis=0)
        for i, sign in enumerate((-1.0, 1.0)):  # +z towards the other jaw, +y to the palm
            normal = -sign * x
            poses[i, :3, :3] = np.column_stack([np.cross(z, normal), z, normal])
            poses[i, :3, 3] = self.tcp[:3, 3] + sign * (g.stroke_m / 2 - self.travel[i]) * x
        return poses

    def state(self) -> BackendState:
        pads = self.pad_poses()
        return BackendState(
            time_s=self.time_s,
            tcp_pose=self.tcp.copy(),
            finger_positions_m=self.travel.copy(),
            finger_velocities_mps=self.speed.copy(),
            pad_gap_m=pad_gap(pads, self.tcp),
            pad_forces_n=self.forces(),
            pad_poses=pads,
            link_poses=np.stack([self.tcp, pads[0], pads[1]]),
            object_vertices=self.nodes.copy(),
            object_com=self.nodes.mean(axis=0),
        )

    def link_names(self) -> list[str]:
        return list(LINKS)

    def close(self) -> None:
        self.scene = None


class ToyPhysicsBackend(StubBackend):
    """Physics in closed form: each jaw pushes with ``stiffness_npm`` x (travel past the
    object's side), clamped at the force limit, and stalls there; the nodes cannot pass a pad;
    gripped by both jaws the object moves with the TCP, otherwise gravity (the scene's) pulls
    it down to the floor."""

    name: ClassVar[str] = "toy_physics"
    stiffness_npm: ClassVar[float] = 2000.0
    hold_force_n: ClassVar[float] = 0.5

    def load(self, scene: SceneSpec) -> None:
        super().load(scene)
        self.lift, self.fall_speed, self.held_at = 0.0, 0.0, None

    def force_limit(self) -> float:
        return self.scene.robot.gripper.force_limit_n

    def jaw_limit(self) -> np.ndarray:
        # A jaw stalls where its spring force reaches the clamp.
        stall = self.contact_travel + self.force_limit() / self.stiffness_npm
        return np.minimum(super().jaw_limit(), stall if self.level() else np.inf)

    def level(self) -> bool:
        return bool(self.nodes[:, 2].min() <= self.tcp[2, 3] <= self.nodes[:, 2].max())

    def forces(self) -> np.ndarray:
        passed = (self.travel - self.contact_travel) if self.level() else np.zeros(2)
        return np.clip(self.stiffness_npm * passed, 0.0, self.force_limit())

    def gravity(self) -> float:
        return self.scene.simulation.gravity_mps2

    def move_object(self, dt: float) -> None:
        if (self.forces() > self.hold_force_n).all():
            if self.held_at is None:
                self.held_at = self.tcp[2, 3] - self.lift
            self.lift, self.fall_speed = self.tcp[2, 3] - self.held_at, 0.0
        else:
            self.held_at = None
            self.fall_speed += self.gravity() * dt  # semi-implicit Euler: exact parabola
            self.lift -= self.fall_speed * dt
            if self.rest[:, 2].min() + self.lift < 0.0:
                self.lift, self.fall_speed = -self.rest[:, 2].min(), 0.0
        nodes = self.rest + [0.0, 0.0, self.lift]
        # No node inside a pad: the pads push the object's sides in.
        half_gap = self.scene.robot.gripper.stroke_m / 2 - self.travel
        x = nodes[:, 0] - self.tcp[0, 3]
        if self.level():
            nodes[:, 0] = self.tcp[0, 3] + np.clip(x, -half_gap[0], half_gap[1])
        self.nodes = nodes

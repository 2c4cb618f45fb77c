"""A kinematic backend for fast env tests: no physics, outcomes known in closed form.

The TCP goes exactly where it is commanded; each jaw moves at the commanded speed until the
stroke ends. The object is rigid (its tetrahedral mesh, never deformed). A jaw that has moved
``d`` past the object's side pushes with ``stiffness_npm * d`` newtons, clamped at the gripper's
force limit. While both jaws push more than ``HOLD_FORCE_N`` the object moves rigidly with the
TCP; otherwise it rests on the floor where it is. So an open gripper drops it at the first lift
step, a closing one breaks it at a step computable from the stroke, width, speed and stiffness.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

import tactile_core as tc
from tactile_core import BackendState, GripperCommand, SceneSpec
from tactile_core.base.geometry import pose_from_rpy
from tactile_core.meshing import object_mesh
from tactile_core.physics.backend import pad_gap, require_command
from tactile_core.scene.urdf import robot_file, urdf_link_poses

HOLD_FORCE_N = 0.5
LINKS = ("palm", "left_finger", "left_pad", "right_finger", "right_pad")
"""The links of the shipped 2F-85 gripper file (and of robots made from it): the core draws
their URDF visuals at the poses reported here."""


class KinematicBackend:
    name: ClassVar[str] = "kinematic"
    stiffness_npm: ClassVar[float] = 2000.0

    def __init__(self) -> None:
        self.scene: SceneSpec | None = None

    def load(self, scene: SceneSpec) -> None:
        self.scene = scene
        obj = scene.object
        self.rest_nodes = object_mesh(obj).vertices + np.asarray(scene.object_position_m)
        # Each finger is rigidly fixed to its pad: its frame in the pad's, from the URDF.
        frames = urdf_link_poses(robot_file(scene.robot))
        self.finger_in_pad = [
            np.linalg.inv(frames[pad]) @ frames[finger]
            for finger, pad in (("left_finger", "left_pad"), ("right_finger", "right_pad"))
        ]
        self.nodes = self.rest_nodes.copy()
        self.tcp = pose_from_rpy(scene.gripper_start_pose[:3], scene.gripper_start_pose[3:])
        self.travel = np.zeros(2)
        self.speed = np.zeros(2)
        self.half_width_m = obj.rest_width_m / 2.0
        self.time_s = 0.0
        self.held_offset: np.ndarray | None = None

    def _forces(self) -> np.ndarray:
        g = self.scene.robot.gripper
        # How far each pad face has passed the object's side (0 until it touches).
        passed = self.travel - (g.stroke_m / 2.0 - self.half_width_m)
        return np.clip(self.stiffness_npm * passed, 0.0, g.force_limit_n)

    def step(self, command: GripperCommand) -> None:
        command = require_command(command)
        g = self.scene.robot.gripper
        dt = self.scene.simulation.control_dt_s
        speed = float(
            np.clip(command.finger_speed_mps, -g.max_closing_speed_mps, g.max_closing_speed_mps)
        )
        before = self.travel.copy()
        self.travel = np.clip(self.travel + speed * dt, 0.0, g.max_finger_travel_m)
        self.speed = (self.travel - before) / dt
        self.tcp = np.array(command.tcp_target, dtype=float)
        held = bool((self._forces() > HOLD_FORCE_N).all())
        if held:
            if self.held_offset is None:
                self.held_offset = self.nodes - self.tcp[:3, 3]
            self.nodes = self.tcp[:3, 3] + self.held_offset
        elif self.held_offset is not None:
            self.held_offset = None
            drop = self.nodes[:, 2].min()
            self.nodes = self.nodes - [0.0, 0.0, drop]  # falls straight to the floor
        self.time_s += dt

    def _pad_poses(self) -> np.ndarray:
        g = self.scene.robot.gripper
        rot = self.tcp[:3, :3]
        x, z = rot[:, 0], rot[:, 2]
        poses = np.repeat(np.eye(4)[None], 2, axis=0)
        # Pad frames: +z towards the other jaw, +y towards the palm (TCP +z), x = y cross z.
        for i, sign in enumerate((-1.0, 1.0)):
            normal = -sign * x
            poses[i, :3, :3] = np.column_stack([np.cross(z, normal), z, normal])
            poses[i, :3, 3] = self.tcp[:3, 3] + sign * (g.stroke_m / 2.0 - self.travel[i]) * x
        return poses

    def state(self) -> BackendState:
        pads = self._pad_poses()
        fingers = [pads[i] @ self.finger_in_pad[i] for i in range(2)]
        links = np.stack([self.tcp, fingers[0], pads[0], fingers[1], pads[1]])
        return BackendState(
            time_s=self.time_s,
            tcp_pose=self.tcp.copy(),
            finger_positions_m=self.travel.copy(),
            finger_velocities_mps=self.speed.copy(),
            pad_gap_m=pad_gap(pads, self.tcp),
            pad_forces_n=self._forces(),
            pad_poses=pads,
            link_poses=links,
            object_vertices=self.nodes.copy(),
            object_com=self.nodes.mean(axis=0),
        )

    def link_names(self) -> list[str]:
        return list(LINKS)

    def close(self) -> None:
        self.scene = None


def register() -> str:
    if KinematicBackend.name not in tc.BACKENDS:
        tc.register_backend(KinematicBackend.name)(KinematicBackend)
    return KinematicBackend.name

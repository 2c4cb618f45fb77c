"""The floating two-jaw gripper, loaded from the project's URDF with SAPIEN's URDF loader.

Floating base: the URDF's root link (the palm) is mounted on a chain of six virtual joints
(prismatic x, y, z, then revolute yaw, pitch, roll about the world axes) under a fixed world
anchor, all inside one reduced-coordinate articulation. Position + velocity drives on the
virtual joints track the commanded TCP pose. Compared with teleporting a kinematic root, the
palm and pads then have real velocities, so friction carries a held object along during a lift.
Palm pose = T(x, y, z) Rz(yaw) Ry(pitch) Rx(roll), i.e. extrinsic x-y-z roll-pitch-yaw.

Jaws: each prismatic finger joint has a stiff position drive, force clamped at the gripper's
force limit, whose set-point moves at the commanded speed (see :meth:`update_fingers`): it
closes or opens at that speed until the force limit is reached, and speed 0 holds the
opening (and so the squeeze) where the hold began. The jaws and the link poses live in
:class:`GripperArticulation`, which the arm (:mod:`.arm`) shares.

SAPIEN's URDF loader builds render materials for ``<visual>`` elements, which needs a
rendering device; physics must not, so the loader is given a copy of the URDF without visuals
(the core reads the visuals itself, :func:`tactile_core.scene.urdf.robot_visuals`, for every
engine).
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import sapien
import sapien.physx as physx
from numpy.typing import NDArray

from tactile_core.base.geometry import pose_to_xyz_ypr
from tactile_core.scene.urdf import write_urdf_without_visuals
from tactile_core.specs import GripperSpec

# Virtual base joints: (name, type, unit axis in the world frame).
_BASE_JOINTS = (
    ("base_x", "prismatic", (1.0, 0.0, 0.0)),
    ("base_y", "prismatic", (0.0, 1.0, 0.0)),
    ("base_z", "prismatic", (0.0, 0.0, 1.0)),
    ("base_yaw", "revolute", (0.0, 0.0, 1.0)),
    ("base_pitch", "revolute", (0.0, 1.0, 0.0)),
    ("base_roll", "revolute", (1.0, 0.0, 0.0)),
)
# Small but not tiny masses on the virtual links keep the articulation well conditioned.
_VIRTUAL_LINK_MASS = 0.02
_VIRTUAL_LINK_INERTIA = 2e-5


@dataclass(frozen=True)
class DriveGains:
    """Drive gains of the floating base and the jaws (SI units)."""

    base_stiffness: float = 2.0e5
    """Translation drives (N/m): ~0.1 mm sag under a 2 kg object."""
    base_damping: float = 4.0e3
    base_rot_stiffness: float = 2.0e3
    """Rotation drives (N m/rad)."""
    base_rot_damping: float = 40.0
    base_force_limit: float = 1.0e4
    finger_stiffness: float = 1.0e5
    """Jaw servo stiffness (N/m): a held jaw gives way 0.1 mm per 10 N."""
    finger_damping: float = 300.0
    """Jaw servo damping (N s/m): about twice critical for a 60 g jaw."""


def _axis_frame(axis: tuple[float, float, float]) -> sapien.Pose:
    """A joint frame whose x axis (SAPIEN's joint axis) is ``axis``."""
    a = np.asarray(axis, dtype=float)
    helper = np.array([0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    b = np.cross(helper, a)
    b /= np.linalg.norm(b)
    m = np.eye(4)
    m[:3, :3] = np.column_stack([a, b, np.cross(a, b)])
    return sapien.Pose(m.astype(np.float32))


def load_urdf_builder(
    scene: sapien.Scene, urdf_path: Path, material: physx.PhysxMaterial
) -> sapien.wrapper.articulation_builder.ArticulationBuilder:
    """SAPIEN's articulation builder for a URDF, loaded without its visuals."""
    loader = scene.create_urdf_loader()
    loader.set_material(material.static_friction, material.dynamic_friction, material.restitution)
    with tempfile.TemporaryDirectory(prefix="sapien_urdf_") as tmp:
        return loader.load_file_as_articulation_builder(
            str(write_urdf_without_visuals(urdf_path, tmp))
        )


def finger_drive_gains(
    gains: DriveGains, spec: GripperSpec, substep_s: float | None
) -> tuple[float, float]:
    """(stiffness, damping) of the jaw servos.

    The set-point may lead the jaw by the travel at which the drive force reaches the limit
    (see :meth:`GripperArticulation.update_fingers`), which caps the jaw speed at that lead
    per substep. Where the default stiffness would cap it below 1.25x the gripper's top speed
    (a weak, fast gripper), the stiffness is lowered until it does not, and the damping with
    it (same damping ratio); the 2F-85's 60 N at 0.05 m/s keeps the defaults."""
    stiffness, damping = gains.finger_stiffness, gains.finger_damping
    if substep_s is not None and substep_s > 0:
        cap = 1.1 * spec.force_limit_n / (1.25 * spec.max_closing_speed_mps * substep_s)
        if cap < stiffness:
            damping *= float(np.sqrt(cap / stiffness))
            stiffness = cap
    return stiffness, damping


class GripperArticulation:
    """Jaw servos and link poses shared by the floating gripper and the arm.

    Subclasses set :attr:`spec`, :attr:`articulation`, :attr:`finger_joints`,
    :attr:`palm` (the TCP link), :attr:`pads`, :attr:`fingers` and :attr:`visual_links`, and
    call :meth:`_init_jaws` once the articulation has its initial joint positions.
    """

    spec: GripperSpec
    articulation: physx.PhysxArticulation
    finger_joints: list[physx.PhysxArticulationJoint]
    palm: physx.PhysxArticulationLinkComponent
    pads: list[physx.PhysxArticulationLinkComponent]
    fingers: list[physx.PhysxArticulationLinkComponent]
    visual_links: list[physx.PhysxArticulationLinkComponent]
    _finger_idx: list[int]

    def _init_jaws(self, stiffness: float, damping: float) -> None:
        limit = self.spec.force_limit_n
        for j in self.finger_joints:
            j.set_drive_properties(stiffness, damping, limit)
        # 10 % beyond the travel at which the drive force reaches the limit.
        self._max_lead = 1.1 * limit / stiffness
        self._setpoint = self.finger_q()
        self._speed = 0.0
        self.update_fingers(0.0)

    # -- jaws ---------------------------------------------------------------------------------

    def finger_q(self) -> NDArray[np.float64]:
        """(left, right) jaw travel from fully open (m)."""
        return np.asarray(self.articulation.get_qpos(), dtype=np.float64)[self._finger_idx]

    def command_fingers(self, speed: float) -> None:
        """> 0 closes at ``speed`` m/s, < 0 opens, 0 holds; takes effect from the next
        :meth:`update_fingers`."""
        self._speed = float(speed)

    def update_fingers(self, dt: float) -> None:
        """Advance the jaw set-points by one substep of ``dt`` seconds.

        Each jaw is a stiff position servo whose set-point moves at the commanded speed; the
        set-point may lead the jaw by at most the travel that saturates the force limit, so a
        blocked jaw pushes with exactly the limit and does not wind up. (A PhysX velocity drive
        would be the direct model, but under TGS its force on a blocked jaw scales with the
        solver iteration count: ~14 N instead of 60 N at 20 iterations and 240 Hz.) The lead
        limit also caps the jaw speed at lead / dt (0.16 m/s at 240 Hz for the 2F-85), well
        above the gripper's 0.05 m/s (see :func:`finger_drive_gains` for faster grippers).
        """
        q = self.finger_q()
        lead = self._max_lead
        sp = np.clip(self._setpoint + self._speed * dt, q - lead, q + lead)
        sp = np.clip(sp, 0.0, self.spec.max_finger_travel_m)
        # Feed-forward the set-point's actual rate: 0 when held at a joint limit or blocked.
        rate = (sp - self._setpoint) / dt if dt > 0 else np.zeros(2)
        self._setpoint = sp
        for j, target, vel in zip(self.finger_joints, sp, rate, strict=True):
            j.set_drive_target(float(target))
            j.set_drive_velocity_target(float(vel))

    # -- poses --------------------------------------------------------------------------------

    def palm_pose(self) -> NDArray[np.float64]:
        """World pose of the TCP link (the palm of the floating gripper)."""
        return _matrix(self.palm.entity_pose)

    def pad_poses(self) -> NDArray[np.float64]:
        """(2, 4, 4) world poses of the left and right pad links."""
        return np.stack([_matrix(p.entity_pose) for p in self.pads])

    def link_poses(self) -> NDArray[np.float64]:
        """(L, 4, 4) world poses of the URDF links, in :attr:`visual_links` order."""
        return np.stack([_matrix(lk.entity_pose) for lk in self.visual_links])


class FloatingGripper(GripperArticulation):
    """The gripper articulation plus its command interface."""

    def __init__(
        self,
        scene: sapien.Scene,
        urdf_path: Path,
        spec: GripperSpec,
        material: physx.PhysxMaterial,
        collision_groups: list[int],
        start_pose: NDArray[np.float64],
        gains: DriveGains | None = None,
        solver_iterations: tuple[int, int] = (20, 1),
        substep_s: float | None = None,
    ) -> None:
        self.spec = spec
        self.gains = gains or DriveGains()
        urdf_builder = load_urdf_builder(scene, urdf_path, material)
        urdf_links = list(urdf_builder.link_builders)
        names = [lb.name for lb in urdf_links]
        for name in (spec.base_link, *spec.pad_links):
            if name not in names:
                raise ValueError(f"link {name!r} not found in {urdf_path}; links: {names}")

        builder = scene.create_articulation_builder()
        parent = builder.create_link_builder()
        parent.set_name("world_anchor")
        parent.set_joint_properties("fixed", [], sapien.Pose(), sapien.Pose())
        parent.set_mass_and_inertia(
            _VIRTUAL_LINK_MASS, sapien.Pose(), np.full(3, _VIRTUAL_LINK_INERTIA)
        )
        for name, kind, axis in _BASE_JOINTS:
            lb = builder.create_link_builder(parent)
            lb.set_name(f"{name}_link")
            lb.set_joint_name(name)
            frame = _axis_frame(axis)
            limits = [[-10.0, 10.0]] if kind == "prismatic" else [[-np.inf, np.inf]]
            lb.set_joint_properties(kind, limits, frame, frame)
            lb.set_mass_and_inertia(
                _VIRTUAL_LINK_MASS, sapien.Pose(), np.full(3, _VIRTUAL_LINK_INERTIA)
            )
            parent = lb
        # Graft the URDF's links under the virtual chain (parents precede children in both
        # lists, so re-indexing in order keeps the builder's invariant).
        for lb in urdf_links:
            lb.index = len(builder.link_builders)
            if lb.parent is None:
                lb.parent = parent
                lb.set_joint_properties("fixed", [], sapien.Pose(), sapien.Pose())
            # Keep the loader's ignore-group words (SRDF pairs), set what collides with what.
            lb.collision_groups = [*collision_groups[:2], *lb.collision_groups[2:]]
            builder.link_builders.append(lb)
        self.articulation = builder.build(fix_root_link=True)
        self.articulation.set_solver_position_iterations(solver_iterations[0])
        self.articulation.set_solver_velocity_iterations(solver_iterations[1])
        for link in self.articulation.links:
            # The floating base carries the gripper: its weight is the arm's business.
            link.set_disable_gravity(True)

        joints = {j.name: j for j in self.articulation.active_joints}
        self._active = self.articulation.active_joints
        self.base_joints = [joints[name] for name, _, _ in _BASE_JOINTS]
        missing = [n for n in spec.finger_joints if n not in joints]
        if missing:
            raise ValueError(f"finger joints {missing} not found in {urdf_path}")
        self.finger_joints = [joints[n] for n in spec.finger_joints]
        self._base_idx = [self._active.index(j) for j in self.base_joints]
        self._finger_idx = [self._active.index(j) for j in self.finger_joints]
        links = {link.name: link for link in self.articulation.links}
        self.palm = links[spec.base_link]
        self.pads = [links[n] for n in spec.pad_links]
        self.fingers = [lk.parent for lk in self.pads]
        virtual = {"world_anchor", *(f"{name}_link" for name, _, _ in _BASE_JOINTS)}
        self.visual_links = [lk for lk in self.articulation.links if lk.name not in virtual]

        g = self.gains
        for j, (_, kind, _) in zip(self.base_joints, _BASE_JOINTS, strict=True):
            if kind == "prismatic":
                j.set_drive_properties(g.base_stiffness, g.base_damping, g.base_force_limit)
            else:
                j.set_drive_properties(g.base_rot_stiffness, g.base_rot_damping, g.base_force_limit)
        q = np.zeros(self.articulation.dof)
        q[self._base_idx] = self.pose_to_base_q(start_pose)
        self.articulation.set_qpos(q.astype(np.float32))
        self.articulation.set_qvel(np.zeros(self.articulation.dof, dtype=np.float32))
        self._base_q = q[self._base_idx].copy()
        self._set_base_targets(self._base_q, np.zeros(6))
        self._init_jaws(*finger_drive_gains(self.gains, spec, substep_s))

    # -- base ---------------------------------------------------------------------------------

    def pose_to_base_q(
        self, pose: NDArray[np.float64], near: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        """Virtual joint values (x, y, z, yaw, pitch, roll) of a palm pose, angles nearest
        ``near`` (:func:`tactile_core.base.geometry.pose_to_xyz_ypr`)."""
        return pose_to_xyz_ypr(pose, near)

    def _set_base_targets(self, q: NDArray[np.float64], qd: NDArray[np.float64]) -> None:
        for j, target, vel in zip(self.base_joints, q, qd, strict=True):
            j.set_drive_target(float(target))
            j.set_drive_velocity_target(float(vel))

    def base_target(self) -> NDArray[np.float64]:
        """The virtual joint target of the last substep (where the next move starts)."""
        return self._base_q.copy()

    def plan_base(self, target_pose: NDArray[np.float64]) -> NDArray[np.float64]:
        """Virtual joint target for a commanded palm pose (unwrapped near the last target)."""
        return self.pose_to_base_q(target_pose, near=self._base_q)

    def track_base(
        self, start: NDArray[np.float64], end: NDArray[np.float64], fraction: float, period: float
    ) -> None:
        """Drive targets a ``fraction`` of the way from ``start`` to ``end`` with the constant
        velocity of a straight move over ``period`` seconds."""
        self._base_q = start + fraction * (end - start)
        self._set_base_targets(self._base_q, (end - start) / period)


def _matrix(pose: sapien.Pose) -> NDArray[np.float64]:
    return np.asarray(pose.to_transformation_matrix(), dtype=np.float64)

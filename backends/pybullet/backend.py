"""PyBullet implementation of :class:`tactile_core.physics.backend.PhysicsBackend`.

One backend instance owns one ``DIRECT`` physics client; every PyBullet call passes its id, so
several backends can live in one process. ``load`` resets the whole deformable world and
rebuilds it: PyBullet's ``saveState``/``restoreState`` do not rewind soft bodies, and a fresh
build in a fresh world is also what makes two loads of a scene bit-identical.
"""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation, Slerp

from tactile_core.base.geometry import pose_from_rpy
from tactile_core.meshing import TetMesh
from tactile_core.physics.backend import (
    BackendState,
    GripperCommand,
    SimulationError,
    pad_gap,
    register_backend,
    require_command,
)
from tactile_core.physics.calibration import scene_modulus_factor
from tactile_core.scene.catalogue import resolve_robot_file
from tactile_core.specs import PHYSICS_DT_S, SceneSpec

from .arm import ArmDrive
from .gripper import (
    FloatingBase,
    JawDrive,
    jaw_mass_kg,
    joint_and_link_indices,
    link_frames,
    require_names,
)
from .softbody import SoftObject, load_soft_object, quiet_stdout

STIFFNESS_CALIBRATION_PATH = Path(__file__).with_name("stiffness_calibration.json")
"""The PyBullet table of :mod:`tactile_core.physics.calibration` (shipped with the backend)."""
MAX_INTERNAL_DT_S = 0.001
"""Longest engine step (s) at which the FEM soft bodies stay stable under a squeeze."""
FLOOR_HALF_THICKNESS_M = 0.05
"""The floor is a large static box, not a GEOM_PLANE: in PyBullet 3.2.7 soft bodies collide
with a plane shape about 0.1 m above it (they float up and rest at z = 0.1)."""
FLOOR_HALF_SIZE_M = 5.0
PAD_FRICTION_SCALE = 1.0
"""Soft-rigid friction is the soft body's coefficient times the rigid link's lateral friction;
pads and fingers get 1.0 so that the contact uses the material's coefficient."""
ARM_START_TOLERANCE_M = 0.005
"""Largest TCP error (m) of the arm's IK start posture before the start pose is refused."""
FORCE_WINDOW_STEPS = 10
"""Physics steps at the end of a control period over which the jaw force is averaged for the
reported pad force (the per-step drive force jitters by a few newtons on a soft body)."""


@register_backend("pybullet")
class PyBulletBackend:
    """PyBullet FEM deformable + torque-driven two-jaw gripper (floating, or on an arm)."""

    name: ClassVar[str] = "pybullet"
    capabilities: ClassVar[frozenset[str]] = frozenset({"floating_base", "arm", "mesh_objects"})
    """What this engine runs (see :data:`tactile_core.physics.backend.CAPABILITIES`)."""
    max_object_mesh_parts: ClassVar[int] = 1  # loadSoftBody spins for minutes on more parts
    default_physics_dt_s: ClassVar[float] = dict(PHYSICS_DT_S)["pybullet"]
    """Physics step (s) where the spec gives none for :attr:`name` (a subclass registered
    under another name steps like PyBullet)."""
    stiffness_calibration_path: ClassVar[Path | None] = STIFFNESS_CALIBRATION_PATH
    """This engine's table of modulus factors fitted against the FEM reference
    (:mod:`tactile_core.physics.calibration`; ``python -m benchmarks.fidelity.calibrate`` writes
    it),
    applied with ``SimulationSpec.stiffness="reference"``. ``None``: the spec's modulus."""

    def __init__(self) -> None:
        self._client: int | None = None
        self._scene: SceneSpec | None = None
        self.modulus_factor = 1.0
        """The factor the loaded object's Young's modulus was scaled by (1.0: uncalibrated)."""

    # ------------------------------------------------------------------ lifecycle
    def load(self, scene: SceneSpec) -> None:
        """(Re)build floor, robot (jaws open, at the start pose) and the resting object."""
        if not isinstance(scene, SceneSpec):
            raise TypeError(f"load() needs a SceneSpec, got {type(scene).__name__}")
        if self._client is None:
            self._client = p.connect(p.DIRECT)
            if self._client < 0:
                raise RuntimeError("could not start a PyBullet DIRECT physics client")
        c = self._client
        # Until the rebuild has finished the backend counts as not loaded, so that a failed
        # load (bad robot file, ...) cannot leave a half-built world looking usable.
        self._scene = None
        sim = scene.simulation
        dt = sim.physics_dt_for(self.name, self.default_physics_dt_s)
        p.resetSimulation(p.RESET_USE_DEFORMABLE_WORLD, physicsClientId=c)
        # PyBullet's FEM sinks and explodes above ~1 ms per step: a longer physics step is
        # split into internal substeps (the jaw servo still runs once per physics step).
        internal = max(1, int(np.ceil(dt / MAX_INTERNAL_DT_S - 1e-9)))
        p.setPhysicsEngineParameter(
            fixedTimeStep=dt,
            numSubSteps=internal if internal > 1 else 0,
            deterministicOverlappingPairs=1,
            physicsClientId=c,
        )
        p.setGravity(0.0, 0.0, -sim.gravity_mps2, physicsClientId=c)
        floor_shape = p.createCollisionShape(
            p.GEOM_BOX,
            halfExtents=[FLOOR_HALF_SIZE_M, FLOOR_HALF_SIZE_M, FLOOR_HALF_THICKNESS_M],
            physicsClientId=c,
        )
        self._floor = p.createMultiBody(
            0.0,
            floor_shape,
            basePosition=[0.0, 0.0, -FLOOR_HALF_THICKNESS_M],
            physicsClientId=c,
        )
        p.changeDynamics(self._floor, -1, lateralFriction=1.0, physicsClientId=c)

        self._load_robot(scene)
        self.modulus_factor = scene_modulus_factor(scene, self.stiffness_calibration_path)
        self._object: SoftObject = load_soft_object(
            scene.object, scene.object_position_m, scene.object_yaw_rad, c, self.modulus_factor
        )
        self._time = 0.0
        self._forces = np.zeros(2)
        self._scene = scene

    def _load_robot(self, scene: SceneSpec) -> None:
        c = self._client
        assert c is not None
        robot = scene.robot
        grip = robot.gripper
        start = pose_from_rpy(scene.gripper_start_pose[:3], scene.gripper_start_pose[3:])
        self._tcp_target = start
        if robot.arm is None:
            urdf = resolve_robot_file(grip.urdf)
        else:
            urdf = resolve_robot_file(robot.arm.urdf)
        if not urdf.is_file():
            raise ValueError(f"robot file {str(urdf)!r} of robot {robot.name!r} does not exist")
        try:
            with quiet_stdout():
                if robot.arm is None:
                    pos = start[:3, 3].tolist()
                    quat = Rotation.from_matrix(start[:3, :3]).as_quat().tolist()
                    body = p.loadURDF(str(urdf), pos, quat, physicsClientId=c)
                else:
                    body = p.loadURDF(
                        str(urdf),
                        list(robot.arm.base_position_m),
                        useFixedBase=True,
                        physicsClientId=c,
                    )
        except p.error as err:
            raise ValueError(f"PyBullet could not load robot file {str(urdf)!r}: {err}") from err
        if body < 0:
            raise ValueError(f"PyBullet could not load robot file {str(urdf)!r}")
        self._robot = body
        joints, links = joint_and_link_indices(body, c)
        self._finger_joints = require_names("finger joints", grip.finger_joints, joints, str(urdf))
        self._pad_links = require_names("pad links", grip.pad_links, links, str(urdf))
        finger_links = self._finger_joints  # a joint's child link has the joint's index
        self._jaw_links = [{self._pad_links[i], finger_links[i]} for i in range(2)]
        for link in [*self._pad_links, *finger_links]:
            p.changeDynamics(body, link, lateralFriction=PAD_FRICTION_SCALE, physicsClientId=c)
        fingers = (self._finger_joints[0], self._finger_joints[1])
        self._jaws = JawDrive(
            c,
            body,
            fingers,
            grip.max_finger_travel_m,
            grip.force_limit_n,
            scene.simulation.physics_dt_for(self.name, self.default_physics_dt_s),
            jaw_mass_kg(body, fingers, c),
        )
        if robot.arm is None:
            self._tcp_link = -1
            self._base: FloatingBase | None = FloatingBase(c, body, start)
            self._arm: ArmDrive | None = None
        else:
            self._tcp_link = require_names("ee_link", (robot.arm.ee_link,), links, str(urdf))[0]
            self._base = None
            self._arm = ArmDrive(c, body, robot.arm, self._tcp_link, joints, str(urdf))
            miss = self._arm.place(start)
            if miss > ARM_START_TOLERANCE_M:
                raise ValueError(
                    f"gripper_start_pose {scene.gripper_start_pose} is out of reach of robot "
                    f"{robot.name!r} (base at {robot.arm.base_position_m}): the arm ends "
                    f"{1e3 * miss:.1f} mm away"
                )
        self._jaws.reset()

    def close(self) -> None:
        """Disconnect the physics client; ``load`` may be called again afterwards."""
        if self._client is not None:
            try:
                p.disconnect(physicsClientId=self._client)
            except p.error:
                pass  # already gone (e.g. the server died): nothing left to release
        self._client = None
        self._scene = None

    def __del__(self) -> None:
        # Best effort: a forgotten backend should not leak a physics server.
        try:
            self.close()
        except Exception:
            pass  # interpreter shutdown may already have torn down the modules

    # ------------------------------------------------------------------ stepping
    def _require_loaded(self) -> tuple[int, SceneSpec]:
        if self._client is None or self._scene is None:
            raise RuntimeError("PyBulletBackend: call load(scene) first")
        return self._client, self._scene

    def step(self, command: GripperCommand) -> None:
        """One control period: the TCP target is approached linearly (and by slerp) over the
        physics steps while the jaws run their servo at every step."""
        c, scene = self._require_loaded()
        command = require_command(command)
        target = command.tcp_target
        # The jaw actuator cannot go faster than the gripper's rated speed.
        vmax = scene.robot.gripper.max_closing_speed_mps
        speed = min(max(command.finger_speed_mps, -vmax), vmax)
        n = scene.simulation.substeps_for(self.name, self.default_physics_dt_s)
        start = self._tcp_target
        rots = Rotation.from_matrix(np.stack([start[:3, :3], target[:3, :3]]))
        alphas = np.arange(1, n + 1) / n
        # Quaternions and positions of the whole path at once: per-step scipy calls would
        # cost about a fifth of the physics time.
        path_quat = Slerp([0.0, 1.0], rots)(alphas).as_quat().tolist()
        path_pos = (start[:3, 3] + alphas[:, None] * (target[:3, 3] - start[:3, 3])).tolist()
        window = min(FORCE_WINDOW_STEPS, n)
        force_sum = np.zeros(2)
        for k in range(n):
            if self._base is not None:
                self._base.set_target(path_pos[k], path_quat[k])
            elif self._arm is not None:
                self._arm.track(path_pos[k], path_quat[k])
            self._jaws.apply(speed)
            try:
                p.stepSimulation(physicsClientId=c)
            except p.error as err:
                raise SimulationError(f"PyBullet stepSimulation failed: {err}") from err
            if k >= n - window:
                force_sum += self._jaws.force
        self._forces = force_sum / window
        self._tcp_target = target.copy()
        self._time += scene.simulation.control_dt_s

    # ------------------------------------------------------------------ reporting
    def state(self) -> BackendState:
        """Snapshot; never raises on a blown-up simulation (arrays may then hold NaN)."""
        c, _ = self._require_loaded()
        links = link_frames(self._robot, c)
        tcp = links[self._tcp_link + 1]
        pads = np.stack([links[i + 1] for i in self._pad_links])
        q, v = self._jaws.read()
        nodes = self._object.nodes(c)
        forces = np.zeros(2)
        for i in range(2):
            if self._jaw_touches_object(i):
                forces[i] = max(0.0, float(self._forces[i]))
        return BackendState(
            time_s=self._time,
            tcp_pose=tcp,
            finger_positions_m=q,
            finger_velocities_mps=v,
            pad_gap_m=pad_gap(pads, tcp),
            pad_forces_n=forces,
            pad_poses=pads,
            link_poses=links,
            object_vertices=nodes,
            object_com=nodes.mean(axis=0),
        )

    def _jaw_touches_object(self, jaw: int) -> bool:
        assert self._client is not None
        for link in self._jaw_links[jaw]:
            if p.getContactPoints(
                bodyA=self._robot,
                bodyB=self._object.body_id,
                linkIndexA=link,
                physicsClientId=self._client,
            ):
                return True
        return False

    def link_names(self) -> list[str]:
        """Base link, then every link in PyBullet order (the rows of ``link_poses``)."""
        c, _ = self._require_loaded()
        _, links = joint_and_link_indices(self._robot, c)
        return [name for name, _ in sorted(links.items(), key=lambda item: item[1])]

    # ------------------------------------------------------------------ extras
    @property
    def object_mesh(self) -> TetMesh:
        """The shared mesh of the loaded object (:func:`tactile_core.meshing.object_mesh`),
        whose node order ``state().object_vertices`` follows."""
        self._require_loaded()
        return self._object.mesh

    @property
    def client_id(self) -> int:
        """The PyBullet physics client id (for debugging and benchmarks)."""
        c, _ = self._require_loaded()
        return c

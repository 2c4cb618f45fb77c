"""The SAPIEN 3 physics backend (CPU PhysX, no rendering device needed).

One :meth:`SapienBackend.step` advances exactly ``scene.simulation.control_dt_s``, in equal
PhysX substeps of ``scene.simulation.physics_dt_for("sapien")`` (default 1/240 s: 12 substeps
per 0.05 s). The model is calibrated at that default (a 1 kHz run costs ~4x as much and, with
the same spring gain, comes out ~1.3x stiffer). The deformable is a particle-spring network
(:mod:`.particles`), the gripper a floating articulation (:mod:`.gripper`) or, for a robot
with an arm, the arm's URDF as a fixed-base articulation driven by IK (:mod:`.arm`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import ClassVar

import numpy as np
import sapien
import sapien.physx as physx
from numpy.typing import NDArray

from tactile_core.base.geometry import pose_from_rpy
from tactile_core.meshing import TetMesh, object_mesh
from tactile_core.physics.backend import (
    BackendState,
    GripperCommand,
    pad_gap,
    register_backend,
    require_command,
)
from tactile_core.physics.calibration import scene_modulus_factor
from tactile_core.scene.catalogue import resolve_robot_file
from tactile_core.specs import PHYSICS_DT_S, ObjectSpec, SceneSpec

from .arm import ArmGripper
from .gripper import FloatingGripper
from .particles import ParticleBodies, ParticleModel, build_particle_model, spawn_particles

# Collision groups: word 0 = what a shape is, word 1 = what it collides with. Particles do
# not list themselves, so particles never collide with each other (the springs hold them);
# gripper links do not list themselves either (jaws may meet when closed on nothing).
_OBJECT, _ROBOT, _GROUND = 1, 2, 4
_OBJECT_GROUPS = [_OBJECT, _ROBOT | _GROUND, 0, 0]
_ROBOT_GROUPS = [_ROBOT, _OBJECT | _GROUND, 0, 0]
_GROUND_GROUPS = [_GROUND, _OBJECT | _ROBOT, 0, 0]
_ARM_ROOT_GROUPS = [_ROBOT, _OBJECT, 0, 0]

# A position beyond this (m) from the origin means the simulation has exploded.
_BLOW_UP_DISTANCE_M = 100.0

_ModelKey = tuple[ObjectSpec, tuple[float, float], float, float]
STIFFNESS_CALIBRATION_PATH = Path(__file__).with_name("stiffness_calibration.json")
"""The SAPIEN table of :mod:`tactile_core.physics.calibration` (shipped with the backend)."""
_MODEL_CACHE: dict[_ModelKey, tuple[TetMesh, ParticleModel]] = {}
_NODE_TOLERANCE_M = 1e-6
"""Largest distance (m) of a spawned particle from its mesh node (PhysX poses are float32)."""


def _particle_model(
    spec: ObjectSpec, pad_size: tuple[float, float], solver_gain: float, modulus_factor: float
) -> tuple[TetMesh, ParticleModel]:
    """The shared mesh of a spec and its particle model, cached: the calibration solve costs
    ~0.1 s and every reset reloads the same object. Particle i is node i of the mesh."""
    key = (spec, pad_size, solver_gain, modulus_factor)
    gains = {"solver_gain": solver_gain, "modulus_factor": modulus_factor}
    mesh = object_mesh(spec)
    if key not in _MODEL_CACHE or _MODEL_CACHE[key][0] is not mesh:
        try:
            model = build_particle_model(spec, mesh, pad_size, **gains)
        except ValueError:
            # A pad narrower than the mesh spacing (the Panda's 16 x 18 mm pads on a 2 cm
            # mesh) may cover no node of the object's face: calibrate the squeeze over one
            # mesh cell instead. Pads that calibrate as they are are never widened.
            patch = (
                max(pad_size[0], spec.mesh_resolution_m),
                max(pad_size[1], spec.mesh_resolution_m),
            )
            if patch == pad_size:
                raise
            model = build_particle_model(spec, mesh, patch, **gains)
        _MODEL_CACHE[key] = (mesh, model)
    return _MODEL_CACHE[key]


@register_backend("sapien")
class SapienBackend:
    """SAPIEN 3 backend: particle-spring deformables, a floating gripper or an arm."""

    name: ClassVar[str] = "sapien"
    capabilities: ClassVar[frozenset[str]] = frozenset({"floating_base", "arm", "mesh_objects"})
    """What this engine runs (see :data:`tactile_core.physics.backend.CAPABILITIES`)."""

    default_physics_dt_s: ClassVar[float] = dict(PHYSICS_DT_S)["sapien"]
    """PhysX substep (s) where the spec gives none for :attr:`name` (a subclass registered
    under another name steps like this one); the springs are calibrated at it."""
    force_window_s: ClassVar[float] = 0.01
    """Pad forces are the mean contact force over the last substeps of a control period
    spanning this long (s): one particle contact flickers from substep to substep."""
    settle_time_s: ClassVar[float] = 0.3
    """Simulated inside :meth:`load` (gripper held open) so the object starts at rest under
    gravity rather than undeformed; the clock starts at 0 after it."""
    solver_iterations: ClassVar[tuple[int, int]] = (20, 1)
    """PhysX position / velocity iterations for particles and gripper: at the default 10 the
    spring network gives way under a 15 N squeeze (the cylinder collapses to a 24 mm gap)."""
    solver_stiffness_gain: ClassVar[float] = 1.5
    """Spring gain that makes up for the solver's incomplete convergence at the substep and
    iterations above (see :mod:`.particles`); refit it with ``benchmarks/compliance.py``
    when changing either."""
    stiffness_calibration_path: ClassVar[Path | None] = STIFFNESS_CALIBRATION_PATH
    """This engine's table of modulus factors fitted against the FEM reference
    (:mod:`tactile_core.physics.calibration`; ``python -m benchmarks.fidelity.calibrate`` writes
    it),
    applied on top of :attr:`solver_stiffness_gain` with ``SimulationSpec.stiffness=
    "reference"``. ``None``: the springs as mapped."""
    mesh_solver_iterations: ClassVar[tuple[int, int]] = (60, 1)
    """PhysX iterations for the particles of a ``shape="mesh"`` object. Its tetrahedra are
    irregular and the pads press on a few nodes of a curved surface: at 20 iterations some
    meshes of a ball or a lying capsule gave way at 8-9 N (the gap collapsing by 10 mm within a
    few steps), which the same spring network solved statically does not do below 18 N; at 60
    none did, and the four mesh shapes of ``benchmarks/compliance.py --shapes`` follow
    PyBullet's FEM within 6 % of the gap up to 10 N with the same
    :attr:`solver_stiffness_gain` (``benchmarks/results/compliance_mesh``). Costs ~2x per
    step (15 -> 32 ms for a 106-node ball). Meshes graded under the pads
    (``ObjectSpec.contact_resolution_m``) get them too: their short edges near the pads make
    springs of very different stiffness, and at 20 iterations the network came out 1.2-1.8x
    softer than the same network solved statically (a graded 8 mm box and cylinder: 1.24-1.31
    and 1.47-1.83x the FEM reference's compression; at 60, 0.71 and 0.90-1.14, the box exactly
    its mesh's linear FEM). The catalogue's uniform extruded meshes keep
    :attr:`solver_iterations`."""

    @classmethod
    def particle_solver_iterations(cls, obj: ObjectSpec) -> tuple[int, int]:
        """PhysX position / velocity iterations of ``obj``'s particles."""
        if obj.shape == "mesh" or obj.contact_resolution_m is not None:
            return cls.mesh_solver_iterations
        return cls.solver_iterations

    def __init__(self) -> None:
        self._scene: sapien.Scene | None = None
        self._spec: SceneSpec | None = None
        self.modulus_factor = 1.0
        """The factor the loaded object's springs were scaled by (1.0: uncalibrated)."""

    # -- Protocol -----------------------------------------------------------------------------

    def load(self, scene: SceneSpec) -> None:
        """Build floor, gripper (open, at its start pose) and object from scratch."""
        self.close()
        sim = scene.simulation
        self._substeps = sim.substeps_for(self.name, self.default_physics_dt_s)
        self._dt = sim.control_dt_s / self._substeps
        self._force_substeps = min(self._substeps, max(1, round(self.force_window_s / self._dt)))

        old = physx.get_scene_config()
        # Single-threaded, enhanced-determinism PhysX: the same scene gives the same states.
        physx.set_scene_config(
            gravity=np.array([0.0, 0.0, -sim.gravity_mps2], dtype=np.float32),
            bounce_threshold=old.bounce_threshold,
            enable_pcm=True,
            enable_tgs=True,
            enable_ccd=False,
            enable_enhanced_determinism=True,
            enable_friction_every_iteration=True,
            cpu_workers=0,
        )
        try:
            system = physx.PhysxCpuSystem()
        finally:
            physx.set_scene_config(old)
        world = sapien.Scene([system])
        world.set_timestep(self._dt)

        obj = scene.object
        mu = obj.material.friction
        material = physx.PhysxMaterial(mu, mu, 0.0)
        self._add_ground(world, material)
        self._load_robot(world, scene, material)
        pad_size = self._pad_size()
        self.modulus_factor = scene_modulus_factor(scene, self.stiffness_calibration_path)
        self._mesh, self._model = _particle_model(
            obj, pad_size, self.solver_stiffness_gain, self.modulus_factor
        )
        object_pose = pose_from_rpy(scene.object_position_m, (0.0, 0.0, scene.object_yaw_rad))
        self._particles: ParticleBodies = spawn_particles(
            world,
            self._model,
            object_pose,
            material,
            _OBJECT_GROUPS,
            solver_iterations=self.particle_solver_iterations(obj),
        )
        self._check_node_order(object_pose, obj.name)

        self._scene, self._spec = world, scene
        self._pad_of = {}
        for side in (0, 1):
            self._pad_of[id(self._gripper.pads[side])] = side
            self._pad_of[id(self._gripper.fingers[side])] = side
        self._particle_ids = {id(b): i for i, b in enumerate(self._particles.bodies)}
        self._forces = np.zeros(2)
        self._finger_speed = np.zeros(2)
        self._blown = False

        for _ in range(round(self.settle_time_s / self._dt)):
            self._gripper.update_fingers(self._dt)
            world.step()
        self._time = 0.0
        self._check_blow_up()

    def _load_robot(
        self, world: sapien.Scene, scene: SceneSpec, material: physx.PhysxMaterial
    ) -> Path:
        """Build the robot at its start pose, jaws open: a floating gripper, or the arm's
        file as a fixed-base articulation (:mod:`.arm`); returns the file loaded."""
        robot = scene.robot
        field = "robot.gripper.urdf" if robot.arm is None else "robot.arm.urdf"
        urdf = resolve_robot_file(robot.gripper.urdf if robot.arm is None else robot.arm.urdf)
        if not urdf.is_file():
            raise ValueError(f"{field} {str(urdf)!r} does not exist")
        start = pose_from_rpy(scene.gripper_start_pose[:3], scene.gripper_start_pose[3:])
        if robot.arm is None:
            self._gripper: FloatingGripper | ArmGripper = FloatingGripper(
                world,
                urdf,
                robot.gripper,
                material,
                _ROBOT_GROUPS,
                start,
                solver_iterations=self.solver_iterations,
                substep_s=self._dt,
            )
        else:
            self._gripper = ArmGripper(
                world,
                urdf,
                robot,
                material,
                _ROBOT_GROUPS,
                start,
                # The arm's foot stands on the floor: it collides with the object only.
                root_collision_groups=_ARM_ROOT_GROUPS,
                solver_iterations=self.solver_iterations,
                substep_s=self._dt,
            )
        return urdf

    def step(self, command: GripperCommand) -> None:
        """Advance one control period: the base moves along a straight line to the commanded
        TCP pose, the jaws follow the commanded speed."""
        world, spec = self._require_loaded()
        command = require_command(command)
        target = command.tcp_target
        # The jaw actuator cannot go faster than the gripper's rated speed (as on PyBullet).
        vmax = spec.robot.gripper.max_closing_speed_mps
        speed = min(max(command.finger_speed_mps, -vmax), vmax)
        period = spec.simulation.control_dt_s
        self._time += period
        if self._blown:
            return
        gripper = self._gripper
        gripper.command_fingers(speed)
        start = gripper.base_target()
        end = gripper.plan_base(target)
        forces = np.zeros(2)
        first_measured = self._substeps - self._force_substeps
        try:
            for k in range(self._substeps):
                gripper.track_base(start, end, (k + 1) / self._substeps, period)
                gripper.update_fingers(self._dt)
                if k == self._substeps - 1:
                    q_before = gripper.finger_q()
                world.step()
                if k >= first_measured:
                    forces += self._contact_forces()
        except RuntimeError:
            self._blown = True
            return
        self._forces = forces / self._force_substeps
        # Jaw speed from the last substep's travel: PhysX's joint velocity after a TGS step
        # lags the stiff jaw servo (it reads ~half the commanded speed while closing).
        self._finger_speed = (gripper.finger_q() - q_before) / self._dt
        self._check_blow_up()

    def state(self) -> BackendState:
        """The snapshot after the last step (NaN everywhere once the simulation blew up)."""
        self._require_loaded()
        g = self._gripper
        tcp = g.palm_pose()
        pads = g.pad_poses()
        vertices = self._particles.positions()
        masses = self._model.masses
        gap = pad_gap(pads, tcp)
        state = BackendState(
            time_s=self._time,
            tcp_pose=tcp,
            finger_positions_m=g.finger_q(),
            finger_velocities_mps=self._finger_speed.copy(),
            pad_gap_m=gap,
            pad_forces_n=self._forces.copy(),
            pad_poses=pads,
            link_poses=g.link_poses(),
            object_vertices=vertices,
            object_com=masses @ vertices / masses.sum(),
        )
        if self._blown:
            state = state.blown_up()
        return state

    def link_names(self) -> list[str]:
        """The URDF links in ``link_poses`` order."""
        self._require_loaded()
        return [link.name for link in self._gripper.visual_links]

    def close(self) -> None:
        """Drop the scene (PhysX frees it with the last reference)."""
        self._scene = None
        self._spec = None
        self._particles = None  # type: ignore[assignment]
        self._gripper = None  # type: ignore[assignment]

    # -- helpers ------------------------------------------------------------------------------

    @property
    def object_mesh(self) -> TetMesh:
        """The shared mesh of the loaded object (:func:`tactile_core.meshing.object_mesh`),
        whose node order ``state().object_vertices`` follows."""
        self._require_loaded()
        return self._mesh

    @property
    def particle_model(self) -> ParticleModel:
        """The particle model of the loaded object (for diagnostics and benchmarks)."""
        self._require_loaded()
        return self._model

    @property
    def physics_dt_s(self) -> float:
        """The PhysX substep in use (s)."""
        self._require_loaded()
        return self._dt

    @property
    def sapien_scene(self) -> sapien.Scene:
        """The underlying SAPIEN scene (for benchmarks that time bare ``scene.step()``)."""
        world, _ = self._require_loaded()
        return world

    def _require_loaded(self) -> tuple[sapien.Scene, SceneSpec]:
        if self._scene is None or self._spec is None:
            raise RuntimeError("SapienBackend: call load(scene) first")
        return self._scene, self._spec

    @staticmethod
    def _add_ground(world: sapien.Scene, material: physx.PhysxMaterial) -> None:
        entity = sapien.Entity()
        entity.name = "ground"
        body = physx.PhysxRigidStaticComponent()
        plane = physx.PhysxCollisionShapePlane(material)
        plane.set_collision_groups(_GROUND_GROUPS)
        body.attach(plane)
        entity.add_component(body)
        # A PhysX plane's normal is its local +x: turn it to +z.
        entity.set_pose(sapien.Pose(q=[0.7071068, 0.0, -0.7071068, 0.0]))
        world.add_entity(entity)

    def _pad_size(self) -> tuple[float, float]:
        """Pad (width, length) from the pad link's largest collision box (m)."""
        shapes = [
            s
            for s in self._gripper.pads[0].collision_shapes
            if isinstance(s, physx.PhysxCollisionShapeBox)
        ]
        if not shapes:
            return (0.02, 0.04)
        half = max((s.half_size for s in shapes), key=lambda h: float(np.prod(h)))
        return (round(2.0 * float(half[0]), 6), round(2.0 * float(half[1]), 6))

    def _contact_forces(self) -> NDArray[np.float64]:
        """Normal force (N) that the object exerts on each pad (finger contacts included)
        during the last substep: contact impulses / dt projected on the pad normal."""
        terms: tuple[list[tuple[int, float]], list[tuple[int, float]]] = ([], [])
        pad_of, particles = self._pad_of, self._particle_ids
        normals = None
        for contact in self._scene.get_contacts():  # type: ignore[union-attr]
            b0, b1 = contact.bodies
            side, sign, other = pad_of.get(id(b0)), 1.0, b1
            if side is None:
                side, sign, other = pad_of.get(id(b1)), -1.0, b0
            # Only object contacts count: a finger touching the floor is not a grip force.
            if side is None or id(other) not in particles:
                continue
            if normals is None:
                normals = [
                    p.entity_pose.to_transformation_matrix()[:3, 2] for p in self._gripper.pads
                ]
            # The impulse acts on bodies[0]; the object pushes a pad against its outward
            # normal (+z of the pad frame).
            impulse = sum(np.asarray(p.impulse, dtype=np.float64) for p in contact.points)
            terms[side].append(
                (particles[id(other)], -sign * float(np.dot(impulse, normals[side])))
            )
        # PhysX lists contacts in no fixed order: sum in particle order so that identical runs
        # give bit-identical forces.
        out = np.array([math.fsum(v for _, v in sorted(t)) for t in terms])
        return np.maximum(out, 0.0) / self._dt

    def _check_blow_up(self) -> None:
        p = self._particles.positions()
        q = self._gripper.articulation.get_qpos()
        if not (
            np.all(np.isfinite(p))
            and np.all(np.isfinite(q))
            and np.abs(p).max() < _BLOW_UP_DISTANCE_M
        ):
            self._blown = True

    def _check_node_order(self, object_pose: NDArray[np.float64], name: str) -> None:
        """The node-order contract, checked once per load: particle i spawned at node i of
        the shared mesh (lifted by the contact radius, as :func:`spawn_particles` does)."""
        expected = self._mesh.vertices @ object_pose[:3, :3].T + object_pose[:3, 3]
        expected[:, 2] += self._model.contact_radius
        got = self._particles.positions()
        error = float(np.abs(got - expected).max()) if got.shape == expected.shape else np.inf
        if error > _NODE_TOLERANCE_M:
            raise RuntimeError(
                f"SAPIEN's particles of {name!r} do not follow the nodes of "
                f"its tetrahedral mesh (largest mismatch {error:.3g} m); cannot report them "
                f"in TetMesh order"
            )

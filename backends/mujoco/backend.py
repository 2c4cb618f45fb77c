"""The MuJoCo physics backend (CPU MuJoCo 4.x, no rendering).

One :meth:`MujocoBackend.step` advances exactly ``scene.simulation.control_dt_s`` in equal
physics steps of ``scene.simulation.physics_dt_for("mujoco", default=...)`` (default 2 ms,
chosen with ``benchmarks/bench_physics_mujoco.py``) under MuJoCo's ``discrete`` integrator,
the one that runs flex elasticity (the implicit integrators refuse it) and treats the drives'
stiffness and damping implicitly. The model is built by :mod:`.model`: the robot from its
URDF (MuJoCo's compiler, pad links kept as bodies), the object as a flex of the core's
tetrahedral mesh: St. Venant-Kirchhoff with ``stiffness="engine"``, Neo-Hookean with
``"reference"`` (:attr:`MujocoBackend.elasticity`).

Faults: MuJoCo does not raise on a numerical blow-up. After a bad acceleration it resets the
data to the model's initial state and counts a warning; its St. Venant-Kirchhoff elasticity
turns tetrahedra inside out under large squeezes (beyond ~40 %). Both are detected after every
physics step (the warning counters) and control period (the signed volume of every
tetrahedron) and reported through the state: all NaN, which the core's state check rejects
(the episode ends with ``sim_error``), except where inverted tetrahedra come with a squeeze past
the object's compression limit, when the state is reported as it is and the core judges the
object broken. A silent reset is never passed on.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import ClassVar

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from tactile_core.base.geometry import pose_from_rpy, pose_to_xyz_ypr
from tactile_core.meshing import TetMesh, object_mesh
from tactile_core.physics.backend import (
    BackendState,
    GripperCommand,
    SimulationError,
    pad_gap,
    register_backend,
    require_command,
)
from tactile_core.physics.calibration import scene_modulus_factor
from tactile_core.specs import GripperSpec, SceneSpec

from .model import BuiltModel, ContactParams, DriveGains, build_model

STIFFNESS_CALIBRATION_PATH = Path(__file__).with_name("stiffness_calibration.json")
"""The MuJoCo table of :mod:`tactile_core.physics.calibration` (shipped with the backend)."""
BLOW_UP_DISTANCE_M = 100.0
"""A node beyond this distance (m) from the origin means the simulation has exploded."""
ARM_START_TOLERANCE_M = 0.005
"""Largest TCP error (m) of the arm's IK start posture before the start pose is refused."""
_BAD_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
)
_LOG = logging.getLogger(__name__)


def _log_engine_warning(message: str) -> None:
    _LOG.warning("MuJoCo: %s", message.strip())


# MuJoCo's default warning handler prints and appends to MUJOCO_LOG.TXT in the working
# directory; the backend reports the faults itself (see the module doc), so the engine's own
# line goes to this module's logger instead.
mujoco.set_mju_user_warning(_log_engine_warning)
_MODEL_CACHE: dict[tuple[object, ...], BuiltModel] = {}
_MODEL_CACHE_SIZE = 16


def finger_gains(gains: DriveGains, spec: GripperSpec, dt_s: float) -> tuple[float, float]:
    """(kp, kv) of the jaw servos: the set-point may lead the jaw by the travel at which the
    drive reaches the force limit, which caps the jaw speed at that lead per step. Where the
    default stiffness would cap it below 1.25x the gripper's top speed (a weak, fast gripper or
    a long physics step; neither shipped gripper at 2 ms), the stiffness is lowered until it
    does not, the damping with it (same damping ratio)."""
    kp, kv = gains.finger_kp, gains.finger_kv
    cap = spec.force_limit_n / (1.25 * spec.max_closing_speed_mps * dt_s)
    if cap < kp:
        kv *= math.sqrt(cap / kp)
        kp = cap
    return kp, kv


@register_backend("mujoco")
class MujocoBackend:
    """MuJoCo backend: a flex deformable, a floating gripper or an arm."""

    name: ClassVar[str] = "mujoco"
    capabilities: ClassVar[frozenset[str]] = frozenset({"floating_base", "arm", "mesh_objects"})
    """What this engine runs (see :data:`tactile_core.physics.backend.CAPABILITIES`)."""
    default_physics_dt_s: ClassVar[float] = 0.002
    """Physics step (s) where the spec gives none for :attr:`name`: the longest at which the
    contacts stay stable; ``benchmarks/bench_physics_mujoco.py`` tabulates what a shorter
    one changes."""
    force_window_s: ClassVar[float] = 0.01
    """Pad forces are the mean contact force over the physics steps of the last 10 ms of a
    control period (a contact on a node flickers from step to step)."""
    gains: ClassVar[DriveGains] = DriveGains()
    contact: ClassVar[ContactParams] = ContactParams()
    elasticity: ClassVar[Mapping[str, str]] = MappingProxyType(
        {"engine": "stvk", "reference": "neo_hookean"}
    )
    """The object's material model (:data:`.model.ELASTICITY_MODELS`) per
    ``SimulationSpec.stiffness``: MuJoCo's own St. Venant-Kirchhoff for ``"engine"``, and for
    ``"reference"`` the Neo-Hookean material, whose compression follows the FEM reference's
    over the calibrated range (StVK softens under compression, see docs/mujoco.md)."""
    ik_iterations: ClassVar[int] = 4
    """Damped least-squares iterations per physics step for an arm (seeded with the last
    solution, the target moves little per step); the start posture gets 200."""
    ik_damping: ClassVar[float] = 1e-4
    stiffness_calibration_path: ClassVar[Path | None] = STIFFNESS_CALIBRATION_PATH
    """This engine's table of modulus factors fitted against the FEM reference
    (:mod:`tactile_core.physics.calibration`; ``python -m benchmarks.fidelity.calibrate`` writes
    it),
    applied with ``SimulationSpec.stiffness="reference"``."""

    def __init__(self) -> None:
        self._built: BuiltModel | None = None
        self._data: mujoco.MjData | None = None
        self._scene: SceneSpec | None = None
        self.modulus_factor = 1.0
        """The factor the loaded object's Young's modulus was scaled by (1.0: uncalibrated)."""
        self.fault: str | None = None
        """Why the last state is not the simulation's (a reset or inverted elements), or
        None."""

    # -- Protocol -----------------------------------------------------------------------------

    def load(self, scene: SceneSpec) -> None:
        """Build floor, robot (jaws open, at the start pose) and the resting object."""
        if not isinstance(scene, SceneSpec):
            raise TypeError(f"load() needs a SceneSpec, got {type(scene).__name__}")
        self.close()
        sim = scene.simulation
        self._substeps = sim.substeps_for(self.name, self.default_physics_dt_s)
        self._dt = sim.control_dt_s / self._substeps
        self._force_steps = min(self._substeps, max(1, round(self.force_window_s / self._dt)))
        self.modulus_factor = scene_modulus_factor(scene, self.stiffness_calibration_path)
        material = self.elasticity[sim.stiffness]
        self._mesh = object_mesh(scene.object)
        object_pose = pose_from_rpy(scene.object_position_m, (0.0, 0.0, scene.object_yaw_rad))
        key = (
            scene.robot,
            scene.object,
            sim,
            scene.object_position_m,
            scene.object_yaw_rad,
            self.modulus_factor,
            self._dt,
            id(self._mesh),
            self.gains,
            self.contact,
            material,
        )
        built = _MODEL_CACHE.get(key)
        if built is None:
            built = build_model(
                scene,
                self._mesh,
                object_pose,
                self.modulus_factor,
                self._dt,
                self.gains,
                self.contact,
                material,
            )
            if len(_MODEL_CACHE) >= _MODEL_CACHE_SIZE:
                _MODEL_CACHE.pop(next(iter(_MODEL_CACHE)))
            _MODEL_CACHE[key] = built
        m = built.model
        d = mujoco.MjData(m)
        self._built, self._data = built, d
        grip = scene.robot.gripper
        self._kp_finger, self._kv_finger = finger_gains(self.gains, grip, self._dt)
        for a in built.finger_actuators:
            m.actuator_gainprm[a, 0] = self._kp_finger
            m.actuator_biasprm[a, 1:3] = [-self._kp_finger, -self._kv_finger]
        start = pose_from_rpy(scene.gripper_start_pose[:3], scene.gripper_start_pose[3:])
        if scene.robot.arm is None:
            q = self._pose_to_base_q(start)
            d.qpos[list(built.base_qpos)] = q
            self._base_q = q
        else:
            self._ik_data = mujoco.MjData(m)
            home = np.asarray(scene.robot.arm.home_joint_positions_rad, dtype=np.float64)
            q = self._ik(start, home, 200)
            miss = self._tcp_error(start, q)
            if miss > ARM_START_TOLERANCE_M:
                raise ValueError(
                    f"gripper_start_pose {scene.gripper_start_pose} is out of reach of robot "
                    f"{scene.robot.name!r} (base at {scene.robot.arm.base_position_m}): the arm "
                    f"ends {1e3 * miss:.1f} mm away"
                )
            d.qpos[list(built.arm_qpos)] = q
            self._arm_q = q
            self._tcp_target = start
        self._setpoint = np.zeros(2)
        self._speed = 0.0
        self._set_drives(np.zeros(len(built.base_qpos)), np.zeros(len(built.arm_qpos)))
        self._set_fingers(np.zeros(2))
        mujoco.mj_forward(m, d)
        self._rest_volumes = self._mesh.tet_volumes()
        self._time = 0.0
        self._forces = np.zeros(2)
        self._blown = False
        self.fault = None
        self._scene = scene

    def step(self, command: GripperCommand) -> None:
        """One control period: the TCP target is approached along a straight line (and by
        slerp for an arm) over the physics steps, the jaws follow the commanded speed."""
        built, d, scene = self._require_loaded()
        command = require_command(command)
        vmax = scene.robot.gripper.max_closing_speed_mps
        self._speed = min(max(command.finger_speed_mps, -vmax), vmax)
        period = scene.simulation.control_dt_s
        self._time += period
        if self._blown:
            return
        m = built.model
        target = command.tcp_target
        n = self._substeps
        if scene.robot.arm is None:
            q0 = self._base_q
            q1 = self._pose_to_base_q(target, near=q0)
            rate = (q1 - q0) / period
        else:
            r0 = Rotation.from_matrix(self._tcp_target[:3, :3])
            delta = (r0.inv() * Rotation.from_matrix(target[:3, :3])).as_rotvec()
            p0, p1 = self._tcp_target[:3, 3], target[:3, 3]
        forces = np.zeros(2)
        try:
            for k in range(n):
                frac = (k + 1) / n
                if scene.robot.arm is None:
                    self._base_q = q0 + frac * (q1 - q0)
                    self._set_drives(rate, np.zeros(0))
                else:
                    pose = np.eye(4)
                    pose[:3, 3] = p0 + frac * (p1 - p0)
                    pose[:3, :3] = (r0 * Rotation.from_rotvec(frac * delta)).as_matrix()
                    q = self._ik(pose, self._arm_q, self.ik_iterations)
                    self._set_drives(np.zeros(0), (q - self._arm_q) / self._dt)
                    self._arm_q = q
                self._update_fingers()
                mujoco.mj_step(m, d)
                if self._engine_reset(d):
                    return
                if k >= n - self._force_steps:
                    forces += self._contact_forces()
        except mujoco.FatalError as err:
            raise SimulationError(f"MuJoCo failed to step: {err}") from err
        if scene.robot.arm is not None:
            self._tcp_target = np.array(target, dtype=np.float64)
        self._forces = forces / self._force_steps
        self._check_state()

    def state(self) -> BackendState:
        """The snapshot after the last step (NaN everywhere after a fault, see the module)."""
        built, d, _ = self._require_loaded()
        poses = _body_poses(d, built.robot_bodies)
        tcp = _body_poses(d, (built.tcp_body,))[0]
        pads = _body_poses(d, built.pad_bodies)
        nodes = self._nodes()
        masses = built.vertex_masses
        state = BackendState(
            time_s=self._time,
            tcp_pose=tcp,
            finger_positions_m=d.qpos[list(built.finger_qpos)].astype(np.float64),
            finger_velocities_mps=d.qvel[list(built.finger_dof)].astype(np.float64),
            pad_gap_m=pad_gap(pads, tcp),
            pad_forces_n=self._forces.copy(),
            pad_poses=pads,
            link_poses=poses,
            object_vertices=nodes,
            object_com=masses @ nodes / masses.sum(),
        )
        return state.blown_up() if self._blown else state

    def link_names(self) -> list[str]:
        """The URDF links, in ``link_poses`` order."""
        built, _, _ = self._require_loaded()
        return list(built.link_names)

    def close(self) -> None:
        """Drop the simulation data; ``load`` may be called again afterwards."""
        self._built = None
        self._data = None
        self._scene = None

    # -- extras -------------------------------------------------------------------------------

    @property
    def object_mesh(self) -> TetMesh:
        """The shared mesh of the loaded object, whose node order ``state().object_vertices``
        follows."""
        self._require_loaded()
        return self._mesh

    @property
    def physics_dt_s(self) -> float:
        """The physics step in use (s)."""
        self._require_loaded()
        return self._dt

    @property
    def mj_model(self) -> mujoco.MjModel:
        """The compiled model (for benchmarks and diagnostics)."""
        built, _, _ = self._require_loaded()
        return built.model

    @property
    def mj_data(self) -> mujoco.MjData:
        """The simulation data (for benchmarks, diagnostics and fault-injection tests)."""
        _, d, _ = self._require_loaded()
        return d

    def inverted_elements(self) -> int:
        """How many tetrahedra of the object are now inside out (signed volume <= 0)."""
        self._require_loaded()
        return int(np.count_nonzero(self._mesh.tet_volumes(self._nodes()) <= 0.0))

    # -- helpers ------------------------------------------------------------------------------

    def _require_loaded(self) -> tuple[BuiltModel, mujoco.MjData, SceneSpec]:
        if self._built is None or self._data is None or self._scene is None:
            raise RuntimeError("MujocoBackend: call load(scene) first")
        return self._built, self._data, self._scene

    def _nodes(self) -> NDArray[np.float64]:
        assert self._built is not None and self._data is not None
        return np.array(self._data.xpos[self._built.vertex_bodies], dtype=np.float64)

    def _set_drives(self, base_rate: NDArray[np.float64], arm_rate: NDArray[np.float64]) -> None:
        """Base or arm actuator controls: the target plus the velocity fed forward."""
        built, d = self._built, self._data
        assert built is not None and d is not None
        g = self.gains
        if built.base_actuators:
            kv_over_kp = np.array([g.base_kv / g.base_kp] * 3 + [g.base_rot_kv / g.base_rot_kp] * 3)
            d.ctrl[list(built.base_actuators)] = self._base_q + kv_over_kp * base_rate
        if built.arm_actuators:
            d.ctrl[list(built.arm_actuators)] = self._arm_q + g.arm_kv / g.arm_kp * arm_rate

    def _set_fingers(self, rate: NDArray[np.float64]) -> None:
        built, d = self._built, self._data
        assert built is not None and d is not None
        d.ctrl[list(built.finger_actuators)] = (
            self._setpoint + self._kv_finger / self._kp_finger * rate
        )

    def _update_fingers(self) -> None:
        """Move each jaw's set-point by one physics step at the commanded speed. The set-point
        leads the jaw by at most the travel at which the drive reaches the force limit, so a
        blocked jaw pushes with exactly the limit (the actuator's force range) and does not
        wind up (as on SAPIEN)."""
        built, d, scene = self._require_loaded()
        grip = scene.robot.gripper
        q = d.qpos[list(built.finger_qpos)]
        lead = grip.force_limit_n / self._kp_finger
        sp = np.clip(self._setpoint + self._speed * self._dt, q - lead, q + lead)
        sp = np.clip(sp, 0.0, grip.max_finger_travel_m)
        rate = (sp - self._setpoint) / self._dt
        self._setpoint = sp
        self._set_fingers(rate)

    def _contact_forces(self) -> NDArray[np.float64]:
        """Force (N) with which the object pushes each jaw's pad and finger along the pad
        normal during the last physics step: the contact forces (normal and friction) summed
        with their signs, then floored at 0, as on SAPIEN. A contact's force is signed by
        which of its two sides the jaw is; taking each contact's magnitude instead counted
        the friction of the finger's slanted contacts as grip (up to +5 N on a Panda jaw)."""
        built, d = self._built, self._data
        assert built is not None and d is not None
        out = np.zeros(2)
        if d.ncon == 0:
            return out
        contacts = d.contact
        geoms = np.asarray(contacts.geom)
        flexes = np.asarray(contacts.flex)
        wrench = np.zeros(6)
        for i in range(d.ncon):
            if built.flex_id not in flexes[i]:
                continue
            # The contact normal points from the first side to the second, and
            # mj_contactForce gives the force on the second side in the contact frame.
            first = int(geoms[i][0]) >= 0
            jaw_geom = int(geoms[i][0] if first else geoms[i][1])
            for side in (0, 1):
                if jaw_geom in built.jaw_geoms[side]:
                    mujoco.mj_contactForce(built.model, d, i, wrench)
                    frame = np.asarray(contacts.frame[i]).reshape(3, 3)
                    on_object = frame.T @ wrench[:3] if first else -(frame.T @ wrench[:3])
                    # The pad's +z points out of its face, into the object.
                    normal = d.xmat[built.pad_bodies[side]].reshape(3, 3)[:, 2]
                    out[side] += float(on_object @ normal)
        return np.maximum(out, 0.0)

    def _engine_reset(self, d: mujoco.MjData) -> bool:
        """True (and the backend marked blown) when MuJoCo has counted a bad position,
        velocity or acceleration: it has then reset the data to the initial state."""
        for w in _BAD_WARNINGS:
            if d.warning[w].number > 0:
                self._blown = True
                self.fault = (
                    f"MuJoCo reset the simulation after a bad {mujoco.mjtWarning(w).name[10:]} "
                    f"(at dof {d.warning[w].lastinfo})"
                )
                return True
        return False

    def _check_state(self) -> None:
        """After a control period: non-finite or far-flung nodes, or inverted tetrahedra."""
        _, d, scene = self._require_loaded()
        nodes = self._nodes()
        if not (np.isfinite(nodes).all() and np.isfinite(d.qpos).all()) or (
            np.abs(nodes).max() >= BLOW_UP_DISTANCE_M
        ):
            self._blown = True
            self.fault = "the simulation diverged (non-finite or far-flung nodes)"
            return
        inverted = int(np.count_nonzero(self._mesh.tet_volumes(nodes) <= 0.0))
        if inverted == 0:
            return
        state = self.state()
        compression = 1.0 - state.pad_gap_m / scene.object.rest_width_m
        limit = scene.object.material.compression_limit
        self.fault = (
            f"{inverted} of {len(self._mesh.tets)} tetrahedra of {scene.object.name!r} inverted "
            f"at {compression:.0%} compression (limit {limit:.0%})"
        )
        # Past the object's limit the squeeze itself has broken it: the core judges that from
        # the state as it is. Below it the elasticity has failed, which no state may hide.
        if compression <= limit:
            self._blown = True

    @staticmethod
    def _pose_to_base_q(
        pose: NDArray[np.float64], near: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        """Virtual joint values (x, y, z, yaw, pitch, roll) of a palm pose, angles nearest
        ``near`` (:func:`tactile_core.base.geometry.pose_to_xyz_ypr`)."""
        return pose_to_xyz_ypr(pose, near)

    def _fk(self, q: NDArray[np.float64]) -> mujoco.MjData:
        built = self._built
        assert built is not None
        data = self._ik_data
        data.qpos[list(built.arm_qpos)] = q
        mujoco.mj_kinematics(built.model, data)
        mujoco.mj_comPos(built.model, data)
        return data

    def _tcp_error(self, pose: NDArray[np.float64], q: NDArray[np.float64]) -> float:
        built = self._built
        assert built is not None
        data = self._fk(q)
        return float(np.linalg.norm(data.xpos[built.tcp_body] - pose[:3, 3]))

    def _ik(
        self, pose: NDArray[np.float64], seed: NDArray[np.float64], iterations: int
    ) -> NDArray[np.float64]:
        """Arm joint positions that put the TCP at ``pose`` (damped least squares on the TCP
        body's Jacobian, from ``seed``, clipped to the joint limits)."""
        built = self._built
        assert built is not None
        m = built.model
        dofs = list(built.arm_dof)
        q = np.array(seed, dtype=np.float64)
        jacp = np.zeros((3, m.nv))
        jacr = np.zeros((3, m.nv))
        lam2 = self.ik_damping**2
        for _ in range(iterations):
            data = self._fk(q)
            x = data.xpos[built.tcp_body]
            rot = data.xmat[built.tcp_body].reshape(3, 3)
            err = np.concatenate(
                [pose[:3, 3] - x, Rotation.from_matrix(pose[:3, :3] @ rot.T).as_rotvec()]
            )
            if float(np.abs(err).max()) < 1e-9:
                break
            mujoco.mj_jacBody(m, data, jacp, jacr, built.tcp_body)
            jac = np.vstack([jacp[:, dofs], jacr[:, dofs]])
            dq = jac.T @ np.linalg.solve(jac @ jac.T + lam2 * np.eye(6), err)
            q = np.clip(q + dq, built.arm_range[:, 0], built.arm_range[:, 1])
        return q


def _body_poses(d: mujoco.MjData, bodies: tuple[int, ...]) -> NDArray[np.float64]:
    idx = list(bodies)
    out = np.zeros((len(idx), 4, 4))
    out[:, :3, :3] = d.xmat[idx].reshape(-1, 3, 3)
    out[:, :3, 3] = d.xpos[idx]
    out[:, 3, 3] = 1.0
    return out

"""A backend to copy: a small reference engine in pure numpy that passes every check of the
conformance kit, written as the example a porter reads.

It is a working :class:`tactile_core.PhysicsBackend` with no engine behind it: the floating
gripper's two pads are kinematic boxes on servo-driven jaws (the same jaw control, force clamp
and TCP tracking as the shipped engines), the object's tetrahedral mesh is a lumped-mass
St. Venant-Kirchhoff FEM body (from the ``MaterialSpec``'s E and nu), the floor and the pads push
by penalty with Coulomb friction, under gravity, at a small fixed substep. It is conformant,
not physically faithful: no contact between the object and the fingers or palm (only the pad
boxes), stiffness-proportional damping capped at what the explicit step keeps stable, no
calibration against the FEM reference, and only a floating gripper (``RobotSpec.arm`` None)
with box and cylinder objects (``capabilities``). Each method's docstring says what the
contract asks, which conformance check verifies it, and where a real engine's call goes.

Copy this file into your own package, rename it (the ``BACKEND_NAME`` line), and register it
one of two ways (importing this module registers nothing):

* by decorator, in your package's module::

      from tactile_core import register_backend

      @register_backend("myengine")
      class MyEngineBackend: ...

* by entry point, so ``backend="myengine"`` works without importing your package first (in
  your ``pyproject.toml``)::

      [project.entry-points."tactile_grasp.backends"]
      myengine = "my_package.backend:MyEngineBackend"

Then prove it with the conformance kit, at once (``check_backend("myengine")`` raises
``ConformanceError`` naming the first failed check) or as one pytest test per check
(``test_myengine = backend_conformance_test("myengine")``); the check names below are those of
``tactile_core.testing.backend_checks()``. Conventions (:mod:`tactile_core.physics.backend`):
world z up, floor at z = 0, metres, newtons, seconds, 4x4 poses; the TCP midway between the pad
surfaces, fingers along -z, closing along x, the left finger on -x.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from tactile_core import (
    BackendState,
    GripperCommand,
    SceneSpec,
    SimulationError,
    object_mesh,
    require_command,
)
from tactile_core.base.geometry import pose_from_rpy
from tactile_core.physics.backend import pad_gap
from tactile_core.scene.urdf import (
    finger_link_names,
    pad_geometry,
    robot_file,
    robot_link_names,
    urdf_link_poses,
)

BACKEND_NAME = "template"
"""The name it is registered under: the one line a copy must change."""

Array = NDArray[np.float64]


class TemplateBackend:
    """Reference engine: kinematic pad boxes on servo jaws, an FEM object, penalty contacts.

    Check ``protocol_methods``: a ``name`` and every method of ``PROTOCOL_METHODS``."""

    name: ClassVar[str] = BACKEND_NAME
    """The name it is registered under (``backend="template"``)."""
    capabilities: ClassVar[frozenset[str]] = frozenset({"floating_base"})
    """What it can run (names from ``tactile_core.physics.backend.CAPABILITIES``): the env refuses a
    robot or object needing anything else before any world is built. Add ``"arm"`` and
    ``"mesh_objects"`` once ``load`` builds them."""
    default_physics_dt_s: ClassVar[float] = 5e-4
    """Physics substep (s) where the scene gives none for :attr:`name`. The stiffest elastic
    mode of the catalogue's objects is ~1400 rad/s, so omega x dt ~ 0.7, well inside the
    explicit step's limit of 2; a finer mesh needs a shorter step."""
    contact_omega_per_dt: ClassVar[float] = 0.5
    """Penalty stiffness of each node is its mass x (this / dt)^2: the contact's own period is
    about 12 substeps on any mesh, so the explicit step stays stable."""
    contact_damping_ratio: ClassVar[float] = 0.3
    """Damping of each node's pad spring, as a fraction of its critical damping."""
    deformation_damping_per_s: ClassVar[float] = 1000.0
    """Rate (1/s) at which the object's deformation velocities decay (its rigid motion is not
    damped). It stands in for ``MaterialSpec.damping`` (stiffness-proportional), which an
    explicit step cannot take at the catalogue's 0.01 s: at 1000 1/s the lowest modes of the
    catalogue objects (~160 rad/s) are overdamped, so a dropped object lands and rests
    instead of hopping (at 100 1/s the box bounces back to a third of its drop height)."""
    pad_depth_m: ClassVar[float] = 0.01
    """How far behind a pad's surface a node still counts as touching it (the finger is not a
    collider here; a node pressed deeper is let through rather than flung out)."""
    jaw_mass_kg: ClassVar[float] = 0.06
    """Mass of one jaw (finger and pad of the 2F-85) that its servo drives."""
    windup_m: ClassVar[float] = 0.003
    """Largest lead of a jaw's set-point over its position (PyBullet's servo): a blocked jaw
    presses with the force limit and a zero command keeps the force it reached."""
    force_window_s: ClassVar[float] = 0.01
    """The reported pad force is the mean over the last 10 ms of a control period."""
    blow_up_distance_m: ClassVar[float] = 100.0

    def __init__(self) -> None:
        """Construct with no arguments and start no engine yet: ``load`` does."""
        self._scene: SceneSpec | None = None

    # -- the Protocol --------------------------------------------------------------------------

    def load(self, scene: SceneSpec) -> None:
        """(Re)build the world from ``scene`` alone: the floor (z = 0), the robot at
        ``scene.gripper_start_pose`` with the jaws open, the object (the nodes of
        ``tactile_core.object_mesh(scene.object)``, keeping their order) with its bottom-centre
        at ``scene.object_position_m``, gravity ``scene.simulation.gravity_mps2`` down, physics
        at ``scene.simulation.physics_dt_for(self.name, default=...)``. Calling it again resets
        everything; nothing of an earlier world survives. (An engine creates its world, loads
        the robot's URDF and the object's tet mesh here.)

        Checks: ``initial_state`` (pose, open jaws, node order and placement, pad frames),
        ``object_rests_stably``, ``free_fall_and_rest`` (the object falls at the scene's g,
        lands and rests), ``load_resets`` (a second load, or close() then load(), gives the
        first load's state bit for bit)."""
        if not isinstance(scene, SceneSpec):
            raise TypeError(f"load() needs a SceneSpec, got {type(scene).__name__}")
        if scene.robot.arm is not None:
            raise ValueError(
                f"backend {self.name!r} drives only a floating gripper (RobotSpec.arm None); "
                f"robot {scene.robot.name!r} has an arm"
            )
        self.close()
        sim, grip = scene.simulation, scene.robot.gripper
        self._substeps = sim.substeps_for(self.name, self.default_physics_dt_s)
        self._dt = sim.control_dt_s / self._substeps
        self._window = min(self._substeps, max(1, round(self.force_window_s / self._dt)))

        # The robot, from the one URDF reader: every link's frame in the TCP frame, jaws open.
        # Links of a jaw (its pad, the finger joint's child) slide along that pad's normal.
        frames = urdf_link_poses(robot_file(scene.robot))
        to_tcp = np.linalg.inv(frames[grip.base_link])
        self._links = list(robot_link_names(scene.robot))
        self._link_rest = np.stack([to_tcp @ frames[n] for n in self._links])
        self._pads = pad_geometry(scene.robot)
        self._closing = np.stack([p.pose_in_tcp[:3, 2] for p in self._pads])  # (2, 3)
        self._pad_rows = [self._links.index(p.link) for p in self._pads]
        self._pad_rest = self._link_rest[self._pad_rows]
        moving = set(finger_link_names(scene.robot))
        self._jaw_of_link = np.array(
            [
                -1 if n not in moving else (0 if self._link_rest[i, 0, 3] < 0 else 1)
                for i, n in enumerate(self._links)
            ]
        )
        for side, row in enumerate(self._pad_rows):
            self._jaw_of_link[row] = side
        # The jaw servo (as PyBullet's): stiff enough to reach the clamp within the wind-up,
        # capped where an explicit PD on the jaw's mass stays stable.
        m = self.jaw_mass_kg
        self._kp = min(1.2 * grip.force_limit_n / self.windup_m, (1.5 / self._dt) ** 2 * m)
        self._kd = 2.0 * 0.7 * np.sqrt(self._kp * m)
        self._lead_m = max(self.windup_m, 1.2 * grip.force_limit_n / self._kp)
        self._q, self._qd, self._target = np.zeros(2), np.zeros(2), np.zeros(2)
        self._speed = 0.0
        self._tcp = pose_from_rpy(scene.gripper_start_pose[:3], scene.gripper_start_pose[3:])

        # The object: nodes in the mesh's order, placed and yawed; lumped masses; rest shapes.
        mesh = object_mesh(scene.object)
        place = pose_from_rpy(scene.object_position_m, (0.0, 0.0, scene.object_yaw_rad))
        self._x = mesh.vertices @ place[:3, :3].T + place[:3, 3]
        self._v = np.zeros_like(self._x)
        self._tets = np.asarray(mesh.tets, dtype=np.int64)
        dm = self._edges(self._x)
        self._dm_inv = np.linalg.inv(dm)
        self._vol = np.abs(np.linalg.det(dm)) / 6.0
        # Nodal forces of an element are -V P Dm^-T (columns: its nodes 1-3; node 0 the rest).
        self._to_forces = -self._vol[:, None, None] * np.transpose(self._dm_inv, (0, 2, 1))
        density = scene.object.mass_kg / self._vol.sum()
        self._corners = self._tets.reshape(-1)
        self._mass = self._scatter(np.repeat(self._vol[:, None] * density / 4.0, 4, axis=1))
        material = scene.object.material
        self._mu, self._lam = material.lame_mu_pa, material.lame_lambda_pa
        self._decay = np.exp(-self.deformation_damping_per_s * self._dt)
        self._friction = material.friction
        omega = self.contact_omega_per_dt / self._dt
        self._k_contact = self._mass * omega**2
        self._c_contact = 2.0 * self.contact_damping_ratio * self._mass * omega
        self._gravity = np.array([0.0, 0.0, -sim.gravity_mps2])

        self._time = 0.0
        self._forces = np.zeros(2)
        self._blown = False
        self._pad_poses = self._pads_at(self._tcp, self._q)
        self._scene = scene

    def step(self, command: GripperCommand) -> None:
        """Advance exactly ``scene.simulation.control_dt_s``: move the TCP towards
        ``command.tcp_target`` and each jaw at ``command.finger_speed_mps`` clamped to
        +-``GripperSpec.max_closing_speed_mps``, each jaw's drive force clamped to
        ``GripperSpec.force_limit_n``. Never raise for a numerical blow-up (let it show in
        :meth:`state`); raise :class:`SimulationError` when the engine itself fails.

        Here the TCP moves along the straight line (and the rotation's shortest arc) to the
        target over the substeps, as MuJoCo's floating base does. (An engine sets its base
        drive and jaw targets, then calls its own step function in the loop below.)

        Checks: ``time_and_copies``, ``jaws_follow_speed_in_free_air``,
        ``closing_speed_clamped`` (2x the rated speed moves no faster than it),
        ``squeeze_and_hold``, ``squeeze_deforms`` (the object is soft: its nodes move
        relative to each other), ``pad_force_follows_clamp``, ``force_limit_holds``,
        ``full_force_breaks_object``, ``lift_carries_object`` (friction carries it),
        ``deterministic`` (same scene and commands, bit-identical states) and
        ``divergence_contract`` (only SimulationError, never another exception)."""
        command = require_command(command)
        scene = self._require_loaded()
        vmax = scene.robot.gripper.max_closing_speed_mps
        self._speed = min(max(command.finger_speed_mps, -vmax), vmax)
        self._time += scene.simulation.control_dt_s
        if self._blown:
            return  # a diverged world stays diverged until the next load
        n = self._substeps
        start, goal = self._tcp, command.tcp_target
        turn = Rotation.from_matrix(start[:3, :3]).inv() * Rotation.from_matrix(goal[:3, :3])
        fracs = np.arange(1, n + 1) / n
        rotations = (
            start[:3, :3] @ Rotation.from_rotvec(np.outer(fracs, turn.as_rotvec())).as_matrix()
        )
        forces = np.zeros(2)
        try:
            # A diverging scene overflows; that shows in the state, not as numpy warnings.
            with np.errstate(all="ignore"):
                for k in range(n):
                    tcp = np.eye(4)
                    tcp[:3, :3] = rotations[k]
                    tcp[:3, 3] = start[:3, 3] + fracs[k] * (goal[:3, 3] - start[:3, 3])
                    pad_forces = self._substep(tcp)
                    if k >= n - self._window:
                        forces += pad_forces
        except (FloatingPointError, np.linalg.LinAlgError) as err:  # an engine's own error type
            raise SimulationError(f"{self.name}: the engine failed: {err}") from err
        self._forces = forces / self._window
        finite = np.isfinite(self._x).all() and np.isfinite(self._q).all()
        if not finite or np.abs(self._x).max() > self.blow_up_distance_m:
            self._blown = True

    def state(self) -> BackendState:
        """The snapshot after the last step, every array a fresh copy the caller may change:
        the measured TCP pose, jaw travel from open and closing speed, the pad gap, the
        normal force the object exerts on each pad (>= 0), the pad and link poses (one row
        per :meth:`link_names` entry), the object's deformed nodes in mesh order and its
        centre of mass. After a blow-up return NaN or far-flung values; never raise.
        (An engine reads its bodies', joints' and nodes' states here.)

        Checks: ``initial_state`` (every field's shape, finite values), ``time_and_copies``
        (arrays are copies) and every physics check, which reads nothing else."""
        self._require_loaded()
        links = self._link_poses(self._tcp, self._q)
        pads = links[self._pad_rows]
        state = BackendState(
            time_s=self._time,
            tcp_pose=self._tcp.copy(),
            finger_positions_m=self._q.copy(),
            finger_velocities_mps=self._qd.copy(),
            pad_gap_m=pad_gap(pads, self._tcp),
            pad_forces_n=self._forces.copy(),
            pad_poses=pads,
            link_poses=links,
            object_vertices=self._x.copy(),
            object_com=self._mass @ self._x / self._mass.sum(),
        )
        return state.blown_up() if self._blown else state

    def link_names(self) -> list[str]:
        """The URDF name of every row of ``BackendState.link_poses``, constant after
        :meth:`load`; it must include ``GripperSpec.base_link`` and both ``pad_links`` (whose
        rows equal ``pad_poses``) and every link with a ``<visual>``: here every link of the
        robot's URDF, in file order.

        Checks: ``initial_state``, ``time_and_copies``."""
        self._require_loaded()
        return list(self._links)

    def close(self) -> None:
        """Release the engine; :meth:`load` must work again afterwards.

        Checks: ``load_resets``; every check's runner calls it at the end."""
        self._scene = None

    # -- the engine ----------------------------------------------------------------------------

    def _require_loaded(self) -> SceneSpec:
        if self._scene is None:
            raise RuntimeError(f"backend {self.name!r}: call load(scene) first")
        return self._scene

    def _edges(self, x: Array) -> Array:
        """(T, 3, 3): each tetrahedron's three edges from its first node, as columns."""
        t = self._tets
        return np.transpose(x[t[:, 1:]] - x[t[:, :1]], (0, 2, 1))

    def _scatter(self, per_corner: Array) -> Array:
        """Sum values given per tetrahedron corner, (T, 4) or (T, 4, 3), onto the nodes."""
        n = len(self._x)
        flat = per_corner.reshape(len(self._corners), -1)
        out = [
            np.bincount(self._corners, flat[:, d], minlength=n).astype(np.float64)
            for d in range(flat.shape[1])
        ]
        return np.stack(out, axis=1) if per_corner.ndim == 3 else out[0]

    def _link_poses(self, tcp: Array, travel: Array) -> Array:
        """(L, 4, 4) world poses: each jaw's links slid by its travel along its closing axis."""
        local = self._link_rest.copy()
        for side in (0, 1):
            rows = self._jaw_of_link == side
            local[rows, :3, 3] += travel[side] * self._closing[side]
        return tcp @ local

    def _pads_at(self, tcp: Array, travel: Array) -> Array:
        """(2, 4, 4) world poses of the pads: the rows of :meth:`_link_poses` for the pads."""
        local = self._pad_rest.copy()
        local[:, :3, 3] += travel[:, None] * self._closing
        return tcp @ local

    def _elastic_forces(self) -> Array:
        """Node forces of the St. Venant-Kirchhoff elements: first Piola stress
        P = F (2 mu E + lambda tr(E) I), E = (F^T F - I) / 2, on each rest volume."""
        f = self._edges(self._x) @ self._dm_inv
        strain = 0.5 * (np.transpose(f, (0, 2, 1)) @ f - np.eye(3))
        trace = np.trace(strain, axis1=1, axis2=2)[:, None, None]
        h = f @ (2.0 * self._mu * strain + self._lam * trace * np.eye(3)) @ self._to_forces
        corners = np.concatenate([-h.sum(axis=2, keepdims=True), h], axis=2)  # (T, 3, 4)
        return self._scatter(np.transpose(corners, (0, 2, 1)))

    def _damp_deformation(self, v: Array) -> Array:
        """The node velocities less the body's rigid motion (linear and angular momentum kept)
        decay by exp(-rate dt): damping of the deformation alone, stable at any step."""
        m, x = self._mass, self._x
        com, v_com = m @ x / m.sum(), m @ v / m.sum()
        r = x - com
        momentum = m @ _cross(r, v - v_com)
        inertia = np.eye(3) * (m @ (r * r).sum(axis=1)) - (m[:, None] * r).T @ r
        spin = np.linalg.solve(inertia, momentum)
        rigid = v_com + _cross(np.broadcast_to(spin, r.shape), r)
        return rigid + (v - rigid) * self._decay

    def _penalty(self, depth: Array, rel_v: Array, normal: Array, touching: Array) -> Array:
        """Normal force (N, >= 0) on each node: a damped spring on its depth where touching."""
        k, c = self._k_contact, self._c_contact
        return np.where(touching, np.maximum(k * depth - c * (rel_v @ normal), 0.0), 0.0)

    def _friction_step(self, v: Array, surface_v: Array, normal: Array, impulse: Array) -> Array:
        """Coulomb friction as a velocity change: each touching node's sliding speed relative
        to the surface is cut by at most mu x its normal impulse (N s) / mass (to zero: it
        sticks)."""
        rel = v - surface_v
        tangential = rel - np.outer(rel @ normal, normal)
        speed = np.sqrt((tangential * tangential).sum(axis=1))
        cut = np.minimum(1.0, self._friction * impulse / (self._mass * speed + 1e-30))
        return v - cut[:, None] * tangential

    def _substep(self, tcp: Array) -> Array:
        """One physics step: jaw servos, then contact and elastic forces at the current
        positions, then velocities (with friction) and positions (semi-implicit Euler).
        Returns the normal force of the object on each pad (N)."""
        scene = self._require_loaded()
        grip, dt = scene.robot.gripper, self._dt
        pads_now = self._pads_at(tcp, self._q)
        force = self._mass[:, None] * self._gravity + self._elastic_forces()
        # Pads: boxes in their frames (+z towards the object); a point fixed to the pad moved
        # from old to new pose in this substep gives the pad's velocity at each node.
        pad_fn, pad_v, normals = [], [], []
        for side, pad in enumerate(self._pads):
            old, new = self._pad_poses[side], pads_now[side]
            local = (self._x - new[:3, 3]) @ new[:3, :3]
            (w, length), (cx, cy), top = pad.size_m, pad.centre_m, pad.surface_z_m
            inside = (np.abs(local[:, 0] - cx) <= w / 2) & (np.abs(local[:, 1] - cy) <= length / 2)
            touching = inside & (local[:, 2] < top) & (local[:, 2] > top - self.pad_depth_m)
            was = (local @ old[:3, :3].T) + old[:3, 3]
            velocity = (self._x - was) / dt
            normal = new[:3, 2]
            fn = self._penalty(top - local[:, 2], self._v - velocity, normal, touching)
            force += fn[:, None] * normal
            pad_fn.append(fn)
            pad_v.append(velocity)
            normals.append(normal)
        self._pad_poses = pads_now
        v = self._damp_deformation(self._v + dt * force / self._mass[:, None])
        for fn, velocity, normal in zip(pad_fn, pad_v, normals, strict=True):
            v = self._friction_step(v, velocity, normal, fn * dt)
        x = self._x + dt * v
        # The floor z = 0: a node below it is put back on it and loses its downward speed (a
        # perfectly inelastic contact, so a dropped object does not bounce off stiff springs);
        # that change of speed, an impulse, bounds its friction.
        low = x[:, 2] < 0.0
        stop = np.where(low, np.maximum(-v[:, 2], 0.0), 0.0)
        v[:, 2] += stop
        x[:, 2] = np.maximum(x[:, 2], 0.0)
        v = self._friction_step(v, np.zeros(3), np.array([0.0, 0.0, 1.0]), stop * self._mass)
        self._v, self._x = v, x
        pad_forces = np.array([fn.sum() for fn in pad_fn])
        self._jaw_step(pad_forces, grip.force_limit_n, grip.max_finger_travel_m)
        self._tcp = tcp
        return pad_forces

    def _jaw_step(self, pad_forces: Array, limit_n: float, travel_m: float) -> None:
        """Each jaw: a set-point integrates the commanded speed (leading the jaw by at most the
        wind-up), a PD drive clamped at the force limit pushes the jaw's mass against the
        object's force on its pad."""
        dt = self._dt
        target = self._target + self._speed * dt
        lo = np.maximum(self._q - self._lead_m, 0.0)
        hi = np.minimum(self._q + self._lead_m, travel_m)
        clipped = np.clip(target, lo, hi)
        v_ref = np.where(clipped == target, self._speed, 0.0)  # a held set-point asks no speed
        self._target = clipped
        drive = self._kp * (clipped - self._q) + self._kd * (v_ref - self._qd)
        drive = np.clip(drive, -limit_n, limit_n)
        self._qd = self._qd + dt * (drive - pad_forces) / self.jaw_mass_kg
        q = self._q + dt * self._qd
        stopped = (q < 0.0) | (q > travel_m)  # the end stops of the stroke
        self._q = np.clip(q, 0.0, travel_m)
        self._qd = np.where(stopped, 0.0, self._qd)


def _cross(a: Array, b: Array) -> Array:
    """Row-wise cross product of two (N, 3) arrays (np.cross costs more at this size)."""
    return np.stack(
        [
            a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
            a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
        ],
        axis=1,
    )

"""Build the MuJoCo model of a scene: floor, robot from its URDF, object as a flex.

The robot is read by MuJoCo's own URDF compiler with static-body fusing off, so every URDF link
stays a body of its own name (the pads stay separate from the fingers) and its body frame is
the link frame. Gravity is compensated on every robot body (a gravity-compensated arm, a
carried floating gripper, as on the other engines). Every drive is a MuJoCo ``general``
actuator of the form ``kp * (ctrl - q) - kv * qdot``; the backend feeds the velocity target
forward through ``ctrl`` (``ctrl = q_target + kv / kp * v_target``), so the drive is a PD on
position and velocity error whose total force the actuator's force range clamps.

The object is the core's tetrahedral mesh as a ``flexcomp type="direct"``: flex vertex i is
node i of :class:`tactile_core.meshing.TetMesh`, each a point mass of an equal share of the
object's mass, with MuJoCo's 3D elasticity (:data:`ELASTICITY_MODELS`) from the material's
Young's modulus (times the calibration factor), Poisson ratio and damping. Its contacts carry
``priority`` over the robot's and the floor's, so that the object's friction and contact
softness are those used for every contact it makes (with MuJoCo's default mixing the pads
sank ~2 mm into the object and carried it even at zero friction).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

from tactile_core.meshing import TetMesh
from tactile_core.scene.catalogue import resolve_robot_file
from tactile_core.specs import SceneSpec

# Collision bits. A pair collides when (contype_a & conaffinity_b) or (contype_b &
# conaffinity_a). Robot geoms do not collide with each other (the jaws may meet when closed on
# nothing); an arm's root link stands on the floor and touches only the object.
OBJECT_BIT, ROBOT_BIT, GROUND_BIT, ROOT_BIT = 1, 2, 4, 8
ROBOT_PREFIX = "robot/"
"""Prefix of the robot's element names in the model (URDF names follow it)."""
OBJECT_NAME = "object"

BASE_JOINTS: tuple[tuple[str, int, tuple[float, float, float]], ...] = (
    ("base_x", mujoco.mjtJoint.mjJNT_SLIDE, (1.0, 0.0, 0.0)),
    ("base_y", mujoco.mjtJoint.mjJNT_SLIDE, (0.0, 1.0, 0.0)),
    ("base_z", mujoco.mjtJoint.mjJNT_SLIDE, (0.0, 0.0, 1.0)),
    ("base_yaw", mujoco.mjtJoint.mjJNT_HINGE, (0.0, 0.0, 1.0)),
    ("base_pitch", mujoco.mjtJoint.mjJNT_HINGE, (0.0, 1.0, 0.0)),
    ("base_roll", mujoco.mjtJoint.mjJNT_HINGE, (1.0, 0.0, 0.0)),
)
"""Virtual joints of the floating base, all on the root link: MuJoCo applies a body's joints
in order, so the palm pose is T(x, y, z) Rz(yaw) Ry(pitch) Rx(roll) (extrinsic roll-pitch-yaw,
as on SAPIEN)."""


@dataclass(frozen=True)
class DriveGains:
    """PD gains of the drives (SI units; the same targets as SAPIEN's drives)."""

    base_kp: float = 2.0e5
    """Floating-base translation (N/m): ~0.1 mm sag under a 2 kg object."""
    base_kv: float = 4.0e3
    base_rot_kp: float = 2.0e3
    """Floating-base rotation (N m/rad)."""
    base_rot_kv: float = 40.0
    base_force_limit: float = 1.0e4
    finger_kp: float = 1.5e4
    """Jaw servo (N/m): a held jaw gives way 0.7 mm per 10 N. Stiffer servos (SAPIEN's 1e5)
    chatter here: once the drive force hits its clamp MuJoCo integrates it explicitly, and a
    60 g jaw on a 1e5 N/m spring is unstable at a 2 ms step (kp dt^2 / m ~ 6)."""
    finger_kv: float = 60.0
    """Jaw servo damping (N s/m): about critical for a 60 g jaw."""
    arm_kp: float = 2.0e4
    """Arm joints (N m/rad)."""
    arm_kv: float = 400.0
    arm_armature_kgm2: float = 0.1
    """Rotor inertia added to every arm joint (kg m^2 or kg), as MuJoCo's own arm models
    give their geared joints. Without it the wrist (~1e-3 kg m^2) on a 2e4 N m/rad drive
    chatters whenever the drive hits its effort clamp, where MuJoCo integrates it explicitly
    (kp dt^2 / I ~ 80 at a 2 ms step): an arm6_2f85 lift then shook the object loose."""
    arm_default_effort: float = 100.0
    """Force limit of an arm joint whose URDF gives no effort (N m or N)."""


@dataclass(frozen=True)
class ContactParams:
    """The object's contact model (chosen by ``benchmarks/bench_physics_mujoco.py``)."""

    solref: tuple[float, float] = (0.004, 1.0)
    """Contact time constant (s) and damping ratio: twice the default 2 ms physics step, the
    shortest that MuJoCo's soft contacts resolve stably."""
    solimp: tuple[float, float, float] = (0.95, 0.99, 0.001)
    """Impedance from 0.95 to 0.99 over 1 mm of penetration: stiffer than MuJoCo's default
    (0.9, 0.95), so that the pads sink well under 0.5 mm into the object."""
    impratio: float = 10.0
    """MuJoCo's ratio of frictional to normal constraint impedance (global option): higher
    makes friction stiffer, less creep under a held load."""
    radius_m: float = 0.0005
    """Collision radius of the flex's surface (m): the object rests this far above the floor."""


@dataclass(frozen=True)
class BuiltModel:
    """A compiled model and the indices the backend reads."""

    model: mujoco.MjModel
    robot_bodies: tuple[int, ...]
    """Body ids of the robot's URDF links, in :attr:`link_names` order."""
    link_names: tuple[str, ...]
    tcp_body: int
    pad_bodies: tuple[int, int]
    jaw_geoms: tuple[frozenset[int], frozenset[int]]
    """Geoms of each jaw (pad and finger links) whose object contacts make its pad force."""
    finger_qpos: tuple[int, int]
    finger_dof: tuple[int, int]
    finger_actuators: tuple[int, int]
    base_qpos: tuple[int, ...]
    """qpos addresses of the floating base's virtual joints (empty for an arm)."""
    base_actuators: tuple[int, ...]
    arm_qpos: tuple[int, ...]
    arm_dof: tuple[int, ...]
    arm_actuators: tuple[int, ...]
    arm_range: NDArray[np.float64]
    """(J, 2) joint limits of the arm joints."""
    flex_id: int
    vertex_bodies: NDArray[np.int64]
    vertex_masses: NDArray[np.float64]


def _general(
    spec: mujoco.MjSpec, joint: str, kp: float, kv: float, force_limit: float
) -> mujoco.MjsActuator:
    """A PD actuator ``kp * (ctrl - q) - kv * qdot`` on ``joint``, force clamped."""
    act = spec.add_actuator()
    act.name = f"act_{joint}"
    act.target = joint
    act.trntype = mujoco.mjtTrn.mjTRN_JOINT
    act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
    act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
    act.gainprm[0] = kp
    act.biasprm[:3] = [0.0, -kp, -kv]
    act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.forcerange = [-force_limit, force_limit]
    act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    return act


def _object_xml(
    mesh: TetMesh,
    pose: NDArray[np.float64],
    scene: SceneSpec,
    modulus_factor: float,
    dt_s: float,
    contact: ContactParams,
) -> str:
    obj = scene.object
    mat = obj.material
    points = mesh.vertices @ pose[:3, :3].T + pose[:3, 3]
    point_text = " ".join(repr(float(x)) for x in points.ravel())
    element_text = " ".join(str(int(i)) for i in mesh.tets.ravel())
    solref = " ".join(repr(float(x)) for x in contact.solref)
    solimp = " ".join(repr(float(x)) for x in contact.solimp)
    g = scene.simulation.gravity_mps2
    return f"""
<mujoco model="tactile_grasp">
  <option timestep="{dt_s!r}" integrator="discrete" gravity="0 0 {-g!r}" cone="elliptic"
          impratio="{contact.impratio!r}"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1" contype="{GROUND_BIT}"
          conaffinity="{OBJECT_BIT | ROBOT_BIT}" friction="1 0.005 0.0001"/>
    <flexcomp name="{OBJECT_NAME}" type="direct" dim="3" mass="{float(obj.mass_kg)!r}"
              radius="{contact.radius_m!r}" point="{point_text}" element="{element_text}">
      <contact condim="3" friction="{float(mat.friction)!r} 0.005 0.0001" priority="1"
               solref="{solref}" solimp="{solimp}" selfcollide="none"
               contype="{OBJECT_BIT}" conaffinity="{ROBOT_BIT | GROUND_BIT | ROOT_BIT}"/>
      <elasticity young="{float(mat.youngs_modulus_pa * modulus_factor)!r}"
                  poisson="{float(mat.poisson_ratio)!r}" damping="{float(mat.damping)!r}"/>
      <edge equality="false"/>
    </flexcomp>
  </worldbody>
</mujoco>"""


def robot_file(scene: SceneSpec) -> Path:
    """The URDF the robot is built from: the arm's file, or the floating gripper's."""
    robot = scene.robot
    field = "robot.gripper.urdf" if robot.arm is None else "robot.arm.urdf"
    urdf = resolve_robot_file(robot.gripper.urdf if robot.arm is None else robot.arm.urdf)
    if not urdf.is_file():
        raise ValueError(f"{field} {str(urdf)!r} does not exist")
    return urdf


ELASTICITY_MODELS: dict[str, int] = {"stvk": 0, "neo_hookean": 1}
"""MuJoCo's 3D flex materials (``mjsFlex.elastic3d``, set through MjSpec only): St.
Venant-Kirchhoff, and the simplified Stable Neo-Hookean. StVK softens under compression: on
the catalogue cylinder its compression over the FEM reference's grows 1.38x from 1 N to the
5 % strain force at any modulus factor, Neo-Hookean 1.25x (and StVK leaves a reflected
tetrahedron without strain energy, inverted for good)."""


def build_model(
    scene: SceneSpec,
    mesh: TetMesh,
    object_pose: NDArray[np.float64],
    modulus_factor: float,
    dt_s: float,
    gains: DriveGains,
    contact: ContactParams,
    elasticity: str = "stvk",
) -> BuiltModel:
    """Compile the scene's model (robot at the origin of its joints; the backend poses it);
    ``elasticity`` is a key of :data:`ELASTICITY_MODELS`."""
    if elasticity not in ELASTICITY_MODELS:
        raise ValueError(
            f"elasticity must be one of {', '.join(ELASTICITY_MODELS)}, got {elasticity!r}"
        )
    robot = scene.robot
    grip = robot.gripper
    urdf = robot_file(scene)
    world = mujoco.MjSpec.from_string(
        _object_xml(mesh, object_pose, scene, modulus_factor, dt_s, contact)
    )
    for flex in world.flexes:
        flex.elastic3d = ELASTICITY_MODELS[elasticity]
    try:
        rspec = mujoco.MjSpec.from_file(str(urdf))
    except ValueError as err:
        raise ValueError(f"MuJoCo could not read robot file {str(urdf)!r}: {err}") from err
    rspec.compiler.fusestatic = False  # keep the pad links as bodies of their own
    root = rspec.worldbody.first_body()
    names = [b.name for b in rspec.bodies if b.name != "world"]
    for field_name, wanted in (
        ("gripper.pad_links", grip.pad_links),
        ("gripper.base_link" if robot.arm is None else "arm.ee_link", (tcp_link_name(scene),)),
    ):
        missing = [n for n in wanted if n not in names]
        if missing:
            raise ValueError(f"{field_name} {missing} not found in {urdf}; links: {names}")
    for body in rspec.bodies:
        if body.name != "world":
            body.gravcomp = 1.0
    for geom in rspec.geoms:
        is_root = robot.arm is not None and geom.parent.name == root.name
        geom.contype = ROOT_BIT if is_root else ROBOT_BIT
        geom.conaffinity = OBJECT_BIT if is_root else OBJECT_BIT | GROUND_BIT
        geom.condim = 3
    if robot.arm is None:
        for jname, jtype, axis in BASE_JOINTS:
            root.add_joint(name=jname, type=jtype, axis=list(axis))
    frame = world.worldbody.add_frame()
    if robot.arm is not None:
        frame.pos = list(robot.arm.base_position_m)
    world.attach(rspec, prefix=ROBOT_PREFIX, frame=frame)

    p = ROBOT_PREFIX
    if robot.arm is None:
        for jname, jtype, _ in BASE_JOINTS:
            slide = jtype == mujoco.mjtJoint.mjJNT_SLIDE
            _general(
                world,
                p + jname,
                gains.base_kp if slide else gains.base_rot_kp,
                gains.base_kv if slide else gains.base_rot_kv,
                gains.base_force_limit,
            )
    for jname in grip.finger_joints:
        _general(world, p + jname, gains.finger_kp, gains.finger_kv, grip.force_limit_n)
    arm_joints = () if robot.arm is None else robot.arm.joints
    for jname in arm_joints:
        try:
            joint = world.joint(p + jname)
        except KeyError:
            joint = None
        if joint is None:
            raise ValueError(f"arm.joints: {jname!r} not found in {urdf}")
        # The URDF's effort limit, which MuJoCo's compiler stores as the joint's force range.
        joint.armature = gains.arm_armature_kgm2
        effort = float(joint.actfrcrange[1])
        _general(world, p + jname, gains.arm_kp, gains.arm_kv, effort or gains.arm_default_effort)
    try:
        with warnings.catch_warnings():
            # MuJoCo's compiler says a flex with zero damping "has no passive forces"; its
            # elasticity still acts (an undamped cylinder keeps its height under gravity).
            warnings.filterwarnings(
                "ignore", message=".*not rigid and has no equality constraints or passive"
            )
            model = world.compile()
    except ValueError as err:
        raise ValueError(f"MuJoCo could not build the scene of {urdf.name!r}: {err}") from err

    def jid(name: str, field_name: str) -> int:
        return _require(model, mujoco.mjtObj.mjOBJ_JOINT, p + name, field_name, urdf)

    def bid(name: str) -> int:
        return int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, p + name))

    def aid(name: str) -> int:
        return int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"act_{p}{name}"))

    fingers = [jid(n, "gripper.finger_joints") for n in grip.finger_joints]
    for j in fingers:
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_SLIDE:
            raise ValueError(f"gripper.finger_joints: {model.joint(j).name} is not prismatic")
    robot_bodies = tuple(
        i for i in range(model.nbody) if model.body(i).name.startswith(ROBOT_PREFIX)
    )
    pads = (bid(grip.pad_links[0]), bid(grip.pad_links[1]))
    jaw_geoms = []
    for side in (0, 1):
        bodies = {pads[side], int(model.jnt_bodyid[fingers[side]])}
        jaw_geoms.append(
            frozenset(int(g) for g in range(model.ngeom) if model.geom_bodyid[g] in bodies)
        )
    arm = [jid(n, "arm.joints") for n in arm_joints]
    flex_id = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_FLEX, OBJECT_NAME))
    start, count = int(model.flex_vertadr[flex_id]), int(model.flex_vertnum[flex_id])
    vertex_bodies = np.asarray(model.flex_vertbodyid[start : start + count], dtype=np.int64)
    return BuiltModel(
        model=model,
        robot_bodies=robot_bodies,
        link_names=tuple(model.body(i).name[len(p) :] for i in robot_bodies),
        tcp_body=bid(tcp_link_name(scene)),
        pad_bodies=pads,
        jaw_geoms=(jaw_geoms[0], jaw_geoms[1]),
        finger_qpos=(int(model.jnt_qposadr[fingers[0]]), int(model.jnt_qposadr[fingers[1]])),
        finger_dof=(int(model.jnt_dofadr[fingers[0]]), int(model.jnt_dofadr[fingers[1]])),
        finger_actuators=(aid(grip.finger_joints[0]), aid(grip.finger_joints[1])),
        base_qpos=tuple(int(model.jnt_qposadr[jid(n, "base joint")]) for n, _, _ in BASE_JOINTS)
        if robot.arm is None
        else (),
        base_actuators=tuple(aid(n) for n, _, _ in BASE_JOINTS) if robot.arm is None else (),
        arm_qpos=tuple(int(model.jnt_qposadr[j]) for j in arm),
        arm_dof=tuple(int(model.jnt_dofadr[j]) for j in arm),
        arm_actuators=tuple(aid(n) for n in arm_joints),
        arm_range=np.array([model.jnt_range[j] for j in arm], dtype=np.float64).reshape(-1, 2),
        flex_id=flex_id,
        vertex_bodies=vertex_bodies,
        vertex_masses=np.asarray(model.body_mass[vertex_bodies], dtype=np.float64),
    )


def tcp_link_name(scene: SceneSpec) -> str:
    """The URDF link whose frame is the TCP: the gripper's base link, or the arm's ee link."""
    robot = scene.robot
    return robot.gripper.base_link if robot.arm is None else robot.arm.ee_link


def _require(model: mujoco.MjModel, kind: int, name: str, field_name: str, urdf: Path) -> int:
    index = int(mujoco.mj_name2id(model, kind, name))
    if index < 0:
        raise ValueError(f"{field_name}: {name[len(ROBOT_PREFIX) :]!r} not found in {urdf}")
    return index

"""The physics-backend Protocol: the only thing an engine has to implement.

A backend does physics and nothing else. It loads the scene from specs, advances time, and reports
what the core needs to render observations and judge the task: poses, the deformed surface of the
object, finger joint state and per-pad normal force. It never renders observations and never
decides success: that is the core's job, done by the same code for every engine.

Frames and conventions (shared by every backend):
- world: z up, floor at z = 0; 4x4 homogeneous matrices for poses; metres, newtons, seconds.
- the TCP frame of the gripper lies midway between the two pad surfaces, fingers along -z,
  closing along x; the left finger is on -x.
- the pad frames are those of :class:`tactile_core.specs.TactileSensorSpec`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import ClassVar, Protocol, runtime_checkable

import numpy as np
import trimesh
from numpy.typing import NDArray

from tactile_core.base.registry import ENTRY_POINT_PREFIX, Registry
from tactile_core.base.validation import require_finite
from tactile_core.specs import ObjectSpec, RobotSpec, SceneSpec


class SimulationError(RuntimeError):
    """The engine failed to advance (a solver or engine error).

    The divergence contract: a backend never raises for a numerical blow-up. It either reports
    it through the state (non-finite or far-flung values, which the core detects) or, when the
    engine itself fails, raises this error from :meth:`PhysicsBackend.step`. The env catches it
    and ends the episode with ``sim_error=True``; the next ``reset()`` reloads the world.
    """


@dataclass(frozen=True)
class GripperCommand:
    """What the task asks of the robot for one control period."""

    tcp_target: NDArray[np.float64]
    """Desired TCP pose (4x4, world) at the end of the period; the backend tracks it (a
    floating base is driven there, an arm follows it by inverse kinematics)."""
    finger_speed_mps: float
    """Signed jaw speed (m/s): > 0 closes, < 0 opens, 0 holds the current opening. Each jaw's
    drive force is clamped to the gripper's force limit."""

    def __post_init__(self) -> None:
        try:
            target = np.asarray(self.tcp_target, dtype=np.float64)
        except (TypeError, ValueError):
            target = None
        if target is None:
            problem = f"a {type(self.tcp_target).__name__}"
        elif target.shape != (4, 4):
            problem = f"shape {target.shape}"
        elif not np.isfinite(target).all():
            problem = "non-finite entries"
        else:
            problem = ""
        if problem:
            raise ValueError(f"tcp_target must be a finite 4x4 pose matrix, got {problem}")
        object.__setattr__(self, "tcp_target", target)
        object.__setattr__(
            self, "finger_speed_mps", require_finite("finger_speed_mps", self.finger_speed_mps)
        )


def require_command(command: object) -> GripperCommand:
    """``command`` if it is a :class:`GripperCommand` (which validated itself when it was
    made), else ``ValueError``: the one check of every backend's :meth:`PhysicsBackend.step`,
    so every engine refuses a bad command with the same message."""
    if not isinstance(command, GripperCommand):
        raise ValueError(
            f"step() needs a GripperCommand(tcp_target, finger_speed_mps), got "
            f"{type(command).__name__} {command!r}"
        )
    return command


@dataclass(frozen=True)
class VisualMesh:
    """A piece of robot geometry for rendering: a mesh fixed in one link's frame.

    The core reads these from the robot's URDF (:func:`tactile_core.scene.urdf.robot_visuals`), the
    same for every engine; a backend only reports where each link is
    (:attr:`BackendState.link_poses`, rows named by :meth:`PhysicsBackend.link_names`)."""

    link: str
    """URDF name of the link whose frame the mesh is fixed in."""
    mesh: trimesh.Trimesh
    """Geometry in the link frame (m); shared and read-only (copy it to change it)."""


def pad_gap(pad_poses: NDArray[np.float64], tcp_pose: NDArray[np.float64]) -> float:
    """Distance (m) between the left and right pad surfaces (the pad frame origins, see
    :class:`tactile_core.specs.TactileSensorSpec`) along the TCP closing (x) axis: what every
    backend reports as :attr:`BackendState.pad_gap_m`."""
    return float((pad_poses[1, :3, 3] - pad_poses[0, :3, 3]) @ tcp_pose[:3, 0])


@dataclass(frozen=True)
class BackendState:
    """A snapshot after a step; arrays are copies owned by the caller."""

    time_s: float
    tcp_pose: NDArray[np.float64]
    """Measured TCP pose (4x4, world)."""
    finger_positions_m: NDArray[np.float64]
    """(2,) jaw travel from fully open, left and right (m)."""
    finger_velocities_mps: NDArray[np.float64]
    """(2,) jaw closing speed, left and right (m/s)."""
    pad_gap_m: float
    """Distance between the two pad surfaces along the closing axis (m): :func:`pad_gap` of
    ``pad_poses`` and ``tcp_pose``."""
    pad_forces_n: NDArray[np.float64]
    """(2,) normal force that the object exerts on each pad (N), >= 0."""
    pad_poses: NDArray[np.float64]
    """(2, 4, 4) world poses of the left and right pad frames."""
    link_poses: NDArray[np.float64]
    """(L, 4, 4) world poses of the robot's URDF link frames, one row per name of
    :meth:`PhysicsBackend.link_names`; the core poses the URDF's visuals with them."""
    object_vertices: NDArray[np.float64]
    """(N, 3) deformed positions (world) of the nodes of the object's shared mesh
    (:func:`tactile_core.meshing.object_mesh`), row i being node i of ``TetMesh.vertices``:
    the node order is the core's, and ``TetMesh.surface_faces`` index these rows."""
    object_com: NDArray[np.float64]
    """(3,) object centre of mass (world)."""

    def blown_up(self) -> BackendState:
        """The same snapshot with every physical quantity NaN (time kept): what a backend
        reports after a numerical blow-up it detected itself, so that the core's state check
        ends the episode under the fault contract (``sim_error``) rather than the engine
        raising."""

        def nan(a: NDArray[np.float64]) -> NDArray[np.float64]:
            return np.full_like(np.asarray(a, dtype=np.float64), np.nan)

        return BackendState(
            time_s=self.time_s,
            tcp_pose=nan(self.tcp_pose),
            finger_positions_m=nan(self.finger_positions_m),
            finger_velocities_mps=nan(self.finger_velocities_mps),
            pad_gap_m=float("nan"),
            pad_forces_n=nan(self.pad_forces_n),
            pad_poses=nan(self.pad_poses),
            link_poses=nan(self.link_poses),
            object_vertices=nan(self.object_vertices),
            object_com=nan(self.object_com),
        )


@runtime_checkable
class PhysicsBackend(Protocol):
    """One engine. Construct with no arguments; :meth:`load` builds (and rebuilds) the world.

    A backend class declares what it can run in a class attribute
    ``capabilities: ClassVar[frozenset[str]]``, names from :data:`CAPABILITIES` (e.g.
    ``frozenset({"floating_base", "mesh_objects"})``). The env checks the robot and every
    object it may load against it at construction (:func:`check_capabilities`), so a model
    the engine cannot run is refused with the reason before any world is built. A class
    without the attribute declares nothing and is not checked (its :meth:`load` must refuse
    what it cannot run). It is not a Protocol member, so undeclared classes still conform.
    """

    name: ClassVar[str]

    def load(self, scene: SceneSpec) -> None:
        """(Re)build the world from scratch: floor, robot at its start pose (fingers open),
        object resting at its pose. Calling it again resets; no state survives.

        The object is built from the core's shared mesh of ``scene.object``
        (:func:`tactile_core.meshing.object_mesh`), whose node order
        :attr:`BackendState.object_vertices` keeps; an engine that renumbers nodes maps them
        back, checked once here. The physics step is
        ``scene.simulation.physics_dt_for(name)``."""
        ...

    def step(self, command: GripperCommand) -> None:
        """Advance one control period (``scene.simulation.control_dt_s``).

        ``command`` validated itself; anything else is refused by :func:`require_command`.
        Never raises for a numerical blow-up: a diverged simulation shows in :meth:`state`
        (NaN, inf or far-flung values); an engine failure raises :class:`SimulationError`."""
        ...

    def state(self) -> BackendState:
        """The current snapshot."""
        ...

    def link_names(self) -> list[str]:
        """URDF name of every row of :attr:`BackendState.link_poses` (constant after
        :meth:`load`): the core matches the URDF's visuals and link-mounted sensors to the
        rows by it, so every link with a ``<visual>`` must be listed."""
        ...

    def close(self) -> None:
        """Release the engine; the backend may be loaded again afterwards."""
        ...


def _backend_class_check(name: str, cls: object) -> None:
    """Entries of :data:`BACKENDS`: classes that define every :class:`PhysicsBackend` method."""
    if not isinstance(cls, type):
        raise ValueError(
            f"backend {name!r} must be a class implementing PhysicsBackend, "
            f"got {type(cls).__name__} {cls!r}"
        )
    missing = [m for m in PROTOCOL_METHODS if not callable(getattr(cls, m, None))]
    if missing:
        raise ValueError(f"backend {name!r}: {cls.__name__} lacks PhysicsBackend methods {missing}")


BACKENDS: Registry[type[PhysicsBackend]] = Registry(
    "backend",
    # The shipped engines are imported on first lookup, so `import tactile_core` imports none.
    builtins={
        "pybullet": "backends.pybullet",
        "sapien": "backends.sapien",
        "mujoco": "backends.mujoco",
    },
    group=ENTRY_POINT_PREFIX + "backends",
    check=_backend_class_check,
    install_hint="install the '{name}' extra: pip install 'tactile-grasp[{name}]'",
)
"""Registered backends by name: the shipped engines (lazy), ``@register_backend`` classes and
the ``tactile_grasp.backends`` entry points of installed distributions (see
:mod:`tactile_core.base.registry`)."""


CAPABILITIES: dict[str, str] = {
    "floating_base": "drives a gripper with no arm (RobotSpec.arm is None)",
    "arm": "drives a gripper on a serial arm (RobotSpec.arm set) by inverse kinematics",
    "mesh_objects": 'loads objects of shape "mesh" (a triangle-mesh file)',
}
"""Capability names a backend class may declare in ``capabilities``, and what each means."""


PROTOCOL_METHODS: tuple[str, ...] = (
    "load",
    "step",
    "state",
    "link_names",
    "close",
)


def register_backend(
    name: str, *, overwrite: bool = False
) -> Callable[[type[PhysicsBackend]], type[PhysicsBackend]]:
    """Class decorator: ``@register_backend("myengine")`` makes ``backend="myengine"`` work.

    The class must define every method of :class:`PhysicsBackend`; anything else is refused.
    """

    def decorator(cls: type[PhysicsBackend]) -> type[PhysicsBackend]:
        if not isinstance(cls, type):
            raise ValueError(
                f"register_backend({name!r}) decorates a class implementing PhysicsBackend, "
                f"got {type(cls).__name__} {cls!r}"
            )
        BACKENDS.add(name, cls, overwrite=overwrite)
        return cls

    return decorator


def backend_names() -> list[str]:
    """Every backend name, imported or not (imports nothing)."""
    return BACKENDS.names()


def backend_class(name: str) -> type[PhysicsBackend]:
    """The backend class registered as ``name``, importing its engine package only now."""
    return BACKENDS.get(name)


def make_backend(name: str) -> PhysicsBackend:
    """Instantiate a backend by name, importing its engine package only now.

    The built-in engines are imported on first use so that ``import tactile_core`` never
    imports pybullet or sapien.
    """
    return backend_class(name)()


def declared_capabilities(name: str) -> frozenset[str] | None:
    """What backend ``name`` declares it can run, or None if its class declares nothing."""
    cls = backend_class(name)
    declared = getattr(cls, "capabilities", None)
    if declared is None:
        return None
    if isinstance(declared, str) or not all(isinstance(c, str) for c in declared):
        raise ValueError(
            f"backend {name!r}: {cls.__name__}.capabilities must be a frozenset of names "
            f"({', '.join(CAPABILITIES)}), got {declared!r}"
        )
    return frozenset(declared)


def check_capabilities(name: str, robot: RobotSpec, objects: Iterable[ObjectSpec]) -> None:
    """Refuse (ValueError naming the backend, the model and the missing capability) a robot
    or object that backend ``name`` does not declare it can run; nothing is checked for a
    backend that declares no ``capabilities``."""
    declared = declared_capabilities(name)
    if declared is None:
        return
    needs = [("floating_base" if robot.floating else "arm", f"robot {robot.name!r}")]
    needs += [("mesh_objects", f"object {o.name!r}") for o in objects if o.shape == "mesh"]
    for capability, model in needs:
        if capability not in declared:
            cls = backend_class(name)
            have = ", ".join(sorted(declared)) or "nothing"
            raise ValueError(
                f"backend {name!r} cannot run {model}: it needs capability {capability!r} "
                f"({CAPABILITIES[capability]}), and {cls.__name__}.capabilities declares "
                f"only {have}"
            )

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

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, Protocol, runtime_checkable

import numpy as np
import trimesh
from numpy.typing import NDArray

from .registry import Registry
from .specs import SceneSpec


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


@dataclass(frozen=True)
class VisualMesh:
    """A piece of robot geometry for rendering: a mesh fixed in one link's frame."""

    link_index: int
    """Index into :attr:`BackendState.link_poses`."""
    mesh: trimesh.Trimesh
    """Geometry in the link frame (m)."""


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
    """Distance between the two pad surfaces along the closing axis (m)."""
    pad_forces_n: NDArray[np.float64]
    """(2,) normal force that the object exerts on each pad (N), >= 0."""
    pad_poses: NDArray[np.float64]
    """(2, 4, 4) world poses of the left and right pad frames."""
    link_poses: NDArray[np.float64]
    """(L, 4, 4) world poses of the robot links that :meth:`PhysicsBackend.robot_visuals` uses."""
    object_vertices: NDArray[np.float64]
    """(N, 3) deformed positions (world) of all the nodes of the object's
    :class:`tactile_core.meshing.TetMesh`, in its node order; ``TetMesh.surface_faces`` index
    them."""
    object_com: NDArray[np.float64]
    """(3,) object centre of mass (world)."""


@runtime_checkable
class PhysicsBackend(Protocol):
    """One engine. Construct with no arguments; :meth:`load` builds (and rebuilds) the world."""

    name: ClassVar[str]

    def load(self, scene: SceneSpec) -> None:
        """(Re)build the world from scratch: floor, robot at its start pose (fingers open),
        object resting at its pose. Calling it again resets; no state survives."""
        ...

    def step(self, command: GripperCommand) -> None:
        """Advance one control period (``scene.simulation.control_dt_s``).

        Never raises for a numerical blow-up: a diverged simulation shows in :meth:`state`
        (NaN, inf or far-flung values); an engine failure raises :class:`SimulationError`."""
        ...

    def state(self) -> BackendState:
        """The current snapshot."""
        ...

    def robot_visuals(self) -> list[VisualMesh]:
        """Robot geometry for rendering (constant after :meth:`load`)."""
        ...

    def link_names(self) -> list[str]:
        """URDF name of every row of :attr:`BackendState.link_poses` (constant after
        :meth:`load`); link-mounted sensors find their link by it."""
        ...

    def close(self) -> None:
        """Release the engine; the backend may be loaded again afterwards."""
        ...


BACKENDS: Registry[type[PhysicsBackend]] = Registry("backend")
"""Registered backends by name. Engine packages register lazily (see ``register_backend``)."""

_LAZY_BACKENDS: dict[str, str] = {
    "pybullet": "backends.pybullet",
    "sapien": "backends.sapien",
}


PROTOCOL_METHODS: tuple[str, ...] = (
    "load",
    "step",
    "state",
    "robot_visuals",
    "link_names",
    "close",
)


def register_backend(name: str) -> Callable[[type[PhysicsBackend]], type[PhysicsBackend]]:
    """Class decorator: ``@register_backend("myengine")`` makes ``backend="myengine"`` work.

    The class must define every method of :class:`PhysicsBackend`; anything else is refused.
    """

    def decorator(cls: type[PhysicsBackend]) -> type[PhysicsBackend]:
        if not isinstance(cls, type):
            raise ValueError(
                f"register_backend({name!r}) decorates a class implementing PhysicsBackend, "
                f"got {type(cls).__name__} {cls!r}"
            )
        missing = [m for m in PROTOCOL_METHODS if not callable(getattr(cls, m, None))]
        if missing:
            raise ValueError(
                f"backend {name!r}: {cls.__name__} lacks PhysicsBackend methods {missing}"
            )
        BACKENDS.add(name, cls)
        return cls

    return decorator


def backend_names() -> list[str]:
    """Every backend name, imported or not."""
    return sorted(set(BACKENDS.names()) | set(_LAZY_BACKENDS))


def make_backend(name: str) -> PhysicsBackend:
    """Instantiate a backend by name, importing its engine package only now.

    The built-in engines are imported on first use so that ``import tactile_core`` never
    imports pybullet or sapien.
    """
    if name not in BACKENDS and name in _LAZY_BACKENDS:
        import importlib

        try:
            importlib.import_module(_LAZY_BACKENDS[name])
        except ImportError as err:
            raise ValueError(
                f"backend {name!r} needs its engine installed ({err}); "
                f"install the '{name}' extra: pip install 'tactile-grasp[{name}]'"
            ) from err
    if name not in BACKENDS:
        raise ValueError(f"unknown backend {name!r}; valid names: {', '.join(backend_names())}")
    return BACKENDS.get(name)()

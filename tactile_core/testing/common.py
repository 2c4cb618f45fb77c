"""What every conformance check shares: the error, the setup and the scene builders.

Checks talk to a backend only through :class:`tactile_core.PhysicsBackend` and read only
:class:`tactile_core.BackendState`; nothing here imports an engine.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from tactile_core.base.geometry import pose_from_rpy
from tactile_core.physics.backend import BackendState, GripperCommand, PhysicsBackend
from tactile_core.scene.catalogue import get_object, get_robot
from tactile_core.specs import ObjectSpec, RobotSpec, SceneSpec, SimulationSpec


class ConformanceError(AssertionError):
    """A backend or sensor failed a conformance check.

    ``check`` names the failed check (None while a check is still raising it; the runner fills
    it in), ``detail`` says what was measured against what was expected.
    """

    def __init__(self, detail: str, check: str | None = None, subject: str = "") -> None:
        self.detail = detail
        self.check = check
        self.subject = subject
        where = f"{subject} failed conformance check {check!r}" if check else "conformance"
        super().__init__(f"{where}: {detail}")


def expect(ok: bool, what: str, measured: object, expected: object) -> None:
    """Raise :class:`ConformanceError` ``what: measured ..., expected ...`` unless ``ok``."""
    if not ok:
        raise ConformanceError(f"{what}: measured {_fmt(measured)}, expected {_fmt(expected)}")


def _fmt(value: object) -> str:
    if isinstance(value, float | np.floating):
        return f"{float(value):.6g}"
    if isinstance(value, np.ndarray):
        return np.array2string(value, precision=5, suppress_small=True)
    return str(value)


@dataclass(frozen=True)
class CheckSetup:
    """The models a backend is checked with: a robot and two coarse catalogue objects."""

    robot: RobotSpec
    squeeze_object: ObjectSpec
    """Squeezed, lifted and crushed (the catalogue's 60 mm cylinder by default)."""
    rest_object: ObjectSpec
    """Dropped, rested and run twice (the catalogue's 55 mm box by default)."""

    def __post_init__(self) -> None:
        for field, value, kind in (
            ("robot", self.robot, RobotSpec),
            ("squeeze_object", self.squeeze_object, ObjectSpec),
            ("rest_object", self.rest_object, ObjectSpec),
        ):
            if not isinstance(value, kind):
                raise ValueError(
                    f"{field} must be a {kind.__name__} or a registered name, "
                    f"got {type(value).__name__} {value!r}"
                )

    @classmethod
    def of(
        cls,
        robot: str | RobotSpec = "floating_2f85",
        squeeze_object: str | ObjectSpec = "cylinder",
        rest_object: str | ObjectSpec = "box",
    ) -> CheckSetup:
        """A setup from registered names or specs (unknown names list the valid ones)."""
        return cls(
            robot=get_robot(robot) if isinstance(robot, str) else robot,
            squeeze_object=(
                get_object(squeeze_object) if isinstance(squeeze_object, str) else squeeze_object
            ),
            rest_object=get_object(rest_object) if isinstance(rest_object, str) else rest_object,
        )

    @property
    def max_speed_mps(self) -> float:
        return self.robot.gripper.max_closing_speed_mps

    def clamped_robot(self, force_limit_n: float) -> RobotSpec:
        """The robot with its jaw force limit lowered to ``force_limit_n``."""
        gripper = replace(self.robot.gripper, force_limit_n=force_limit_n)
        return replace(self.robot, gripper=gripper)


def object_height_m(obj: ObjectSpec) -> float:
    """The object's bounding-box height (m)."""
    if obj.size_m is None:  # ObjectSpec fills it in at construction; this narrows the type
        raise ValueError(f"object {obj.name!r} has no size_m")
    return float(obj.size_m[2])


def grasp_scene(
    robot: RobotSpec,
    obj: ObjectSpec,
    tcp_height_m: float | None = None,
    simulation: SimulationSpec | None = None,
    lift_m: float = 0.0,
) -> SceneSpec:
    """The object on the floor (or ``lift_m`` above it) under the gripper, whose TCP
    is at the object's mid-height unless ``tcp_height_m`` is given."""
    z = object_height_m(obj) / 2 + lift_m if tcp_height_m is None else tcp_height_m
    return SceneSpec(
        robot=robot,
        object=obj,
        simulation=SimulationSpec() if simulation is None else simulation,
        object_position_m=(0.0, 0.0, lift_m),
        gripper_start_pose=(0.0, 0.0, z, 0.0, 0.0, 0.0),
    )


def tcp_of(scene: SceneSpec) -> tuple[float, float, float]:
    x, y, z = scene.gripper_start_pose[:3]
    return (x, y, z)


def drive(
    backend: PhysicsBackend, tcp_xyz: tuple[float, float, float], speed_mps: float, steps: int
) -> list[BackendState]:
    """Hold the TCP at ``tcp_xyz`` (fingers down) and command ``speed_mps`` for ``steps``
    control periods; the state after each."""
    target = pose_from_rpy(tcp_xyz, (0.0, 0.0, 0.0))
    states = []
    for _ in range(steps):
        backend.step(GripperCommand(target, speed_mps))
        states.append(backend.state())
    return states


def squeeze(
    backend: PhysicsBackend,
    tcp_xyz: tuple[float, float, float],
    speed_mps: float,
    force_n: float,
    max_steps: int = 60,
) -> BackendState:
    """Close at ``speed_mps`` until the mean pad force reaches ``force_n`` (or ``max_steps``)."""
    state = backend.state()
    for _ in range(max_steps):
        if float(np.mean(state.pad_forces_n)) >= force_n:
            break
        state = drive(backend, tcp_xyz, speed_mps, 1)[-1]
    return state


def states_equal(a: BackendState, b: BackendState) -> str | None:
    """The first field in which two states differ (bit for bit), or None."""
    for field in BackendState.__dataclass_fields__:
        x, y = np.asarray(getattr(a, field)), np.asarray(getattr(b, field))
        if x.shape != y.shape or not np.array_equal(x, y):
            return field
    return None


def rigid_residual_m(rest: NDArray[np.float64], moved: NDArray[np.float64]) -> float:
    """Largest node distance (m) between ``moved`` and the best rigid motion of ``rest``
    (Kabsch): 0 for a rigid body however it moved, the deformation otherwise."""
    a = rest - rest.mean(axis=0)
    b = moved - moved.mean(axis=0)
    u, _, vt = np.linalg.svd(a.T @ b)
    d = np.sign(np.linalg.det(u @ vt))
    rot = u @ np.diag([1.0, 1.0, d]) @ vt
    return float(np.linalg.norm(a @ rot - b, axis=1).max())

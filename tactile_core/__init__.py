"""tactile_core: engine-independent core of the visuo-tactile grasp library.

Importing it never imports a physics engine: backends load on first use by name.
"""

from tactile_core.base import (
    validation as validation,  # public: the require_* helpers that specs use
)
from tactile_core.base.registry import Registry
from tactile_core.meshing import TetMesh, object_mesh, tetrahedralize
from tactile_core.physics.backend import (
    BACKENDS,
    BackendState,
    GripperCommand,
    PhysicsBackend,
    SimulationError,
    VisualMesh,
    backend_names,
    make_backend,
    register_backend,
    require_command,
)
from tactile_core.scene import shapes as shapes  # registers the shipped everyday shapes in OBJECTS
from tactile_core.scene.catalogue import (
    OBJECTS,
    ROBOTS,
    TRAIN_OBJECTS,
    UNSEEN_OBJECTS,
    get_object,
    get_robot,
    register_object,
    register_robot,
)
from tactile_core.scene.resolve import resolve_object, resolve_robot
from tactile_core.scene.robot_checks import check_robot_files as _check_robot_files  # noqa: F401
from tactile_core.sensing.surface import SensingSurface, sensing_surface
from tactile_core.sensors.defaults import default_sensors
from tactile_core.specs import (
    ArmSpec,
    CameraSpec,
    GripperSpec,
    MaterialSpec,
    ObjectSpec,
    RobotSpec,
    SceneSpec,
    SimulationSpec,
    TactileSensorSpec,
)

__all__ = [
    "BACKENDS",
    "OBJECTS",
    "ROBOTS",
    "TRAIN_OBJECTS",
    "UNSEEN_OBJECTS",
    "ArmSpec",
    "BackendState",
    "CameraSpec",
    "GripperCommand",
    "GripperSpec",
    "MaterialSpec",
    "ObjectSpec",
    "PhysicsBackend",
    "Registry",
    "RobotSpec",
    "SceneSpec",
    "SensingSurface",
    "SimulationError",
    "SimulationSpec",
    "TactileSensorSpec",
    "TetMesh",
    "VisualMesh",
    "backend_names",
    "default_sensors",
    "get_object",
    "get_robot",
    "make_backend",
    "object_mesh",
    "register_backend",
    "register_object",
    "register_robot",
    "require_command",
    "resolve_object",
    "resolve_robot",
    "sensing_surface",
    "tetrahedralize",
]

import gymnasium as _gym

from tactile_core.envs.policies import BlindGraspPolicy, ConstantPolicy, ScriptedGraspPolicy
from tactile_core.task import SCENARIOS, GraspTaskConfig

ENV_ID = "TactileGrasp-v0"
if ENV_ID not in _gym.registry:
    # Registration is gymnasium's documented plug-in mechanism; it touches only its registry.
    _gym.register(
        id=ENV_ID,
        entry_point="tactile_core.envs.grasp_env:TactileGraspEnv",
        # The default task's horizon, so time-limit-aware tools see it. gymnasium hides the
        # limit from the env itself: a task of another horizon needs
        # gym.make(..., max_episode_steps=task.max_steps) (documented in the env).
        max_episode_steps=GraspTaskConfig().max_steps,
        # gymnasium's passive checker marks itself done before the env's first reset returns,
        # so a refused first reset() left every later step() failing inside the checker. The
        # env validates its own arguments, actions and reports (and the test suite runs
        # gymnasium's full check_env on it), so the passive one is off.
        disable_env_checker=True,
    )

__all__ += ["ENV_ID", "SCENARIOS", "BlindGraspPolicy", "ConstantPolicy", "GraspTaskConfig"]
__all__ += ["ScriptedGraspPolicy"]

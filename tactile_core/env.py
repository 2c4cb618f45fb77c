"""``TactileGrasp-v0``: the deformable-object grasp task of the paper as a gymnasium env.

>>> import gymnasium, tactile_core  # doctest: +SKIP
>>> env = gymnasium.make("TactileGrasp-v0", backend="pybullet", scenario="basic")  # doctest: +SKIP

Action: ``Box(-1, 1, (1,))``, the jaw speed as a fraction of the gripper's maximum closing speed
(> 0 closes, < 0 opens, 0 holds). Out-of-range actions are clipped to [-1, 1]; a NaN or infinite
action raises ``ValueError``. Observation: see :mod:`tactile_core.observation`. ``info`` holds
the outcome flags ``success``, ``dropped``, ``broken``, ``sim_error`` (and ``is_success``), the
episode's ``peak_pad_force_n`` and ``peak_compression`` so far, the step's ``contact_fraction``,
``object`` and ``phase``.

Rendering defaults to the numpy rasteriser: on a CPU it was measured 3-4x faster than pyrender
through EGL for these small images (``benchmarks/bench_render.py``), and gives the same images.
``renderer="auto"`` prefers pyrender and falls back to numpy, with a one-line warning, where no
GL context can be made.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from .backend import GripperCommand, PhysicsBackend, backend_names, make_backend
from .catalogue import OBJECTS, ROBOTS
from .geometry import pose_from_rpy
from .meshing import TetMesh, tetrahedralize
from .observation import SensorSuite, scene_geometry
from .sensors import GelDepthSpec, ProprioSpec, SegmentationCamera, SegmentationSpec, SensorSpec
from .sensors.base import SensorContext
from .specs import CameraSpec, ObjectSpec, SceneSpec, SimulationSpec, TactileSensorSpec
from .task import SCENARIOS, EpisodeMonitor, GraspTaskConfig, contact_fraction, step_reward
from .urdf import robot_link_names
from .validation import require_choice, require_int_range

SCENE_VIEW_COLOURS = np.array([[235, 235, 240], [90, 90, 100], [200, 60, 60]], dtype=np.uint8)


class TactileGraspEnv(gym.Env[dict[str, NDArray], NDArray[np.float32]]):
    """Grasp a soft object, then hold it while the arm lifts it along a scripted path."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        backend: str = "pybullet",
        scenario: str = "basic",
        object: str | None = None,
        robot: str = "floating_2f85",
        image_size: int = 128,
        seed: int | None = None,
        renderer: str = "numpy",
        tactile_dtype: Literal["float32", "uint8"] = "float32",
        task: GraspTaskConfig | None = None,
        simulation: SimulationSpec | None = None,
        sensor: TactileSensorSpec | None = None,
        camera: CameraSpec | None = None,
        render_mode: str | None = None,
        sensors: Sequence[str | SensorSpec] | None = None,
    ) -> None:
        require_choice("backend", backend, backend_names())
        self.scenario = SCENARIOS.get(scenario)
        self.fixed_object = OBJECTS.get(object) if object is not None else None
        self.robot = ROBOTS.get(robot)
        require_int_range("image_size", image_size, 16, 512)
        if image_size % 2:
            raise ValueError(f"image_size must be even (two pads side by side), got {image_size}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.task = task or GraspTaskConfig()
        self.simulation = simulation or SimulationSpec()
        self.image_size = image_size
        contact = GelDepthSpec.from_tactile_spec(sensor or TactileSensorSpec())
        if sensors is None:
            sensors = (
                SegmentationSpec(camera=camera or CameraSpec()),
                replace(contact, dtype=tactile_dtype),
                ProprioSpec(),
            )
        else:
            if camera is not None or tactile_dtype != "float32":
                raise ValueError(
                    "camera and tactile_dtype configure the default sensors only; with "
                    "sensors=... put them in the specs (SegmentationSpec(camera=...), "
                    "GelDepthSpec(dtype=...))"
                )
            if isinstance(sensors, str | SensorSpec):
                sensors = (sensors,)
            sensors = tuple(sensors)
        self.sensor_specs = tuple(sensors)
        context = SensorContext(
            image_size_px=image_size,
            renderer=renderer,
            robot=self.robot,
            link_names=robot_link_names(self.robot),
            seed=seed,
        )
        self.sensors = SensorSuite(sensors, context, contact=contact)
        self._scene_camera = (
            SegmentationCamera(
                replace(camera or CameraSpec(), image_size_px=256), renderer=renderer
            )
            if render_mode == "rgb_array"
            else None
        )
        self.backend_name = backend
        self._backend: PhysicsBackend | None = None
        self._default_seed = seed
        self._meshes: dict[str, TetMesh] = {}
        self.observation_space = self.sensors.observation_space
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self._step_count = 0
        self._last_state = None
        self._last_info: dict[str, Any] = {}

    # -- episode -------------------------------------------------------------------------
    @property
    def max_steps(self) -> int:
        return self.task.max_steps

    def grasp_height_m(self, obj: ObjectSpec) -> float:
        """TCP height of the aligned pose: the object's mid-height, raised where needed so
        that the palm's underside stays 5 mm above the object's top."""
        palm_clear = obj.size_m[2] + 0.005 - self.robot.gripper.palm_height_m
        return max(obj.size_m[2] / 2.0, palm_clear)

    def _mesh(self, obj: ObjectSpec) -> TetMesh:
        if obj.name not in self._meshes:
            self._meshes[obj.name] = tetrahedralize(obj)
        return self._meshes[obj.name]

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, NDArray], dict[str, Any]]:
        if seed is None and self._default_seed is not None and self._backend is None:
            seed = self._default_seed
        super().reset(seed=seed)
        options = options or {}
        obj = self.fixed_object
        if "object" in options:
            obj = OBJECTS.get(options["object"])
        if obj is None:
            obj = OBJECTS.get(self.scenario.draw_object(self.np_random))
        mesh = self._mesh(obj)
        cfg = self.task

        grasp = np.array([0.0, 0.0, self.grasp_height_m(obj)])
        start = grasp + [0.0, 0.0, cfg.descent_m]
        path = self.scenario.lift_path(grasp, cfg.lift_height_m, cfg.lift_steps, self.np_random)
        self._targets = np.vstack(
            [
                np.repeat(grasp[None], cfg.grasp_steps, 0),
                path,
                np.repeat(path[-1:], cfg.hold_steps, 0),
            ]
        )
        scene = SceneSpec(
            robot=self.robot,
            object=obj,
            simulation=self.simulation,
            gripper_start_pose=(*start, 0.0, 0.0, 0.0),
            seed=int(self.np_random.integers(2**31 - 1)),
        )
        if self._backend is None:
            self._backend = make_backend(self.backend_name)
        self._backend.load(scene)
        # Scripted descent to the aligned pose while the object settles, fingers held open.
        for k in range(1, cfg.descent_steps + 1):
            target = start + (grasp - start) * min(1.0, k / max(1, cfg.descent_steps - 1))
            self._backend.step(GripperCommand(pose_from_rpy(target, (0, 0, 0)), 0.0))
        self.sensors.bind(
            scene_geometry(
                self._backend.robot_visuals(), mesh, obj, self._backend.link_names(), self.robot
            )
        )
        self._object = obj
        self._monitor = EpisodeMonitor(cfg, obj, mesh)
        self._step_count = 0
        state = self._backend.state()
        self._last_state = state
        obs, tactile = self.sensors.observe(state)
        info = self._info(contact_fraction(tactile, cfg.reward.tactile_threshold), None)
        return obs, info

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[dict[str, NDArray], float, bool, bool, dict[str, Any]]:
        if self._backend is None or self._last_state is None:
            raise RuntimeError("call reset() before step()")
        speed = self._action_to_speed(action)
        k = self._step_count + 1
        target = pose_from_rpy(self._targets[min(k, self.max_steps) - 1], (0, 0, 0))
        self._backend.step(GripperCommand(target, speed))
        self._step_count = k
        state = self._backend.state()
        self._last_state = state
        obs, tactile = self.sensors.observe(state)
        outcome = self._monitor.judge(state, k)
        terminated = outcome.terminal
        truncated = not terminated and k >= self.max_steps
        frac = contact_fraction(tactile, self.task.reward.tactile_threshold)
        reward = step_reward(
            self.task.reward,
            success=outcome.success,
            broken=outcome.broken,
            dropped=outcome.dropped,
            terminated=terminated,
            contact_frac=frac,
            max_steps=self.max_steps,
        )
        return obs, float(reward), terminated, truncated, self._info(frac, outcome)

    def _action_to_speed(self, action: NDArray[np.float32]) -> float:
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (1,):
            raise ValueError(f"action must have shape (1,), got {np.shape(action)}")
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite, got {a[0]!r}")
        # Documented behaviour: out-of-range commands are clipped, not rejected.
        return float(np.clip(a[0], -1.0, 1.0)) * self.robot.gripper.max_closing_speed_mps

    def _phase(self) -> str:
        k = self._step_count
        if k <= self.task.grasp_steps:
            return "grasp"
        return "lift" if k <= self.task.grasp_steps + self.task.lift_steps else "hold"

    def _info(self, frac: float, outcome: Any) -> dict[str, Any]:
        success = bool(outcome is not None and outcome.success)
        info = {
            "success": success,
            "is_success": success,
            "dropped": bool(outcome is not None and outcome.dropped),
            "broken": bool(outcome is not None and outcome.broken),
            "sim_error": bool(outcome is not None and outcome.sim_error),
            "peak_pad_force_n": self._monitor.peak_pad_force_n,
            "peak_compression": self._monitor.peak_compression,
            "contact_fraction": frac,
            "object": self._object.name,
            "phase": self._phase(),
        }
        self._last_info = info
        return info

    # -- rendering -----------------------------------------------------------------------
    def render(self) -> NDArray[np.uint8] | None:
        """``rgb_array``: a 256x256 colour view of the scene from the observation camera."""
        if self.render_mode != "rgb_array" or self._scene_camera is None:
            return None
        if self._last_state is None:
            return np.zeros((256, 256, 3), dtype=np.uint8)
        labels = self._scene_camera.render(self.sensors.layers(self._last_state))
        colours = SCENE_VIEW_COLOURS.copy()
        colours[2] = np.round(np.asarray(self._object.color_rgba[:3]) * 255).astype(np.uint8)
        return colours[labels]

    def close(self) -> None:
        if self._backend is not None:
            self._backend.close()
            self._backend = None
        self.sensors.close()
        super().close()

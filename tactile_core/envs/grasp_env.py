"""``TactileGrasp-v0``: the deformable-object grasp task of the paper as a gymnasium env.

>>> import gymnasium, tactile_core  # doctest: +SKIP
>>> env = gymnasium.make("TactileGrasp-v0", backend="pybullet", scenario="basic")  # doctest: +SKIP

Everything a user of the env needs (action and observation spaces with bounds, rewards,
starting state, episode end, arguments, ``reset`` options, ``info`` keys) is documented once, in
the :class:`TactileGraspEnv` docstring (``help(tactile_core.envs.grasp_env.TactileGraspEnv)``).
This module also holds the helpers the env composes: the sensor suite
(:mod:`tactile_core.envs.observation`), the task phases and reward (:mod:`tactile_core.task`)
and the backend (by name).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from typing import Any, ParamSpec, cast

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from tactile_core.base.geometry import pose_from_rpy
from tactile_core.base.validation import (
    require_choice,
    require_instance,
    require_int_range,
    spec_from_mapping,
)
from tactile_core.envs.observation import SensorSuite, scene_geometry
from tactile_core.meshing import TetMesh, object_mesh
from tactile_core.physics.backend import (
    BackendState,
    GripperCommand,
    PhysicsBackend,
    SimulationError,
    backend_names,
    check_capabilities,
    make_backend,
)
from tactile_core.physics.grading import graded_object
from tactile_core.scene.catalogue import OBJECTS, ROBOTS
from tactile_core.scene.placement import FLOOR_CLEARANCE_M as FLOOR_CLEARANCE_M
from tactile_core.scene.placement import GraspLimits, rest_object
from tactile_core.scene.resolve import check_object_for_backend, resolve_object, resolve_robot
from tactile_core.scene.urdf import robot_link_names, robot_visuals
from tactile_core.scene.variation import VARIATIONS, Variation, VariationSpec, resolve_variation
from tactile_core.sensors import (
    WORLD,
    GelDepthSpec,
    GelPadSpec,
    SegmentationCamera,
    SegmentationSpec,
    SensorContext,
    SensorItem,
    SensorSpec,
    default_sensors,
    gel_model_entries,
    sensor_specs,
)
from tactile_core.specs import (
    CameraSpec,
    ObjectSpec,
    RobotSpec,
    SceneSpec,
    SimulationSpec,
    TactileSensorSpec,
)
from tactile_core.task import (
    SCENARIOS,
    EpisodeMonitor,
    GraspTaskConfig,
    contact_fraction,
    step_reward,
)
from tactile_core.task.grasp import Outcome
from tactile_core.task.state_check import state_fault

SIM_ERROR_REWARD = 0.0
"""Reward of the step on which a simulation fault ends the episode."""
RESET_OPTIONS: tuple[str, ...] = ("object", "variation")
"""Keys that ``reset(options=...)`` accepts."""

SCENE_VIEW_COLOURS = np.array([[235, 235, 240], [90, 90, 100], [200, 60, 60]], dtype=np.uint8)


def _exception_text(err: BaseException) -> str:
    """``Type: message`` on one line, so that a fault's reason names what was raised."""
    message = " ".join(str(err).split())
    return f"{type(err).__name__}: {message}" if message else type(err).__name__


def check_seed(field: str, seed: object) -> int | None:
    """None or a non-negative int (numpy's seeding range), else ValueError naming ``field``."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise ValueError(f"{field} must be None or an int >= 0, got {type(seed).__name__} {seed!r}")
    if seed < 0:
        raise ValueError(f"{field} must be None or an int >= 0, got {seed}")
    return int(seed)


def check_reset_options(options: object) -> dict[str, Any]:
    """``reset`` options as a dict; unknown keys are refused with the valid ones listed."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"options must be a dict or None, got {type(options).__name__}")
    unknown = sorted(str(k) for k in options if k not in RESET_OPTIONS)
    if unknown:
        raise ValueError(
            f"unknown reset option(s) {unknown}; valid options: {', '.join(RESET_OPTIONS)}"
        )
    return dict(options)


REPLACED_KEYWORDS: tuple[str, ...] = ("sensor", "camera", "gel_model", "tactile_dtype")
"""Env keywords that ``sensors=`` replaced; each is refused with the ``sensors=`` that says it."""
_PAD_FIELDS = ("pad_size_m", "gel_depth_m", "max_penetration_m", "gel_model", "gel_modulus_pa")

_P = ParamSpec("_P")


def replaced_keywords_message(replaced: Mapping[str, Any], sensors: object = None) -> str:
    """The refusal of the replaced keywords in ``replaced`` (name -> value given), spelling
    out the ``sensors=`` that sets the same observation."""
    names = ", ".join(f"{k}=" for k in replaced)
    verb = "was" if len(replaced) == 1 else "were"
    if sensors is not None:
        return (
            f"{names} {verb} replaced by sensors= alone, which is given here: set them on "
            "the specs in sensors= (GelDepthSpec(gel_model=..., dtype=...) for the tactile "
            "image, SegmentationSpec(camera=...) for the scene camera)"
        )
    if "sensor" not in replaced:
        args = ", ".join(f"{k}={v!r}" for k, v in replaced.items())
        new = f"sensors=default_sensors({args})"
    else:
        pads = replaced["sensor"]
        gel = {
            f: getattr(pads, f) if isinstance(pads, TactileSensorSpec) else "..."
            for f in ("pad_size_m", "gel_depth_m", "noise_std")
        }
        if "gel_model" in replaced:
            gel["gel_model"] = replaced["gel_model"]
        if "tactile_dtype" in replaced:
            gel["dtype"] = replaced["tactile_dtype"]
        camera = f"camera={replaced['camera']!r}" if "camera" in replaced else ""
        fields = ", ".join(f"{k}={v}" if v == "..." else f"{k}={v!r}" for k, v in gel.items())
        new = f"sensors=(SegmentationSpec({camera}), GelDepthSpec({fields}), ProprioSpec())"
    return f"{names} {verb} replaced: pass {new} (from tactile_core.sensors)"


def _refuse_replaced_keywords(init: Callable[_P, None]) -> Callable[_P, None]:
    """``init`` refusing :data:`REPLACED_KEYWORDS` with the new form; its signature (what
    ``inspect.signature`` and the command lines' keyword checks read) stays ``init``'s."""

    @functools.wraps(init)
    def checked(*args: _P.args, **kwargs: _P.kwargs) -> None:
        replaced = {k: kwargs[k] for k in REPLACED_KEYWORDS if k in kwargs}
        if replaced:
            raise ValueError(replaced_keywords_message(replaced, kwargs.get("sensors")))
        init(*args, **kwargs)

    return checked


def upgrade_env_kwargs(kwargs: Mapping[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """Env kwargs saved in a replaced form (``gel_model``, ``tactile_dtype``: what JSON
    configs held) mapped onto ``sensors=``, and a note per change; others are returned as
    they are (the env refuses ``sensor`` and ``camera``, which JSON could not hold)."""
    out = dict(kwargs)
    old = {k: out.pop(k) for k in ("gel_model", "tactile_dtype") if k in out}
    if not old:
        return out, []
    sensors = out.get("sensors")
    if sensors is None:
        entries: list[SensorItem] = ["segmentation", "gel_depth", "proprio"]
    elif isinstance(sensors, str | Mapping):
        entries = [sensors]
    else:
        entries = list(sensors)
    out["sensors"] = gel_model_entries(
        entries, old.get("gel_model", "indentation"), old.get("tactile_dtype")
    )
    given = ", ".join(f"{k}={v!r}" for k, v in old.items())
    return out, [f"env kwargs {given} mapped onto sensors={out['sensors']!r}"]


def reward_pads(specs: Sequence[SensorSpec]) -> GelDepthSpec:
    """The gel-depth pads that the reward's contact term reads: both pads, float32,
    noise-free, with the pad geometry and gel model of the observed ``tactile`` gel-depth
    image (its image size too), else of the first observed gel-pad sensor, else the
    robot's pads with the default gel (indentation)."""
    tactile = [s for s in specs if isinstance(s, GelDepthSpec) and s.key == "tactile"]
    if tactile:
        fields = (*_PAD_FIELDS, "image_size_px", "full_scale_force_n")
        return replace(GelDepthSpec(), **{f: getattr(tactile[0], f) for f in fields})
    pads = [s for s in specs if isinstance(s, GelPadSpec)]
    if pads:
        return replace(GelDepthSpec(), **{f: getattr(pads[0], f) for f in _PAD_FIELDS})
    return GelDepthSpec()


def view_camera(specs: Sequence[SensorSpec]) -> CameraSpec:
    """The ``render()`` view's camera: that of the first world-fixed segmentation sensor,
    else the default scene camera."""
    for spec in specs:
        if isinstance(spec, SegmentationSpec) and spec.attach_to == WORLD:
            return spec.camera
    return CameraSpec()


def _robot_spec(robot: object) -> RobotSpec:
    """The env's ``robot`` argument as a spec: a registered name, or a spec used as given."""
    if isinstance(robot, RobotSpec):
        return robot
    if not isinstance(robot, str):
        raise ValueError(
            f"robot must be a registered robot name or a tactile_core.RobotSpec, got {robot!r}"
        )
    if robot not in ROBOTS.names():
        raise ValueError(
            f"unknown robot {robot!r}; valid names: {', '.join(ROBOTS.names())} "
            "(or pass a tactile_core.RobotSpec)"
        )
    return ROBOTS.get(robot)


class TactileGraspEnv(gym.Env[dict[str, NDArray], NDArray[np.float32]]):
    """Grasp a soft object, then hold it while the arm lifts it along a scripted path.

    ## Description

    The deformable-object grasp task of the paper. A two-finger gripper (the Robotiq 2F-85 by
    default) starts open around a soft object (an FEM body on PyBullet, particles and springs on
    SAPIEN) resting on the floor. The agent controls only the jaw speed; the arm follows a
    scripted path: ``task.grasp_steps`` steps still (20 for the 2F-85, 1 s), ``task.lift_steps``
    (40) steps lifting ``task.lift_height_m`` (0.3 m) to the goal, ``task.hold_steps`` (4) steps
    holding there. The agent must squeeze hard enough not to drop the object and gently enough
    not to break it, seeing the scene camera's segmentation, the gel pads' tactile images and its
    own state. One step is ``simulation.control_dt_s`` (0.05 s) of simulation on any registered
    backend; the observation code is the same on every engine.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``:

    | index | meaning | range | units |
    |---|---|---|---|
    | 0 | jaw speed: > 0 closes, < 0 opens, 0 holds | [-1, 1] | x ``max_closing_speed_mps`` |

    The unit is the gripper's maximum closing speed per jaw (``robot.gripper``: 0.05 m/s for the
    2F-85, 0.2 m/s for the Panda hand). Out-of-range values are clipped to [-1, 1]; a NaN or
    infinite action, one of another shape than (1,) (a scalar or (1, 1) too), or one that is not
    int or float (complex, string, bool, object) raises ``ValueError``.

    ## Observation Space

    A ``Dict`` with one key per sensor of ``sensors``. The default sensors (the paper's three,
    :func:`tactile_core.sensors.default_sensors`), with S the ``image_size``:

    | key | shape | dtype | bounds | meaning |
    |---|---|---|---|---|
    | ``segmentation`` | (1, S, S) | uint8 | [0, 2] | labels: 0 background, 1 robot, 2 object |
    | ``tactile`` | (1, S, S) | float32 | [0, 1] | gel indentation, left and right pad |
    | ``proprio`` | (7,) | float32 | per index, below | TCP pose (world) and jaw travel |

    - ``segmentation``: from the fixed scene camera (``SegmentationSpec.camera``), framed to
      hold the object on the floor and the gripper at the goal.
    - ``tactile``: the two pads side by side, each S x S/2; a pixel is the indentation of a
      3 mm elastic gel that carries the pad's force, over that of a flat 10 N press on the
      whole pad, clipped to [0, 1] (0 no force; a flat face reads F / 10 N everywhere, a round
      one a patch growing with force; :mod:`tactile_core.sensors.indentation`); row 0 is the
      palm edge, column 0 the pad's -x edge (:class:`~tactile_core.specs.TactileSensorSpec`).
      ``sensors=default_sensors(tactile_dtype="uint8")``: uint8 in [0, 255] (x 255,
      rounded). The paper's proximity image, (gel_depth_m - d) / gel_depth_m with d the
      distance from the pad to the object, is ``sensors=default_sensors(gel_model="proximity")``.
    - ``proprio``: 0-2 TCP position x, y, z in [-10, 10] m; 3-5 TCP roll, pitch, yaw in
      [-pi, pi] rad (extrinsic xyz); 6 the mean jaw travel from fully open in [0, stroke / 2] m
      (0.0425 m for the 2F-85, 0.04 m for the Panda hand). Values are clipped into the bounds.

    Any other ``sensors=`` (registered names or specs; see :mod:`tactile_core.sensors`) gives
    one key per sensor (its spec's ``key``) with that sensor's
    shape, dtype and bounds, e.g. ``gel_rgb`` and ``wrist_rgb`` (3, S, S) uint8 in [0, 255],
    ``scene_depth`` (1, S, S) float32 metres in [near_m, far_m], ``gel_markers`` and
    ``pad_pressure`` (2, 16, 8, 3) float32, ``pad_force`` (2,) float32 N. Two sensors with one
    key are refused. For Stable-Baselines3, wrap the env in
    :class:`tactile_core.envs.wrappers.SB3ImageObservation` (every image as uint8 in [0, 255], so
    ``MultiInputPolicy`` gives each one a NatureCNN).

    ## Rewards

    r = r_s + r_f + r_c (:mod:`tactile_core.task.reward`, configured by ``task.reward``):
    r_s = 1 on success; r_f = -0.3 when broken, -0.7 when dropped; r_c = P / T on every
    non-terminal step, with P the fraction of gel-depth pixels >= 0.3 and T =
    ``task.max_steps``. P is read from noise-free float gel-depth pads whatever sensors are
    observed, with the pad geometry and ``gel_model`` of the observed ``tactile`` gel-depth
    image, else of the first observed gel-pad sensor, else the robot's pads with the default
    gel (:func:`reward_pads`). The best return is just
    under 2. The step on which a simulation fault ends the episode pays
    :data:`SIM_ERROR_REWARD` (0).

    ## Starting State

    ``reset()`` draws the object uniformly from the scenario's objects (``basic`` and
    ``random_move``: ``cylinder``, ``box``; ``more_objects``: every graspable registered object
    without a group; ``novel_shapes``: the ``"everyday"`` group), unless ``object`` fixes it or
    ``options={"object": ...}`` picks it. The object is loaded in its rest pose (a mesh turned
    onto its most stable face unless ``rest_pose="as_given"``), centred under the gripper. The
    open gripper starts ``task.descent_m`` (5 cm) above the grasp pose and descends to it in
    ``task.descent_steps`` (6) scripted steps while the object settles; the grasp height is the
    object's mid-height, raised so the fingertips clear the floor (:meth:`grasp_height_m`).
    Randomness (the object, ``random_move``'s three way points and goal, the engine's seed and,
    with ``variation``, the object's offset, turn, stiffness, friction and mass) comes from the
    env's ``np_random``. An object that collapsed under its own weight while
    settling is refused (``ValueError``); a fault while settling (any exception from the
    backend included) raises :class:`~tactile_core.physics.backend.SimulationError`, and the env
    stays
    usable: a later ``reset()`` starts afresh. At construction, an object the gripper cannot
    grasp (:class:`tactile_core.scene.placement.GraspLimits`) or the backend cannot run is refused.

    ## Episode End

    - Termination: success (the last of the T steps is reached with the object held); dropped
      (during lift or hold the object drifts more than ``task.drop_distance_m``, 4 cm, from where
      it sat relative to the TCP when the lift began, or neither pad touches it for
      ``task.contact_loss_steps``, 3, steps); broken (a pad force above the object's burst force,
      a compression 1 - gap / rest width above its limit while both pads touch, or the volume
      below ``task.collapse_volume_fraction``, 0.5, of rest); or a simulation fault.
    - Simulation fault: a backend report with a non-finite or malformed field, a negative force,
      an object node more than ``task.blowup_distance_m`` (1 m) from the TCP, or a
      :class:`~tactile_core.physics.backend.SimulationError` or any other exception out of the
      backend's ``step()`` or ``state()`` ends the episode: ``terminated=True``,
      ``info["sim_error"]`` and ``info["sim_error_reason"]`` (for an exception, ``"engine
      error: <type>: <message>"``), reward 0 and
      the last valid observation (inside the space). The next ``reset()`` reloads the world.
    - Truncation: the env judges its own last step (success or failure) and terminates there,
      so by itself it never truncates. ``gym.make`` adds gymnasium's ``TimeLimit`` of 64 steps
      (the default T), which also sets ``truncated=True`` on that last, terminated step; with a
      ``task`` of another T pass ``gym.make(..., max_episode_steps=task.max_steps)``.
    - After the end, ``step()`` raises ``RuntimeError`` until ``reset()``.

    ## Arguments

    ``gym.make("TactileGrasp-v0", backend="pybullet", scenario="basic", image_size=128, seed=0)``
    (every argument is a keyword; a bad one raises ``ValueError`` naming it). Each thing has
    one argument: the observation is ``sensors`` alone.

    - ``backend="pybullet"``: a registered backend (:func:`tactile_core.backend_names`:
      ``pybullet``, ``sapien`` and plug-ins).
    - ``scenario="basic"``: a registered scenario, its objects and lift path (``basic``,
      ``random_move``, ``more_objects``, ``novel_shapes`` and plug-ins).
    - ``object=None``: the object of every episode instead of the draw: a registered name or
      a :class:`~tactile_core.ObjectSpec`, resolved and checked as a registered one is.
    - ``robot="floating_2f85"``: a registered robot (``floating_2f85``, ``arm6_2f85``, ``panda``)
      or a :class:`~tactile_core.RobotSpec`, checked as a registered one is.
    - ``sensors=None``: the observation, a tuple of sensor specs (registered names stand for
      their default spec; JSON env kwargs may give ``{"name": "gel_depth", "gel_model":
      "proximity"}``, :func:`tactile_core.sensors.sensor_specs`); None: the paper's three,
      ``default_sensors()``. ``default_sensors(gel_model=..., tactile_dtype=..., camera=...)``
      builds the default set with those changes. Two sensors with one key are refused.
    - ``image_size=128``: S, the side of every image whose spec leaves its size unset (all of
      the default set's), in pixels, even, in [16, 512]; a spec's ``image_size_px`` sets that
      one sensor's.
    - ``renderer="numpy"``: the rasteriser every sensor uses: ``"numpy"``, ``"pyrender"`` or
      ``"auto"`` (pyrender, else numpy with a one-line warning); numpy is measured 3-4x
      faster on a CPU and gives the same images.
    - ``task=None``: a :class:`~tactile_core.task.GraspTaskConfig` (phases, thresholds, reward);
      None: the default, its grasp phase sized for the gripper
      (:meth:`~tactile_core.task.GraspTaskConfig.for_gripper`).
    - ``simulation=None``: a :class:`~tactile_core.specs.SimulationSpec` (control period,
      physics steps per backend, gravity, object stiffness) or a mapping of its fields (e.g.
      ``{"stiffness": "engine"}`` in JSON env kwargs); None: the default.
    - ``variation=None``: per-episode variation of the object's start pose and material
      (:mod:`tactile_core.scene.variation`): a
      :class:`~tactile_core.scene.variation.VariationSpec`, a level
      name (``"trial"``: +-0.5 / +-3 mm across / along the pads, +-3 deg, +-5% stiffness,
      friction and mass, for evaluation;
      ``"domain_randomization"``: +-20%, for training) or a dict of the spec's fields (JSON
      env kwargs). Drawn at ``reset`` from ``np_random``; None or all-zero ranges draw nothing
      and give the episodes of an env without it. A scenario with a variation of its own
      (``varied``) joins its ranges with these (each range spans both).
    - ``seed=None``: None or an int >= 0; seeds the first ``reset()`` that gives no seed, and
      the sensors' noise.
    - ``render_mode=None``: None or ``"rgb_array"``.

    Replaced keywords (:data:`REPLACED_KEYWORDS`) are refused with a ``ValueError`` (as any
    bad argument is) that spells out the ``sensors=`` to pass instead: ``gel_model="proximity"`` ->
    ``sensors=default_sensors(gel_model="proximity")``, ``tactile_dtype="uint8"`` ->
    ``default_sensors(tactile_dtype="uint8")``, ``camera=c`` -> ``default_sensors(camera=c)``,
    ``sensor=TactileSensorSpec(...)`` -> ``sensors=(SegmentationSpec(), GelDepthSpec(pad_size_m=
    ..., gel_depth_m=..., noise_std=...), ProprioSpec())``. Env kwargs saved in JSON with
    ``gel_model`` or ``tactile_dtype`` are mapped by :func:`upgrade_env_kwargs`.

    ## Reset options

    ``reset(seed=None, options=None)``: ``seed`` is None or an int >= 0; ``options`` is None or
    a dict of these keys (:data:`RESET_OPTIONS`; any other key is refused, naming the valid ones):

    - ``"object"``: this episode's object, a registered name or an ``ObjectSpec``, checked as
      ``object`` is.
    - ``"variation"``: this episode's variation, in place of the constructor's, given as
      ``variation`` is (None: none this episode).

    ## Info keys

    ``reset()`` and ``step()`` return:

    - ``success`` (and the same value as ``is_success``), ``dropped``, ``broken``,
      ``sim_error``: bools, how the episode ended (all False before the end);
    - ``sim_error_reason``: str, only on the step that ends in a simulation fault;
    - ``peak_pad_force_n``: float, the largest pad force so far this episode (N);
    - ``peak_compression``: float, the largest compression so far while both pads touched;
    - ``contact_fraction``: float, this step's P (0 on a fault step);
    - ``object``: str, the episode's object;
    - ``phase``: str, ``"grasp"``, ``"lift"`` or ``"hold"`` for the step just taken (``"grasp"``
      after ``reset()``).
    - ``variation``: only when a variation is set (by ``variation`` or by the scenario): dict
      of the values applied this episode (``name``, ``object_position_m``, ``object_yaw_rad``
      and the relative changes ``youngs_modulus_rel``, ``friction_rel``, ``mass_rel``,
      ``size_rel``, ``burst_force_rel``).

    ## Rendering

    ``render_mode="rgb_array"``: ``render()`` returns a 256 x 256 x 3 uint8 colour view from the
    camera of the first world-fixed segmentation sensor, else the default scene camera
    (``metadata["render_fps"]`` 20). ``gymnasium.wrappers.RecordVideo``
    writes it through moviepy: ``pip install 'tactile-grasp[video]'``.

    ## Version History

    - v0: the paper's task; observations composed from sensor plug-ins, the default three
      bit-identical to the original ones.
    """

    # Not a ClassVar: gymnasium.Env declares ``metadata`` an instance attribute (mypy refuses
    # the override), though every env sets it on the class.
    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 20}  # noqa: RUF012

    @_refuse_replaced_keywords
    def __init__(
        self,
        *,
        backend: str = "pybullet",
        scenario: str = "basic",
        object: str | ObjectSpec | None = None,
        robot: str | RobotSpec = "floating_2f85",
        sensors: SensorItem | Sequence[SensorItem] | None = None,
        image_size: int = 128,
        renderer: str = "numpy",
        task: GraspTaskConfig | None = None,
        simulation: SimulationSpec | Mapping[str, Any] | None = None,
        variation: VariationSpec | str | Mapping[str, Any] | None = None,
        seed: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        require_choice("backend", backend, backend_names())
        self.variation = resolve_variation("variation", variation)
        check_seed("seed", seed)
        self.scenario = SCENARIOS.get(scenario)
        self.robot = resolve_robot(_robot_spec(robot))  # its pad size read from the URDF
        self.backend_name = backend
        self.grasp_limits = GraspLimits.for_robot(self.robot)
        if isinstance(simulation, Mapping):  # e.g. from JSON env kwargs
            simulation = spec_from_mapping("simulation", SimulationSpec, simulation)
        for field_name, value, expected in (
            ("task", task, GraspTaskConfig),
            ("simulation", simulation, SimulationSpec),
        ):
            if value is not None:
                require_instance(field_name, value, expected)
        self.simulation = simulation or SimulationSpec()
        self.fixed_object = self._checked_object(object) if object is not None else None
        # The scenario's object set (unless an object is fixed), resolved now against the
        # live registry; every object is checked.
        entries = self.scenario.object_entries(self.robot) if self.fixed_object is None else ()
        self._scenario_specs = tuple(self._checked_object(n) for n in entries)
        self.scenario_objects: tuple[str, ...] = tuple(s.name for s in self._scenario_specs)
        require_int_range("image_size", image_size, 16, 512)
        if image_size % 2:
            raise ValueError(f"image_size must be even (two pads side by side), got {image_size}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        # The grasp phase follows the gripper (20 steps for the 2F-85, the paper's).
        self.task = task or GraspTaskConfig.for_gripper(
            self.robot.gripper, self.simulation.control_dt_s
        )
        self.image_size = image_size
        specs = default_sensors() if sensors is None else sensor_specs(sensors)
        contact = reward_pads(specs)
        context = SensorContext(
            image_size_px=image_size,
            renderer=renderer,
            robot=self.robot,
            link_names=robot_link_names(self.robot),
            seed=seed,
        )
        # The specs as the sensors use them: names made specs, pad sizes read from the robot.
        self.sensor_specs = tuple(s.resolved(context) for s in specs)
        self.sensors = SensorSuite(specs, context, contact=contact)
        self._scene_camera = (
            SegmentationCamera(replace(view_camera(specs), image_size_px=256), renderer=renderer)
            if render_mode == "rgb_array"
            else None
        )
        self._backend: PhysicsBackend | None = None
        self._default_seed = seed
        # gymnasium types a Dict space as Space[dict[str, Space]]; its samples are arrays.
        self.observation_space = cast(
            "gym.spaces.Space[dict[str, NDArray]]", self.sensors.observation_space
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self._step_count = 0
        self._last_state: BackendState | None = None
        self._last_obs: dict[str, NDArray] = {}
        self._episode_over = False
        self._last_info: dict[str, Any] = {}
        self._variation: Variation | None = None

    # -- episode -------------------------------------------------------------------------
    @property
    def max_steps(self) -> int:
        return self.task.max_steps

    def grasp_height_m(self, obj: ObjectSpec) -> float:
        """TCP height of the aligned pose over ``obj`` in its rest pose: the object's
        mid-height, raised where needed so that the open fingertips (their reach below the
        TCP read from the URDF) clear the floor and the palm's underside clears the object's
        top (:meth:`tactile_core.scene.placement.GraspLimits.grasp_height_m`)."""
        return self.grasp_limits.grasp_height_m(obj)

    def _checked_object(self, obj: str | ObjectSpec) -> ObjectSpec:
        """Object ``obj`` (a registered name or a spec, resolved alike) in its rest pose
        (meshed graded under the pads when ``simulation.object_contact_resolution_m`` is
        set), refused (ValueError with the numbers) if the backend cannot run it or the
        gripper cannot grasp it."""
        if not isinstance(obj, str | ObjectSpec):
            raise ValueError(
                f"object must be a registered object name or a tactile_core.ObjectSpec, got {obj!r}"
            )
        spec = resolve_object(obj if isinstance(obj, ObjectSpec) else OBJECTS.get(obj))
        check_capabilities(self.backend_name, self.robot, (spec,))
        check_object_for_backend(self.backend_name, spec)
        spec = graded_object(
            spec,
            self.simulation.object_contact_resolution_m,
            self.robot.gripper.resolved_pad_size_m,
        )
        obj = rest_object(spec)
        self.grasp_limits.check(obj)
        object_mesh(obj)  # meshed now: a surface that cannot be meshed is refused at gym.make
        return obj

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, NDArray], dict[str, Any]]:
        seed = check_seed("seed", seed)
        options = check_reset_options(options)
        if seed is None and self._default_seed is not None and self._backend is None:
            seed = self._default_seed
        super().reset(seed=seed)
        obj = self.fixed_object
        if "object" in options:
            obj = self._checked_object(options["object"])
        if obj is None:
            obj = self._scenario_specs[int(self.np_random.integers(len(self._scenario_specs)))]
        spec = (
            resolve_variation("options['variation']", options["variation"])
            if "variation" in options
            else self.variation
        )
        if self.scenario.variation is not None:
            # The scenario's own ranges, widened by the env's where those are wider.
            spec = VARIATIONS.get(self.scenario.variation).union(spec)
        mesh = object_mesh(obj)  # the backend loads this same mesh, in this node order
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
        scene_seed = int(self.np_random.integers(2**31 - 1))
        # Drawn last, and only when some range is non-zero: the draws before it (object,
        # path, engine seed) and so an episode without variation stay exactly as they were.
        self._variation = None if spec is None else spec.draw(self.np_random)
        if self._variation is not None:
            varied = self._variation.apply(obj)
            if varied.size_m != obj.size_m:
                # A new size is a new geometry: its own mesh, and the grasp (the path drawn
                # above, shifted: no new draws) at its new mid-height.
                mesh = object_mesh(varied)
                lift = np.array([0.0, 0.0, self.grasp_height_m(varied) - grasp[2]])
                grasp, start = grasp + lift, start + lift
                self._targets = self._targets + lift
            obj = varied
        scene = SceneSpec(
            robot=self.robot,
            object=obj,
            simulation=self.simulation,
            object_position_m=(0.0, 0.0, 0.0)
            if self._variation is None
            else self._variation.object_position_m,
            object_yaw_rad=0.0 if self._variation is None else self._variation.object_yaw_rad,
            gripper_start_pose=(*start, 0.0, 0.0, 0.0),
            seed=scene_seed,
        )
        if self._backend is None:
            self._backend = make_backend(self.backend_name)
        self._last_state = None  # no episode runs until this reset has succeeded
        self._backend.load(scene)
        # The robot's visuals come from its URDF, the same for every engine; the backend only
        # says which row of link_poses is which link.
        self.sensors.bind(
            scene_geometry(
                robot_visuals(self.robot), mesh, obj, self._backend.link_names(), self.robot
            )
        )
        # Scripted descent to the aligned pose while the object settles, fingers held open.
        for k in range(1, cfg.descent_steps + 1):
            target = start + (grasp - start) * min(1.0, k / max(1, cfg.descent_steps - 1))
            try:
                self._backend.step(GripperCommand(pose_from_rpy(target, (0, 0, 0)), 0.0))
            except Exception as err:  # any engine exception is a fault, not only ours
                raise SimulationError(
                    f"reset(): the simulation failed while object {obj.name!r} settled: "
                    f"{_exception_text(err)}"
                ) from err
        self._object = obj
        self._monitor = EpisodeMonitor(cfg, obj, mesh)
        self._step_count = 0
        self._episode_over = False
        try:
            state = self._backend.state()
        except Exception as err:
            raise SimulationError(
                f"reset(): the engine failed to report the scene of object {obj.name!r}: "
                f"{_exception_text(err)}"
            ) from err
        fault = self._fault(state, mesh)
        if fault is not None:
            raise SimulationError(
                f"reset(): the scene of object {obj.name!r} blew up while settling: {fault}"
            )
        self._check_settled(obj, mesh, state)
        self._last_state = state
        obs, tactile = self.sensors.observe(state)
        self._last_obs = obs
        info = self._info(contact_fraction(tactile, cfg.reward.tactile_threshold), None)
        return obs, info

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[dict[str, NDArray], float, bool, bool, dict[str, Any]]:
        if self._backend is None or self._last_state is None:
            raise RuntimeError("call reset() before step()")
        if self._episode_over:
            raise RuntimeError(
                "the episode has ended (terminated or truncated); call reset() before step()"
            )
        speed = self._action_to_speed(action)
        k = self._step_count + 1
        target = pose_from_rpy(self._targets[min(k, self.max_steps) - 1], (0, 0, 0))
        self._step_count = k
        fault: str | None
        try:
            self._backend.step(GripperCommand(target, speed))
            state = self._backend.state()
            fault = self._fault(state, self._monitor.mesh)
        except Exception as err:
            # Whatever an engine raises (a solver's RuntimeError, a binding's TypeError...)
            # ends the episode under the fault contract: an escaped exception would leave the
            # episode open with the engine in an unknown state.
            fault = f"engine error: {_exception_text(err)}"
        if fault is not None:
            return self._end_with_sim_error(fault)
        self._last_state = state
        obs, tactile = self.sensors.observe(state)
        self._last_obs = obs
        outcome = self._monitor.judge(state, k, checked=True)  # _fault ran above
        terminated = outcome.terminal
        truncated = not terminated and k >= self.max_steps
        self._episode_over = terminated or truncated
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

    def _fault(self, state: object, mesh: TetMesh) -> str | None:
        assert self.sensors.scene is not None
        return state_fault(
            state,
            len(mesh.vertices),
            len(self.sensors.scene.link_names),
            self.task.blowup_distance_m,
        )

    def _end_with_sim_error(
        self, reason: str
    ) -> tuple[dict[str, NDArray], float, bool, bool, dict[str, Any]]:
        """The fault contract: terminated, the last valid observation, reward 0."""
        self._episode_over = True
        info = self._info(0.0, Outcome(sim_error=True))
        info["sim_error_reason"] = reason
        obs = {key: np.array(value, copy=True) for key, value in self._last_obs.items()}
        return obs, SIM_ERROR_REWARD, True, False, info

    def _check_settled(self, obj: ObjectSpec, mesh: TetMesh, state: BackendState) -> None:
        """Refuse an object that collapsed under its own weight while settling."""
        volume = mesh.volume(state.object_vertices) / mesh.volume()
        height = float(np.ptp(state.object_vertices[:, 2])) / obj.resolved_size_m[2]
        limit = self.task.collapse_volume_fraction
        if volume < limit or height < limit:
            e = obj.material.youngs_modulus_pa
            raise ValueError(
                f"object {obj.name!r} collapsed under its own weight while settling: volume "
                f"{volume:.0%} and height {height:.0%} of rest (limit {limit:.0%}) with mass "
                f"{obj.mass_kg} kg and youngs_modulus_pa {e:.3g}; make it stiffer or lighter"
            )

    def _action_to_speed(self, action: NDArray[np.float32]) -> float:
        raw = np.asarray(action)
        # Real numbers only: numpy would turn "0.5" into 0.5 and drop a complex part.
        if raw.dtype.kind not in "iuf":
            raise ValueError(
                f"action must be real numbers (an int or float array of shape (1,) in "
                f"[-1, 1]), got dtype {raw.dtype}"
            )
        if raw.shape != (1,):
            raise ValueError(f"action must have shape (1,), got {raw.shape}")
        a = raw.astype(np.float64)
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
        if self._variation is not None:
            info["variation"] = self._variation.to_dict()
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

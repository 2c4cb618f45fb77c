"""TactileGrasp-v0 on every backend: gymnasium's checker, bad input, reward bookkeeping."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from kinematic_backend import register as register_kinematic

import tactile_core as tc
from tactile_core import make_backend
from tactile_core.envs.grasp_env import TactileGraspEnv
from tactile_core.meshing import object_mesh
from tactile_core.physics.backend import pad_gap
from tactile_core.sensing.surface import sensing_surface
from tactile_core.sensors import default_sensors

BACKENDS = ["pybullet", "sapien"]  # shipped engines; plugins: tests/test_backend_conformance.py


def make(backend: str, **kwargs) -> gym.Env:
    kwargs.setdefault("image_size", 64)
    return gym.make(tc.ENV_ID, backend=backend, **kwargs)


@pytest.mark.parametrize("backend", BACKENDS)
def test_gymnasium_env_checker_passes_without_warnings(backend: str) -> None:
    env = make(backend, image_size=128, seed=3)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    env.close()
    assert not [str(w.message) for w in caught]


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"backend": "gazebo"}, "unknown backend 'gazebo'; valid names: .*mujoco.*sapien"),
        ({"scenario": "zigzag"}, "unknown scenario 'zigzag'; valid names: basic, more_objects"),
        ({"object": "sphere"}, "unknown object 'sphere'; valid names: .*box, box_large"),
        ({"robot": "ur5"}, "unknown robot 'ur5'; valid names: "),
        ({"image_size": 63}, "image_size must be even"),
        ({"image_size": 8}, r"image_size must be an integer in \[16, 512\]"),
    ],
)
def test_bad_configuration_is_refused_with_the_valid_choices(kwargs: dict, pattern: str) -> None:
    kwargs = {"backend": "pybullet", **kwargs}
    with pytest.raises(ValueError, match=pattern):
        tc.envs.grasp_env.TactileGraspEnv(**kwargs)


@pytest.mark.parametrize("backend", BACKENDS)
def test_actions_nan_rejected_out_of_range_clipped(backend: str) -> None:
    env = make(backend, seed=0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(np.array([np.nan], np.float32))
    with pytest.raises(ValueError, match=r"action must have shape \(1,\)"):
        env.step(np.zeros(2, np.float32))
    clipped = [env.step(np.array([5.0], np.float32))[0] for _ in range(3)]
    env.reset(seed=0)
    full = [env.step(np.array([1.0], np.float32))[0] for _ in range(3)]
    env.close()
    for a, b in zip(clipped, full, strict=True):
        np.testing.assert_array_equal(a["tactile"], b["tactile"])
        np.testing.assert_array_equal(a["proprio"], b["proprio"])


@pytest.mark.parametrize("obj", tc.TRAIN_OBJECTS)
@pytest.mark.parametrize("backend", BACKENDS)
def test_scripted_episode_reward_and_outcome_bookkeeping(backend: str, obj: str) -> None:
    """The scripted baseline lifts every training object on every engine, and the reward and
    outcome bookkeeping of its episode add up."""
    env = make(backend, scenario="basic", object=obj, seed=1)
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    assert info["object"] == obj and info["phase"] == "grasp"
    policy = tc.ScriptedGraspPolicy()
    T = env.unwrapped.max_steps
    total, steps = 0.0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        steps += 1
        total += reward
        assert env.observation_space.contains(obs)
        if terminated or truncated:
            break
        assert reward == pytest.approx(info["contact_fraction"] / T)
    env.close()
    outcome = {k: info[k] for k in ("success", "dropped", "broken", "sim_error")}
    assert outcome == {"success": True, "dropped": False, "broken": False, "sim_error": False}
    assert terminated and steps <= T  # success terminates (gym.make's TimeLimit may truncate too)
    assert total <= 2.0
    assert info["peak_pad_force_n"] > 0.0
    # Success means the lift reached the last waypoint's height.
    assert obs["proprio"][2] == pytest.approx(env.unwrapped._targets[-1][2], abs=0.01)


def test_observation_layout() -> None:
    env = make("pybullet", seed=0, sensors=default_sensors(tactile_dtype="uint8"))
    obs, _ = env.reset(seed=0)
    for _ in range(15):
        obs, _, terminated, truncated, _ = env.step(np.array([0.6], np.float32))
        if terminated or truncated:
            break
    env.close()
    seg, tactile, proprio = obs["segmentation"], obs["tactile"], obs["proprio"]
    assert seg.dtype == np.uint8 and seg.shape == (1, 64, 64)
    assert set(np.unique(seg)) == {0, 1, 2}  # background, robot and object all visible
    assert tactile.dtype == np.uint8 and tactile.shape == (1, 64, 64)
    left, right = tactile[0, :, :32], tactile[0, :, 32:]
    assert left.max() > 0 and right.max() > 0  # both pads touch after closing
    assert proprio.shape == (7,) and proprio[6] > 0.005  # jaws travelled
    np.testing.assert_allclose(proprio[3:6], 0.0, atol=0.02)  # pointing down


# -- the core / backend contract -----------------------------------------------------------
ENGINES = ["pybullet", "sapien"]


@pytest.mark.parametrize("backend", ENGINES)
def test_env_and_backend_share_one_mesh_and_its_node_order(backend: str) -> None:
    env = TactileGraspEnv(backend=backend, object="box", image_size=32, seed=0)
    try:
        env.reset(seed=0)
        mesh = object_mesh(env._object)
        # One mesh object for the env's judge, its sensors and the engine.
        assert env._monitor.mesh is mesh
        assert env.sensors.scene is not None
        # The sensors render the object's sensing surface, carried by that mesh's nodes.
        surface = sensing_surface(env._object)
        assert env.sensors.scene.sensing_surface is surface
        assert env.sensors.scene.object_faces is surface.faces
        assert surface.nodes.max() < len(mesh.vertices)
        assert env._backend.object_mesh is mesh  # type: ignore[union-attr]
    finally:
        env.close()
    # A fresh load with the object moved and turned: row i of the reported nodes is node i of
    # the shared mesh (SAPIEN has settled it for 0.3 s by then: a sag under a millimetre).
    engine = make_backend(backend)
    yaw = 0.4
    scene = tc.SceneSpec(
        robot=tc.get_robot("floating_2f85"),
        object=tc.get_object("box"),
        object_position_m=(0.01, -0.02, 0.0),
        object_yaw_rad=yaw,
        gripper_start_pose=(0.0, 0.0, 0.2, 0.0, 0.0, 0.0),
    )
    try:
        engine.load(scene)
        state = engine.state()
    finally:
        engine.close()
    pose = tc.base.geometry.pose_from_rpy(scene.object_position_m, (0.0, 0.0, yaw))
    placed = mesh.vertices @ pose[:3, :3].T + pose[:3, 3]
    distance = np.linalg.norm(state.object_vertices[:, None] - placed[None], axis=2)
    np.testing.assert_array_equal(distance.argmin(axis=1), np.arange(len(placed)))
    assert np.diag(distance).max() < 2e-3
    assert state.pad_gap_m == pad_gap(state.pad_poses, state.tcp_pose)  # the core's formula


def test_a_bad_command_is_refused_with_one_message_on_every_engine() -> None:
    scene = tc.SceneSpec(
        robot=tc.get_robot("floating_2f85"),
        object=tc.get_object("box_small"),
        gripper_start_pose=(0.0, 0.0, 0.2, 0.0, 0.0, 0.0),
    )
    messages = {}
    for backend in [*ENGINES, register_kinematic()]:
        engine = make_backend(backend)
        try:
            engine.load(scene)
            with pytest.raises(ValueError, match=r"step\(\) needs a GripperCommand") as err:
                engine.step((np.eye(4), 0.01))  # type: ignore[arg-type]
            messages[backend] = str(err.value)
            assert engine.state().time_s == 0.0  # refused before anything moved
        finally:
            engine.close()
    assert len(set(messages.values())) == 1, messages
    # What a command holds is checked once, when it is made.
    with pytest.raises(ValueError, match="tcp_target must be a finite 4x4 pose matrix"):
        tc.GripperCommand(np.eye(3), 0.0)
    with pytest.raises(ValueError, match="finger_speed_mps must be a finite number"):
        tc.GripperCommand(np.eye(4), float("nan"))

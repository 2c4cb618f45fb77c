"""The agent follows the sensors: configured keys, RGB / depth images, frame stacks, CLI."""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import pytest
import torch
from fake_envs import ENV_ID, TactileSignEnv
from gymnasium import spaces
from gymnasium.wrappers import FrameStackObservation

from agents import DrQSACAgent, ReplayBuffer, TrainConfig, load_checkpoint
from agents.config import DEFAULT_SENSORS, config_from_args
from agents.replay import to_uint8_image, uint8_bounds
from agents.train import build_parser
from agents.train import main as train_main
from agents.training import Trainer, keys_from_sensors

pytestmark = pytest.mark.usefixtures("one_torch_thread")

S = 64
RGB_ENV_ID = "FakeRGBTouch-v0"
DEPTH_LOW, DEPTH_HIGH = 0.01, 3.0


class RGBTouchEnv(gym.Env):
    """Random observations under non-default keys: 3-channel uint8 camera and gel images, a
    bounded joint vector, a depth image in metres and a per-pad array (not an image)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, image_size: int = S, episode_length: int = 6, **_: Any) -> None:
        s = image_size
        self.observation_space = spaces.Dict(
            {
                "cam": spaces.Box(0, 255, (3, s, s), np.uint8),
                "touch": spaces.Box(0, 255, (3, s, s), np.uint8),
                "joints": spaces.Box(-2.0, 2.0, (5,), np.float32),
                "depth": spaces.Box(DEPTH_LOW, DEPTH_HIGH, (1, s, s), np.float32),
                "pressure": spaces.Box(0.0, np.inf, (2, 4, 8, 3), np.float32),
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.episode_length = episode_length
        self._t = 0

    def _obs(self) -> dict[str, np.ndarray]:
        return {k: s.sample() for k, s in self.observation_space.spaces.items()}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.observation_space.seed(int(self.np_random.integers(2**31)))
        self._t = 0
        return self._obs(), {}

    def step(self, action: np.ndarray):
        self._t += 1
        obs = self._obs()
        reward = float(np.sign(action[0]) == np.sign(obs["touch"][0].mean() - 127.5))
        return obs, reward, False, self._t >= self.episode_length, {}


if RGB_ENV_ID not in gym.registry:
    gym.register(RGB_ENV_ID, entry_point=RGBTouchEnv)


def config(**overrides: Any) -> TrainConfig:
    base: dict[str, Any] = dict(
        env_id=RGB_ENV_ID,
        env_module="",
        image_size=S,
        pad=4,
        encoder="ef",
        encoder_kwargs={"num_filters": 8},
        hidden_dim=32,
        batch_size=8,
        random_steps=12,
        total_steps=24,
        replay_capacity=200,
        eval_every=0,
        log_every=12,
        checkpoint_every=1000,
        tensorboard=False,
        progress=False,
        save_replay=False,
        device="cpu",
        vision_key="cam",
        tactile_key="touch",
        proprio_key="joints",
    )
    base.update(overrides)
    return TrainConfig(**base)


def _fill(env: gym.Env, agent: DrQSACAgent, steps: int = 30) -> ReplayBuffer:
    buf = ReplayBuffer(env.observation_space, 1, capacity=100, seed=0, image_keys=agent.image_keys)
    obs, _ = env.reset(seed=0)
    buf.start_episode(obs)
    for _ in range(steps):
        action = agent.act(obs)
        obs, reward, terminated, truncated, _ = env.step(action)
        buf.add(action, reward, obs, terminated, truncated)
        if terminated or truncated:
            obs, _ = env.reset()
            buf.start_episode(obs)
    return buf


def _first_conv_grads(agent: DrQSACAgent) -> list[torch.Tensor]:
    """Gradient of the first conv on the vision input and on the tactile input."""
    enc = agent.encoder
    if hasattr(enc, "cnn"):  # early fusion: one conv over [vision, tactile] channels
        grad = enc.cnn.convs[0].weight.grad
        return [grad[:, : enc.seg_channels], grad[:, enc.seg_channels :]]
    return [enc.seg_cnn.convs[0].weight.grad, enc.tactile_cnn.convs[0].weight.grad]


@pytest.mark.parametrize("encoder", ["ef", "csca"])
def test_custom_keys_and_rgb_images_learn(encoder: str) -> None:
    env = RGBTouchEnv()
    agent = DrQSACAgent(env.observation_space, env.action_space, config(encoder=encoder))
    assert (agent.encoder.seg_channels, agent.encoder.tactile_channels) == (3, 3)
    assert (agent.encoder.seg_max_label, agent.encoder.tactile_max_value) == (255.0, 255.0)
    obs, _ = env.reset(seed=1)
    assert agent.act(obs).shape == (1,)
    batch_obs = {k: np.stack([v, v]) for k, v in obs.items()}
    assert agent.act(batch_obs, eval=True).shape == (2, 1)
    buf = _fill(env, agent)
    before = [p.detach().clone() for p in agent.encoder.parameters()]
    for _ in range(3):
        metrics = agent.update(buf.sample(8))
        assert all(math.isfinite(v) for v in metrics.values()), metrics
    for grad in _first_conv_grads(agent):
        assert grad is not None and float(grad.abs().sum()) > 0
    after = list(agent.encoder.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(after, before, strict=True))


def test_frame_stacked_env() -> None:
    env = FrameStackObservation(RGBTouchEnv(), 3)
    assert env.observation_space["cam"].shape == (3, 3, S, S)
    agent = DrQSACAgent(env.observation_space, env.action_space, config(encoder="csca"))
    assert (agent.encoder.seg_channels, agent.encoder.tactile_channels) == (9, 9)
    assert agent.critic.q1[0].in_features == agent.encoder.out_dim + 3 * 5 + 1
    obs, _ = env.reset(seed=0)
    # Frames are folded frame-major: channels [frame 0 RGB, frame 1 RGB, frame 2 RGB].
    np.testing.assert_array_equal(
        agent._image_batch(obs["cam"], "cam")[0], obs["cam"].reshape(9, S, S)
    )
    assert agent.act(obs).shape == (1,)
    assert agent.act({k: v[None] for k, v in obs.items()}, eval=True).shape == (1, 1)
    buf = _fill(env, agent, steps=20)
    assert buf.obs["cam"].shape[1:] == (3, 3, S, S) and buf.obs["cam"].dtype == np.uint8
    for _ in range(2):
        assert all(math.isfinite(v) for v in agent.update(buf.sample(8)).values())


def test_trainer_frame_stack_stores_float_stacks_as_uint8(tmp_path: Path) -> None:
    cfg = config(
        env_id=ENV_ID,
        env_kwargs={"float_tactile": True},
        vision_key="segmentation",
        tactile_key="tactile",
        proprio_key="proprio",
        frame_stack=3,
        out=str(tmp_path),
    )
    trainer = Trainer(cfg)
    try:
        assert trainer.env.observation_space["tactile"].shape == (3, 1, S, S)
        tactile = trainer.replay.obs["tactile"]
        assert tactile.dtype == np.uint8 and tactile.shape[1:] == (3, 1, S, S)
        assert trainer.replay.obs["proprio"].shape[1:] == (3, 7)
        last = trainer.train()
        assert last["updates"] > 0 and math.isfinite(last["critic_loss"])
    finally:
        trainer.close()


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"vision_key": "rgb"}, r"vision_key='rgb'.*\['cam', 'depth', 'joints', 'pressure'"),
        ({"tactile_key": "gel", "proprio_key": "qpos"}, r"tactile_key='gel'.*proprio_key='qpos'"),
        ({"tactile_key": "pressure"}, r"'pressure' \(TrainConfig.tactile_key\) must be a Box"),
        ({"tactile_key": "joints", "proprio_key": "depth"}, "images or"),
    ],
)
def test_bad_keys_name_the_env_keys(overrides: dict[str, str], match: str) -> None:
    env = RGBTouchEnv()
    with pytest.raises(ValueError, match=match):
        DrQSACAgent(env.observation_space, env.action_space, config(**overrides))


def _agent_for(space: spaces.Box, **overrides: Any) -> DrQSACAgent:
    obs_space = spaces.Dict(
        {
            "vision": space,
            "touch": spaces.Box(0, 255, (1, S, S), np.uint8),
            "joints": spaces.Box(-1.0, 1.0, (3,), np.float32),
        }
    )
    cfg = config(vision_key="vision", proprio_key="joints", **overrides)
    return DrQSACAgent(obs_space, spaces.Box(-1.0, 1.0, (1,), np.float32), cfg)


@pytest.mark.parametrize(
    ("space", "max_value"),
    [
        (spaces.Box(0, 255, (3, S, S), np.uint8), 255.0),  # RGB -> /255
        (spaces.Box(0, 2, (1, S, S), np.uint8), 2.0),  # labels -> /2 (the paper)
        (spaces.Box(DEPTH_LOW, DEPTH_HIGH, (1, S, S), np.float32), 255.0),  # by its bounds
        (spaces.Box(0.0, 1.0, (2, S, S), np.float32), 255.0),  # [0, 1]: x255 as before
    ],
)
def test_vision_normalisation_follows_the_space(space: spaces.Box, max_value: float) -> None:
    agent = _agent_for(space)
    assert agent.encoder.seg_max_label == max_value
    x = space.sample()
    seen = agent._image_batch(x, "vision")[0].astype(np.float32) / agent.encoder.seg_max_label
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)
    expected = (x - low) / (high - low)
    tol = 0.5 / 255 + 1e-6 if np.issubdtype(space.dtype, np.floating) else 1e-7
    np.testing.assert_allclose(seen, expected, atol=tol, rtol=0)


def test_normalisation_set_by_the_user_wins() -> None:
    space = spaces.Box(0, 255, (3, S, S), np.uint8)
    kwargs = {"num_filters": 8, "seg_max_label": 4.0, "tactile_max_value": 100.0}
    agent = _agent_for(space, encoder_kwargs=kwargs)
    assert (agent.encoder.seg_max_label, agent.encoder.tactile_max_value) == (4.0, 100.0)
    labels_as_tactile = spaces.Dict(
        {
            "cam": space,
            "seg": spaces.Box(0, 2, (1, S, S), np.uint8),
            "joints": spaces.Box(-1.0, 1.0, (3,), np.float32),
        }
    )
    act = spaces.Box(-1.0, 1.0, (1,), np.float32)
    agent = DrQSACAgent(labels_as_tactile, act, config(tactile_key="seg"))
    assert agent.encoder.tactile_max_value == 2.0


def test_depth_is_quantised_by_its_bounds_not_x255() -> None:
    space = spaces.Box(DEPTH_LOW, DEPTH_HIGH, (1, 4, 4), np.float32)
    depth = np.linspace(DEPTH_LOW, DEPTH_HIGH, 16, dtype=np.float32).reshape(1, 4, 4)
    stored = to_uint8_image(depth, uint8_bounds(space))
    assert stored.min() == 0 and stored.max() == 255
    np.testing.assert_allclose(stored.reshape(-1), np.linspace(0, 255, 16), atol=0.5)
    buf = ReplayBuffer(spaces.Dict({"depth": space}), 1, capacity=4)
    buf.start_episode({"depth": depth})
    np.testing.assert_array_equal(buf.obs["depth"][0], stored)
    # Images in [0, 1] (and unbounded float images) keep the historical x255.
    unit = spaces.Box(0.0, 1.0, (1, 4, 4), np.float32)
    assert (
        uint8_bounds(unit) is None and uint8_bounds(spaces.Box(0, 255, (1, 4, 4), np.uint8)) is None
    )
    np.testing.assert_array_equal(
        to_uint8_image(depth / 3, uint8_bounds(unit)), np.rint(depth / 3 * 255)
    )


def test_config_sensors_keys_and_cli() -> None:
    default = TrainConfig()
    assert default.sensors == DEFAULT_SENSORS == ("segmentation", "gel_depth", "proprio")
    assert (default.vision_key, default.tactile_key, default.proprio_key) == (
        "segmentation",
        "tactile",
        "proprio",
    )
    assert default.frame_stack == 1
    assert "sensors" not in default.env_make_kwargs()  # the env's own default set
    args = build_parser().parse_args(
        [
            "--sensors",
            "gel_rgb, wrist_rgb,proprio",
            "--vision-key",
            "wrist_rgb",
            "--frame-stack",
            "3",
        ]
    )
    cfg = config_from_args(args, default)
    assert cfg.sensors == ("gel_rgb", "wrist_rgb", "proprio")
    assert (cfg.vision_key, cfg.frame_stack) == ("wrist_rgb", 3)
    assert cfg.env_make_kwargs()["sensors"] == ("gel_rgb", "wrist_rgb", "proprio")
    removed = dataclasses.replace(cfg, env_kwargs={"sensors": None})
    assert "sensors" not in removed.env_make_kwargs()
    # Checkpoints and JSON: lists come back as tuples; configs older than these fields load.
    data = cfg.to_dict()
    assert TrainConfig.from_dict({**data, "sensors": list(cfg.sensors)}) == cfg
    old = {k: v for k, v in default.to_dict().items() if k not in ("sensors", "vision_key")}
    assert TrainConfig.from_dict(old) == default


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"sensors": ()}, "at least one sensor"),
        ({"sensors": ("proprio", "proprio")}, "more than once"),
        ({"sensors": ("a,b",)}, "commas"),
        ({"sensors": "segmentation"}, "TrainConfig.sensors"),
        ({"vision_key": ""}, "TrainConfig.vision_key=''"),
        ({"tactile_key": "gel rgb"}, "TrainConfig.tactile_key"),
        ({"proprio_key": 3}, "TrainConfig.proprio_key"),
        ({"proprio_key": "tactile"}, "must differ"),
        ({"frame_stack": 0}, "frame_stack"),
    ],
)
def test_bad_sensor_and_key_fields(overrides: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        TrainConfig(**overrides)


def test_cli_rejects_empty_sensor_names(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--sensors", "gel_rgb,,proprio"])
    assert "comma-separated" in capsys.readouterr().err


def test_keys_from_sensors() -> None:
    from tactile_core.sensors import sensor_names

    def box(*shape: int) -> spaces.Box:
        return spaces.Box(0, 255, shape, np.uint8)

    space = spaces.Dict({"tactile": box(1, S, S), "segmentation": box(1, S, S), "proprio": box(7)})
    found = keys_from_sensors(("gel_depth", "segmentation", "proprio", "no_such_sensor"), space)
    assert found == {
        "vision_key": "segmentation",
        "tactile_key": "tactile",
        "proprio_key": "proprio",
    }
    # A role takes the configured key when it is a candidate, else the first candidate.
    assert "wrist_rgb" in sensor_names()
    two_cams = spaces.Dict({**space.spaces, "wrist_rgb": box(3, S, S)})
    names = ("segmentation", "wrist_rgb", "gel_depth", "proprio")
    assert keys_from_sensors(names, two_cams)["vision_key"] == "segmentation"
    prefer = TrainConfig(vision_key="wrist_rgb")
    assert keys_from_sensors(names, two_cams, prefer=prefer)["vision_key"] == "wrist_rgb"
    prefer = TrainConfig(vision_key="absent")
    assert keys_from_sensors(names, two_cams, prefer=prefer)["vision_key"] == "segmentation"
    stacked = spaces.Dict({"tactile": box(3, 1, S, S), "proprio": box(3, 7)})
    found = keys_from_sensors(("gel_depth", "proprio"), stacked, frame_stack=3)
    assert found == {"tactile_key": "tactile", "proprio_key": "proprio"}


@pytest.mark.parametrize(
    ("sensors", "keys"),
    [
        ("gel_depth,segmentation,proprio", ("segmentation", "tactile")),
        ("gel_rgb,wrist_rgb,proprio", ("wrist_rgb", "gel_rgb")),
    ],
)
def test_train_cli_with_sensors_on_the_real_env(
    sensors: str, keys: tuple[str, str], tmp_path: Path
) -> None:
    pytest.importorskip("sapien")
    from tactile_core.sensors import sensor_names

    missing = sorted(set(sensors.split(",")) - set(sensor_names()))
    if missing:
        pytest.skip(f"sensors {missing} are not registered yet")
    out = tmp_path / "run"
    flags = (
        "--preset cpu-tiny --backend sapien --image-size 64 --encoder ef --hidden-dim 32 "
        "--total-steps 10 --random-steps 6 --batch-size 4 --log-every 10 --eval-every 0 "
        "--checkpoint-every 1000 --no-save-replay --no-progress --no-malloc-tuning --device cpu"
    )
    extra = ["--sensors", sensors, "--encoder-kwargs", '{"num_filters": 8}', "--out", str(out)]
    train_main([*flags.split(), *extra])
    saved = load_checkpoint(out / "checkpoint.pt")["config"]
    assert saved["sensors"] == tuple(sensors.split(","))
    assert (saved["vision_key"], saved["tactile_key"], saved["proprio_key"]) == (*keys, "proprio")
    with open(out / "train.csv") as fh:
        row = list(csv.DictReader(fh))[-1]
    assert int(row["updates"]) == 4 and math.isfinite(float(row["critic_loss"]))


def test_tactile_sign_env_is_untouched_by_default_keys() -> None:
    """The default config reads the paper's keys from the paper's layout."""
    env = TactileSignEnv(image_size=S)
    cfg = config(vision_key="segmentation", tactile_key="tactile", proprio_key="proprio")
    agent = DrQSACAgent(env.observation_space, env.action_space, cfg)
    assert agent.image_keys == ("segmentation", "tactile")
    assert (agent.encoder.seg_max_label, agent.encoder.tactile_max_value) == (2.0, 255.0)

"""Tests for the Stable-Baselines3 adapter (skipped when stable-baselines3 is missing)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

pytest.importorskip("stable_baselines3")

from stable_baselines3 import SAC
from stable_baselines3.common.preprocessing import preprocess_obs

from encoders import make_encoder
from encoders.sb3 import VisuoTactileExtractor

SIZE = 64


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _space(seg_high: int = 2, seg_key: str = "segmentation", tac_key: str = "tactile"):
    return spaces.Dict(
        {
            seg_key: spaces.Box(0, seg_high, (1, SIZE, SIZE), np.uint8),
            tac_key: spaces.Box(0, 255, (1, SIZE, SIZE), np.uint8),
            "proprio": spaces.Box(-1.0, 1.0, (7,), np.float32),
        }
    )


class FakeVisuoTactileEnv(gym.Env):
    """Tiny Dict-observation env: random label/tactile images, 7-d proprio, 1-d action."""

    metadata = {"render_modes": []}  # noqa: RUF012

    def __init__(self, episode_length: int = 10) -> None:
        self.observation_space = _space()
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.episode_length = episode_length
        self._t = 0

    def _obs(self) -> dict[str, np.ndarray]:
        rng = self.np_random
        return {
            "segmentation": rng.integers(0, 3, (1, SIZE, SIZE), dtype=np.uint8),
            "tactile": rng.integers(0, 256, (1, SIZE, SIZE), dtype=np.uint8),
            "proprio": rng.uniform(-1, 1, 7).astype(np.float32),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._t = 0
        return self._obs(), {}

    def step(self, action: np.ndarray):
        self._t += 1
        reward = float(-np.abs(action).sum())
        return self._obs(), reward, False, self._t >= self.episode_length, {}


def test_sac_trains_with_csca_extractor() -> None:
    env = FakeVisuoTactileEnv()
    model = SAC(
        "MultiInputPolicy",
        env,
        buffer_size=100,
        learning_starts=10,
        batch_size=8,
        gradient_steps=1,
        policy_kwargs=dict(
            features_extractor_class=VisuoTactileExtractor,
            features_extractor_kwargs=dict(encoder="csca", encoder_kwargs=dict(num_filters=8)),
            net_arch=[32, 32],
        ),
        seed=0,
        device="cpu",
    )
    critic_extractor = model.critic.features_extractor
    assert isinstance(critic_extractor, VisuoTactileExtractor)
    assert critic_extractor.features_dim == 50 + 7
    before = [p.detach().clone() for p in critic_extractor.encoder.parameters()]
    model.learn(total_timesteps=50)
    after = list(critic_extractor.encoder.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(after, before, strict=True))
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (1,) and np.all(np.abs(action) <= 1)


@pytest.mark.parametrize("seg_high", [2, 255])
@pytest.mark.parametrize("normalize_images", [True, False])
def test_extractor_undoes_sb3_scaling(seg_high: int, normalize_images: bool) -> None:
    """Whatever SB3 does to each key, the encoder sees the same values as on raw uint8."""
    space = _space(seg_high)
    torch.manual_seed(0)
    extractor = VisuoTactileExtractor(
        space, encoder="ef", encoder_kwargs=dict(num_filters=8), normalize_images=normalize_images
    )
    rng = np.random.default_rng(0)
    raw = {
        "segmentation": torch.as_tensor(rng.integers(0, 3, (4, 1, SIZE, SIZE), dtype=np.uint8)),
        "tactile": torch.as_tensor(rng.integers(0, 256, (4, 1, SIZE, SIZE), dtype=np.uint8)),
        "proprio": torch.as_tensor(rng.uniform(-1, 1, (4, 7)).astype(np.float32)),
    }
    pre = preprocess_obs(raw, space, normalize_images=normalize_images)
    with torch.no_grad():
        out = extractor(pre)
        expected = extractor.encoder(raw["segmentation"], raw["tactile"])
    assert out.shape == (4, extractor.features_dim) == (4, 57)
    torch.testing.assert_close(out[:, :50], expected)
    torch.testing.assert_close(out[:, 50:], raw["proprio"])


def test_mismatched_normalize_images_is_reported() -> None:
    space = _space()
    extractor = VisuoTactileExtractor(space, encoder="so", normalize_images=True)
    obs = {k: torch.as_tensor(v[None]) for k, v in space.sample().items()}
    obs["tactile"][:] = 200
    with pytest.raises(ValueError, match="normalize_images"):
        extractor(preprocess_obs(obs, space, normalize_images=False))


def test_custom_keys_vector_keys_and_encoder_instance() -> None:
    space = _space(seg_key="seg", tac_key="touch")
    encoder = make_encoder("lf", image_size=SIZE, embed_dim=12, num_filters=8)
    extractor = VisuoTactileExtractor(
        space, encoder=encoder, segmentation_key="seg", tactile_key="touch", vector_keys=[]
    )
    assert extractor.encoder is encoder
    assert extractor.features_dim == 12
    obs = {k: torch.as_tensor(v[None]) for k, v in space.sample().items()}
    with torch.no_grad():
        assert extractor(preprocess_obs(obs, space)).shape == (1, 12)


def test_extractor_infers_frame_stacks() -> None:
    space = spaces.Dict(
        {
            "segmentation": spaces.Box(0, 2, (3, SIZE, SIZE), np.uint8),
            "tactile": spaces.Box(0, 255, (2, SIZE, SIZE), np.uint8),
        }
    )
    extractor = VisuoTactileExtractor(space, encoder="csca", encoder_kwargs=dict(num_filters=8))
    assert (extractor.encoder.seg_channels, extractor.encoder.tactile_channels) == (3, 2)
    assert extractor.features_dim == 50


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"segmentation_key": "rgb"}, "segmentation_key"),
        ({"tactile_key": "touch"}, "tactile_key"),
        ({"vector_keys": ["tactile"]}, "vector_keys"),
        ({"vector_keys": ["missing"]}, "vector_keys"),
        ({"encoder": "nope"}, "valid names"),
        ({"encoder": 3}, "encoder"),
        ({"encoder_kwargs": {"image_size": 128}}, "image_size"),
    ],
)
def test_extractor_bad_args(kwargs: dict, field: str) -> None:
    with pytest.raises((ValueError, TypeError), match=field):
        VisuoTactileExtractor(_space(), **kwargs)


def test_extractor_rejects_bad_spaces() -> None:
    with pytest.raises(ValueError, match="Dict"):
        VisuoTactileExtractor(spaces.Box(0, 1, (3,)))
    channels_last = spaces.Dict(
        {
            "segmentation": spaces.Box(0, 2, (SIZE, SIZE, 1), np.uint8),
            "tactile": spaces.Box(0, 255, (1, SIZE, SIZE), np.uint8),
        }
    )
    with pytest.raises(ValueError, match="channel-first"):
        VisuoTactileExtractor(channels_last)
    mixed = spaces.Dict(
        {
            "segmentation": spaces.Box(0, 2, (1, SIZE, SIZE), np.uint8),
            "tactile": spaces.Box(0, 255, (1, 84, 84), np.uint8),
        }
    )
    with pytest.raises(ValueError, match="same image size"):
        VisuoTactileExtractor(mixed)


def _rgb_depth_space(stack: int = 0) -> spaces.Dict:
    def lead(*shape: int) -> tuple[int, ...]:
        return (stack, *shape) if stack else shape

    return spaces.Dict(
        {
            "rgb": spaces.Box(0, 255, lead(3, SIZE, SIZE), np.uint8),
            "gel": spaces.Box(0, 255, lead(3, SIZE, SIZE), np.uint8),
            "depth": spaces.Box(0.01, 3.0, lead(1, SIZE, SIZE), np.float32),
            "seg": spaces.Box(0, 2, lead(1, SIZE, SIZE), np.uint8),
            "proprio": spaces.Box(-1.0, 1.0, lead(7), np.float32),
        }
    )


def _batch(space: spaces.Dict, n: int = 3) -> dict[str, torch.Tensor]:
    space.seed(0)
    return {k: torch.as_tensor(np.stack([s.sample() for _ in range(n)])) for k, s in space.items()}


@pytest.mark.parametrize("normalize_images", [True, False])
@pytest.mark.parametrize(
    ("vision", "tactile", "seg_max_label"),
    [("rgb", "gel", 255.0), ("seg", "gel", 2.0), ("depth", "gel", 1.0), ("rgb", "depth", 255.0)],
)
def test_extractor_normalises_each_image_by_its_space(
    vision: str, tactile: str, seg_max_label: float, normalize_images: bool
) -> None:
    """RGB /255, labels /2, depth in metres by its bounds: the encoder sees [0, 1] images."""
    space = _rgb_depth_space()
    torch.manual_seed(0)
    extractor = VisuoTactileExtractor(
        space,
        encoder="lf",
        encoder_kwargs=dict(num_filters=8),
        segmentation_key=vision,
        tactile_key=tactile,
        vector_keys=["proprio"],
        normalize_images=normalize_images,
    )
    enc = extractor.encoder
    assert enc.seg_max_label == seg_max_label
    assert (enc.seg_channels, enc.tactile_channels) == (
        space[vision].shape[0],
        space[tactile].shape[0],
    )
    raw = _batch(space)

    def unit(key: str) -> torch.Tensor:  # the image mapped onto [0, 1] by its space
        s = space[key]
        low, high = float(s.low.min()), float(s.high.max())
        return (raw[key].float() - low) / (high - low)

    with torch.no_grad():
        out = extractor(preprocess_obs(raw, space, normalize_images=normalize_images))
        # The encoder's own input scaling: vision / seg_max_label, integer tactile / 255.
        expected = enc(unit(vision) * enc.seg_max_label, unit(tactile))
    torch.testing.assert_close(out[:, : enc.out_dim], expected)


def test_extractor_frame_stacks_and_sac() -> None:
    space = _rgb_depth_space(stack=2)
    torch.manual_seed(0)
    kwargs = dict(segmentation_key="rgb", tactile_key="depth", vector_keys=["proprio"])
    extractor = VisuoTactileExtractor(
        space, encoder="ef", encoder_kwargs=dict(num_filters=8), **kwargs
    )
    enc = extractor.encoder
    assert (enc.seg_channels, enc.tactile_channels, enc.seg_max_label) == (6, 2, 255.0)
    assert extractor.features_dim == enc.out_dim + 2 * 7
    raw = _batch(space)
    with torch.no_grad():
        out = extractor(preprocess_obs(raw, space))
        depth = (raw["depth"].flatten(1, 2) - 0.01) / (3.0 - 0.01)
        expected = enc(raw["rgb"].reshape(3, 6, SIZE, SIZE), depth)
    torch.testing.assert_close(out[:, : enc.out_dim], expected)
    torch.testing.assert_close(out[:, enc.out_dim :], raw["proprio"].flatten(1))

    # SB3 end to end on gymnasium's FrameStackObservation.
    env = gym.wrappers.FrameStackObservation(FakeVisuoTactileEnv(), 2)
    model = SAC(
        "MultiInputPolicy",
        env,
        buffer_size=50,
        learning_starts=8,
        batch_size=4,
        policy_kwargs=dict(
            features_extractor_class=VisuoTactileExtractor,
            features_extractor_kwargs=dict(encoder="ef", encoder_kwargs=dict(num_filters=8)),
            net_arch=[16],
        ),
        seed=0,
        device="cpu",
    )
    assert model.critic.features_extractor.encoder.seg_channels == 2
    model.learn(total_timesteps=12)
    obs, _ = env.reset(seed=0)
    assert model.predict(obs, deterministic=True)[0].shape == (1,)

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

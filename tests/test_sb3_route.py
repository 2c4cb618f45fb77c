"""The Stable-Baselines3 route (``tactile_core.envs.wrappers.SB3ImageObservation``) and what the
package installs.

The mapping tests run on spaces alone; the SB3 tests on the real env (PyBullet, 64 px): SB3's
``check_env`` must give no warning and ``SAC("MultiInputPolicy")`` must give every image a
NatureCNN.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from tactile_core.envs.wrappers import ImageMapping, SB3ImageObservation, image_keys_of

SIZE = 64
REPO = Path(__file__).resolve().parents[1]


def _sensor_like_space(stack: int = 0) -> spaces.Dict:
    """The spaces of the library's sensors (the shapes, dtypes and bounds they declare)."""

    def lead(*shape: int) -> tuple[int, ...]:
        return (stack, *shape) if stack else shape

    return spaces.Dict(
        {
            "segmentation": spaces.Box(0, 2, lead(1, SIZE, SIZE), np.uint8),
            "tactile": spaces.Box(0.0, 1.0, lead(1, SIZE, SIZE), np.float32),
            "gel_rgb": spaces.Box(0, 255, lead(3, SIZE, SIZE), np.uint8),
            "scene_depth": spaces.Box(0.01, 3.0, lead(1, SIZE, SIZE), np.float32),
            "pad_pressure": spaces.Box(-5e4, 3.2e7, lead(2, 16, 8, 3), np.float32),
            "pad_force": spaces.Box(0.0, 200.0, lead(2), np.float32),
            "proprio": spaces.Box(-10.0, 10.0, lead(7), np.float32),
        }
    )


class SpaceEnv(gym.Env):
    """An env that only has spaces: observations are samples of its observation space."""

    metadata = {"render_modes": []}  # noqa: RUF012

    def __init__(self, space: spaces.Space[Any]) -> None:
        self.observation_space = space
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.observation_space.seed(seed)
        return self.observation_space.sample(), {}

    def step(self, action: np.ndarray):
        return self.observation_space.sample(), 0.0, False, False, {}


# -- the mapping, on spaces ------------------------------------------------------------------
def test_image_keys_are_read_from_the_space() -> None:
    space = _sensor_like_space()
    assert set(image_keys_of(space)) == {"segmentation", "tactile", "gel_rgb", "scene_depth"}
    stacked = _sensor_like_space(stack=3)  # gymnasium's FrameStackObservation layout
    assert set(image_keys_of(stacked)) == {"segmentation", "tactile", "gel_rgb", "scene_depth"}


def test_each_image_is_mapped_onto_uint8_by_its_space() -> None:
    env = SB3ImageObservation(SpaceEnv(_sensor_like_space()))
    out = env.observation_space
    for key in ("segmentation", "tactile", "gel_rgb", "scene_depth"):
        assert out[key] == spaces.Box(0, 255, (out[key].shape[0], SIZE, SIZE), np.uint8), key
    # Vectors: float32, same bounds, flattened to 1-D.
    assert out["pad_pressure"].shape == (2 * 16 * 8 * 3,)
    assert out["pad_pressure"].dtype == np.float32
    assert float(out["pad_pressure"].high.max()) == pytest.approx(3.2e7)
    assert out["proprio"] == spaces.Box(-10.0, 10.0, (7,), np.float32)
    assert env.vector_keys == ("pad_force", "pad_pressure", "proprio")

    obs = {
        "segmentation": np.array([0, 1, 2, 1], np.uint8)
        .repeat(SIZE * SIZE // 4)
        .reshape(1, SIZE, SIZE),
        "tactile": np.linspace(0.0, 1.0, SIZE * SIZE, dtype=np.float32).reshape(1, SIZE, SIZE),
        "gel_rgb": np.arange(3 * SIZE * SIZE, dtype=np.int64)
        .reshape(3, SIZE, SIZE)
        .astype(np.uint8),
        "scene_depth": np.full((1, SIZE, SIZE), 0.01, np.float32),
        "pad_pressure": np.ones((2, 16, 8, 3), np.float32),
        "pad_force": np.array([1.0, 2.0], np.float32),
        "proprio": np.zeros(7, np.float32),
    }
    obs["scene_depth"][0, 0, :2] = (3.0, 2.0)
    mapped = env.observation(obs)
    assert out.contains(mapped)
    # Labels stay distinct and exact: 0, 1, 2 -> 0, 127, 254.
    np.testing.assert_array_equal(mapped["segmentation"], obs["segmentation"] * 127)
    # Float images by their bounds: [0, 1] -> round(x * 255); depth (x - 0.01) / 2.99 * 255.
    np.testing.assert_array_equal(mapped["tactile"], np.rint(obs["tactile"] * 255.0))
    assert mapped["tactile"].min() == 0 and mapped["tactile"].max() == 255
    assert tuple(mapped["scene_depth"][0, 0, :3]) == (255, 170, 0)  # 1.99 / 2.99 * 255
    np.testing.assert_array_equal(mapped["gel_rgb"], obs["gel_rgb"])  # already an SB3 image
    assert mapped["pad_pressure"].shape == (768,)


def test_frame_stacks_fold_into_channels() -> None:
    env = SB3ImageObservation(SpaceEnv(_sensor_like_space(stack=2)))
    assert env.observation_space["segmentation"].shape == (2, SIZE, SIZE)
    assert env.observation_space["gel_rgb"].shape == (6, SIZE, SIZE)
    assert env.observation_space["proprio"].shape == (14,)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    raw = env.env.observation_space.sample()
    np.testing.assert_array_equal(
        env.observation(raw)["gel_rgb"], raw["gel_rgb"].reshape(6, SIZE, SIZE)
    )


def test_image_keys_override_and_keep_shapes() -> None:
    env = SB3ImageObservation(
        SpaceEnv(_sensor_like_space()), image_keys=("segmentation",), flatten_vectors=False
    )
    assert tuple(env.image_mappings) == ("segmentation",)
    # Not an image any more: a float32 vector key, shape kept.
    assert env.observation_space["tactile"] == spaces.Box(0.0, 1.0, (1, SIZE, SIZE), np.float32)
    assert env.observation_space["pad_pressure"].shape == (2, 16, 8, 3)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"image_keys": "tactile"}, "sequence of keys"),
        ({"image_keys": ("rgb",)}, "'rgb' is not an observation key; keys: gel_rgb"),
        ({"image_keys": ("proprio",)}, "'proprio' must be a channel-first image"),
        ({"image_keys": ("tactile", "tactile")}, "repeated"),
        ({"flatten_vectors": 1}, "flatten_vectors must be a bool"),
    ],
)
def test_bad_arguments_are_refused_naming_the_field(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        SB3ImageObservation(SpaceEnv(_sensor_like_space()), **kwargs)


def test_unmappable_spaces_are_refused() -> None:
    unbounded = spaces.Dict({"depth": spaces.Box(0.0, np.inf, (1, SIZE, SIZE), np.float32)})
    with pytest.raises(ValueError, match=r"image 'depth': bounds \[0.0, inf\]"):
        SB3ImageObservation(SpaceEnv(unbounded))
    with pytest.raises(ValueError, match="needs a Dict observation space"):
        SB3ImageObservation(SpaceEnv(spaces.Box(0, 255, (1, SIZE, SIZE), np.uint8)))
    with pytest.raises(ValueError, match=r"ImageMapping.scale must be > 0"):
        ImageMapping("x", 0.0, 0.0, False, (1, SIZE, SIZE))
    with pytest.raises(ValueError, match=r"ImageMapping.shape must be 3 positive ints"):
        ImageMapping("x", 0.0, 1.0, True, (SIZE, SIZE))  # type: ignore[arg-type]


# -- Stable-Baselines3 on the real env -------------------------------------------------------
def _make(sensors: tuple[str, ...] | None = None) -> gym.Env:
    pytest.importorskip("pybullet")
    import tactile_core  # noqa: F401  (registers TactileGrasp-v0)

    kwargs = {} if sensors is None else {"sensors": sensors}
    return gym.make("TactileGrasp-v0", backend="pybullet", image_size=SIZE, seed=0, **kwargs)


ALL = ("every registered sensor",)  # resolved in the test, after plug-ins have registered


@pytest.mark.parametrize(
    "sensors",
    [None, ("gel_rgb", "wrist_rgb", "proprio"), ALL],
    ids=["default", "rgb", "all"],
)
def test_check_env_gives_no_warning(sensors: tuple[str, ...] | None) -> None:
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env

    if sensors == ALL:
        from tactile_core.sensors.base import sensor_names_with_distinct_keys

        sensors = tuple(sensor_names_with_distinct_keys())
    env = SB3ImageObservation(_make(sensors))
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env)
    finally:
        env.close()
    messages = [f"{w.category.__name__}: {w.message}" for w in caught]
    assert not messages, "\n".join(messages)


@pytest.mark.usefixtures("one_torch_thread")
def test_sac_multi_input_policy_gets_a_cnn_per_image(capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import SAC
    from stable_baselines3.common.torch_layers import CombinedExtractor, NatureCNN
    from torch import nn

    def n_params(model: Any) -> int:  # actor, critic and target critic
        return sum(p.numel() for p in model.policy.parameters())

    raw = _make()
    env = SB3ImageObservation(raw)
    try:
        plain = SAC("MultiInputPolicy", raw, buffer_size=100, device="cpu", seed=0)
        # The problem this route fixes: unwrapped, both images are flattened into the MLP.
        assert all(
            isinstance(m, nn.Flatten) for m in plain.actor.features_extractor.extractors.values()
        )
        model = SAC(
            "MultiInputPolicy",
            env,
            buffer_size=100,
            batch_size=16,
            learning_starts=10,
            device="cpu",
            seed=0,
        )
        for name in ("actor", "critic", "critic_target"):
            extractor = getattr(model, name).features_extractor
            assert isinstance(extractor, CombinedExtractor), name
            assert set(extractor.extractors) == {"segmentation", "tactile", "proprio"}
            assert isinstance(extractor.extractors["segmentation"], NatureCNN), name
            assert isinstance(extractor.extractors["tactile"], NatureCNN), name
            assert isinstance(extractor.extractors["proprio"], nn.Flatten), name
        wrapped_n, plain_n = n_params(model), n_params(plain)
        with capsys.disabled():
            print(f"\nSAC MultiInputPolicy at {SIZE} px: {wrapped_n:,} parameters wrapped, "
                  f"{plain_n:,} unwrapped")  # fmt: skip
        assert plain_n > 10_000_000
        assert wrapped_n < plain_n / 3  # 3.0 M against 10.8 M

        cnn = model.critic.features_extractor.extractors["tactile"]
        before = [p.detach().clone() for p in cnn.parameters()]
        model.learn(total_timesteps=50)
        assert model.num_timesteps == 50
        assert any(
            not np.array_equal(a.detach(), b) for a, b in zip(cnn.parameters(), before, strict=True)
        )
        obs, _ = env.reset(seed=1)
        action, _ = model.predict(obs, deterministic=True)
        assert env.action_space.contains(action)
    finally:
        env.close()


# -- what the package installs ---------------------------------------------------------------
def test_package_data_is_the_runtime_assets_only(tmp_path: Path) -> None:
    """setuptools' ``build_py`` (the step a wheel's files come from) on a copy of the tree:
    the robot and tetmesh assets are installed, benchmark results are not."""
    src = tmp_path / "src"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in ("tactile_core", "backends", "encoders", "agents", "benchmarks"):
        shutil.copytree(REPO / name, src / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / name, src / name)
    out = tmp_path / "lib"
    setup = "import setuptools; setuptools.setup()"
    subprocess.run(
        [sys.executable, "-c", setup, "-q", "build_py", "-d", str(out)],
        cwd=src, check=True, capture_output=True,
    )  # fmt: skip
    installed = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    assets = {
        p.relative_to(src).as_posix()
        for p in (src / "tactile_core" / "assets").rglob("*")
        if p.is_file()
    }
    assert assets and assets <= installed, sorted(assets - installed)
    assert "tactile_core/assets/robots/panda/LICENSE.txt" in installed
    assert not [p for p in installed if p.startswith("benchmarks/results")]
    tables = {f"backends/{b}/stiffness_calibration.json" for b in ("pybullet", "sapien", "mujoco")}
    assert tables <= installed, sorted(tables - installed)
    data = sorted(p for p in installed if not p.endswith(".py") and p not in assets | tables)
    assert not data, data

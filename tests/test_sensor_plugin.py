"""A sensor defined outside the library's packages (tests/plugins/touch_mask_sensor.py, under
40 lines) is registered, observed in the env on both engines, and trained on."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import tactile_core as tc
from tactile_core.sensors import SENSORS

PLUGIN_DIR = Path(__file__).parent / "plugins"
PLUGIN_FILE = PLUGIN_DIR / "touch_mask_sensor.py"


@pytest.fixture(scope="module")
def plugin():
    sys.path.insert(0, str(PLUGIN_DIR))
    try:
        module = importlib.import_module("touch_mask_sensor")
        yield module
    finally:
        sys.path.remove(str(PLUGIN_DIR))


def test_plugin_is_small_and_outside_the_packages(plugin) -> None:
    assert len(PLUGIN_FILE.read_text().splitlines()) <= 40
    assert "touch_mask" in SENSORS
    assert not PLUGIN_FILE.resolve().is_relative_to(Path(tc.__file__).resolve().parent)


@pytest.mark.parametrize("backend", ["pybullet", "sapien"])
def test_plugin_sensor_works_in_the_env(plugin, backend: str) -> None:
    env = gym.make(
        tc.ENV_ID,
        backend=backend,
        sensors=("touch_mask", "gel_depth", "proprio"),
        image_size=64,
        seed=0,
    )
    assert env.observation_space["touch"].shape == (1, 64, 64)
    policy = tc.ScriptedGraspPolicy()
    obs, _ = env.reset(seed=0)
    touched = []
    for _ in range(20):
        obs, *_ = env.step(policy(obs))
        assert env.observation_space["touch"].contains(obs["touch"])
        touched.append(int(np.count_nonzero(obs["touch"])))
        # the mask is the depth image thresholded, from the same geometry
        expected = (obs["tactile"][0] >= 0.1).astype(np.uint8) * 255
        np.testing.assert_array_equal(obs["touch"][0], expected)
    env.close()
    assert touched[0] == 0 and touched[-1] > 50


def test_agent_trains_on_the_plugin_sensor(plugin, tmp_path: Path) -> None:
    """The plugin's image is the agent's tactile input: a few real updates run on it."""
    import csv
    import math

    import torch
    from test_agent_drq import tiny_config

    from agents import Trainer

    cfg = tiny_config(
        tmp_path / "run",
        env_id=tc.ENV_ID,
        env_module="tactile_core",
        env_kwargs={"backend": "sapien"},
        sensors=("segmentation", "touch_mask", "proprio"),
        tactile_key="touch",
        encoder_kwargs={"num_filters": 8},
        total_steps=20,
        random_steps=12,
        batch_size=4,
        log_every=4,
        checkpoint_every=1000,
    )
    torch.set_num_threads(1)
    trainer = Trainer(cfg)
    assert trainer.agent.image_keys == ("segmentation", "touch")
    before = [p.detach().clone() for p in trainer.agent.encoder.parameters()]
    trainer.train()
    with open(tmp_path / "run" / "train.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert int(rows[-1]["updates"]) >= 8
    assert all(math.isfinite(float(r["critic_loss"])) for r in rows if int(r["updates"]) > 0)
    after = list(trainer.agent.encoder.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(after, before, strict=True))

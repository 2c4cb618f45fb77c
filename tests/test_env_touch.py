"""The default ``tactile`` image in real episodes (issue #15, no standoff in touch): it reads
nothing without force, touch as soon as a pad carries force, a flat face's mean in proportion
to the pad force, and the top of the range under a firm press; on both engines."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import tactile_core as tc
from tactile_core.envs.grasp_env import TactileGraspEnv
from tactile_core.sensors import GelRGBSpec, default_sensors
from tactile_core.task import contact_fraction

FULL_SCALE_N = 10.0  # GelDepthSpec.full_scale_force_n


def episode(backend: str, policy: object) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """(left and right pad images, pad forces N, the reward's P) at every step of a box grasp."""
    env = gym.make(
        tc.ENV_ID,
        backend=backend,
        object="box",
        sensors=("gel_depth", "pad_force", "proprio"),
        image_size=64,
    )
    obs, _ = env.reset(seed=3)
    frames, done = [], False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))  # type: ignore[operator]
        pads = np.stack(np.split(obs["tactile"][0], 2, axis=1))
        frames.append((pads, obs["pad_force"], info["contact_fraction"]))
        done = terminated or truncated or len(frames) >= 30
    env.close()
    return frames


@pytest.mark.parametrize("backend", ["pybullet", "sapien"])
def test_the_default_touch_reads_force_from_first_contact(backend: str) -> None:
    frames = episode(backend, tc.ScriptedGraspPolicy())
    touched = [f > 0.0 for _, f, _ in frames]
    for (pads, forces, frac), touch in zip(frames, touched, strict=True):
        for image, force, on in zip(pads, forces, touch, strict=True):
            if not on:
                assert image.max() == 0.0  # no force, no touch: nothing near the pad reads
                continue
            assert image.max() > 0.0  # first contact reads as contact
            if image.max() < 1.0:  # unclipped: the gel carries exactly the pad force
                assert image.mean() == pytest.approx(force / FULL_SCALE_N, abs=2e-3)
        # The reward's P is read from the same (default) image.
        assert frac == pytest.approx(contact_fraction(np.hstack(list(pads))))
    held = [f.min() for _, f, _ in frames if f.min() > 3.0]
    assert held, "the baseline never pressed the box past 3 N"
    assert max(frac for *_, frac in frames) > 0.5  # a flat face past 30% of full scale


@pytest.mark.parametrize("backend", ["pybullet", "sapien"])
def test_a_firm_press_reaches_the_top_of_the_range(backend: str) -> None:
    frames = episode(backend, tc.ConstantPolicy(1.0))
    firm = [pads for pads, forces, _ in frames if forces.min() >= FULL_SCALE_N]
    assert firm, "the crush never reached full scale"
    assert all(np.median(pads) == 1.0 for pads in firm)


def test_gel_model_proximity_gives_the_papers_image_and_reward() -> None:
    env = TactileGraspEnv(backend="sapien", sensors=default_sensors(gel_model="proximity"))
    assert env.sensors.contact_sensor.spec.gel_model == "proximity"
    assert env.sensors.contact_sensor is env.sensors.sensors[1]  # observed and rewarded alike
    assert tc.ScriptedGraspPolicy.for_env(env).threshold == 0.3
    env.close()
    # The reward reads the gel model of the observed gel-pad sensor, here not a gel_depth one.
    env = TactileGraspEnv(backend="sapien", sensors=(GelRGBSpec(gel_model="proximity"),))
    assert env.sensors.contact_sensor.spec.gel_model == "proximity"
    env.close()
    with pytest.raises(ValueError, match="gel_model"):
        default_sensors(gel_model="gelsight")  # type: ignore[arg-type]

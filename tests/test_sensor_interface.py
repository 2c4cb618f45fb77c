"""The sensor interface: registry, specs, env composition and bad input (engine-free where it
can be, real engines where the env is involved)."""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pytest

import tactile_core as tc
from tactile_core.sensors import (
    SENSORS,
    CameraSensorSpec,
    GelDepthSpec,
    PadForceSpec,
    SegmentationSpec,
    SensorBase,
    SensorSpec,
    register_sensor,
    sensor_names,
)


def make(**kwargs) -> gym.Env:
    kwargs.setdefault("image_size", 64)
    kwargs.setdefault("backend", "sapien")
    return gym.make(tc.ENV_ID, **kwargs)


def test_unknown_sensor_name_lists_the_valid_ones() -> None:
    with pytest.raises(ValueError, match=r"unknown sensor 'gelsight'; valid names: .*gel_depth"):
        make(sensors=("gelsight", "proprio"))


def test_link_the_robot_lacks_names_the_link_and_the_robot() -> None:
    spec = SegmentationSpec(key="cam", attach_to="link:wrist_3")
    with pytest.raises(ValueError, match=r"link 'wrist_3'.*robot 'floating_2f85'.*palm"):
        make(sensors=(spec, "gel_depth", "proprio"))


def test_two_sensors_with_one_key_are_refused() -> None:
    with pytest.raises(ValueError, match=r"two sensors share the observation key 'tactile'"):
        make(sensors=("gel_depth", GelDepthSpec(gel_depth_m=0.004), "proprio"))


def test_attachment_a_sensor_does_not_accept_is_refused() -> None:
    with pytest.raises(ValueError, match=r"attach_to='link:palm' is not accepted by PadForce"):
        make(sensors=(PadForceSpec(attach_to="link:palm"), "gel_depth"))
    with pytest.raises(ValueError, match=r"GelDepthSpec.attach_to must be one of pads"):
        GelDepthSpec(attach_to="world")


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"key": ""}, "key must be a non-empty identifier"),
        ({"key": "has space"}, "key must be a non-empty identifier"),
        ({"attach_to": "elbow"}, "attach_to must be one of"),
        ({"attach_to": "link:"}, "attach_to must be one of"),
    ],
)
def test_spec_base_validates_key_and_attachment(kwargs: dict, pattern: str) -> None:
    with pytest.raises(ValueError, match=pattern):
        CameraSensorSpec(**kwargs)


def test_sensors_entries_of_the_wrong_type_are_refused() -> None:
    with pytest.raises(ValueError, match="registered names or SensorSpec instances, got 3"):
        make(sensors=("proprio", 3))
    with pytest.raises(ValueError, match="at least one sensor"):
        make(sensors=())


def test_default_only_arguments_conflict_with_an_explicit_sensor_tuple() -> None:
    with pytest.raises(ValueError, match="tactile_dtype= was replaced by sensors= alone"):
        make(sensors=("gel_depth",), tactile_dtype="uint8")


def test_registry_refuses_classes_that_are_not_sensors() -> None:
    with pytest.raises(ValueError, match="needs a spec_type class attribute"):
        register_sensor("not_a_sensor")(int)

    @dataclass(frozen=True)
    class OtherSpec(SensorSpec):
        key: str = "other"

    class Other(SensorBase):
        spec_type = OtherSpec

    with pytest.raises(ValueError, match="spec must be a OtherSpec"):
        register_sensor("other", spec=GelDepthSpec())(Other)
    assert "other" not in SENSORS
    with pytest.raises(ValueError, match="'gel_depth' is already registered"):
        register_sensor("gel_depth")(Other)


def test_env_observes_only_the_requested_sensors_and_the_reward_still_reads_the_pads() -> None:
    """Without gel_depth observed, the contact term of the reward is still paid."""
    env = make(sensors=("pad_force", "proprio"), seed=0)
    assert set(env.observation_space.spaces) == {"pad_force", "proprio"}
    full = make(seed=0)
    obs, _ = env.reset(seed=0)
    full_obs, _ = full.reset(seed=0)
    rewards, full_rewards = [], []
    for _ in range(25):
        obs, r, terminated, *_ = env.step(np.array([0.4], np.float32))
        full_obs, fr, full_terminated, *_ = full.step(np.array([0.4], np.float32))
        rewards.append(r)
        full_rewards.append(fr)
        assert terminated == full_terminated
        if terminated:
            break
    assert set(obs) == {"pad_force", "proprio"}
    assert rewards == full_rewards and max(rewards) > 0.0
    assert obs["pad_force"].max() > 0.5  # the closing jaws press on the object
    np.testing.assert_array_equal(obs["proprio"], full_obs["proprio"])
    env.close()
    full.close()


def test_sensor_names_include_the_paper_defaults() -> None:
    assert {"gel_depth", "segmentation", "proprio", "pad_force"} <= set(sensor_names())


def test_agents_default_sensor_tuple_is_the_envs() -> None:
    """agents stays importable without tactile_core, so it keeps its own copy: kept equal."""
    from agents.config import DEFAULT_SENSORS as AGENT_DEFAULT
    from tactile_core.envs.observation import DEFAULT_SENSORS

    assert AGENT_DEFAULT == DEFAULT_SENSORS

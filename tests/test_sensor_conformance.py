"""One sensor conformance suite, written once, run over every registered sensor x backend.

Every registered sensor is switched on together in one env per backend; whole episodes run with
the scripted, the always-close and the always-open policy, and every observation of every
sensor is checked: shape, dtype, inside its space, no NaN. A second run with the same seed must
give the same observations. It uses only the public sensor interface, so a new sensor registered
before collection is checked without any change here.
"""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np
import pytest

import tactile_core as tc
from tactile_core.sensors import resolve_spec
from tactile_core.sensors.base import sensor_names_with_distinct_keys

IMAGE_SIZE = 64
SEED = 11
POLICIES: dict[str, Callable[[], Callable]] = {
    "scripted": tc.ScriptedGraspPolicy,
    "always_close": lambda: tc.ConstantPolicy(1.0),
    "always_open": lambda: tc.ConstantPolicy(-1.0),
}


def run(backend: str, policy_name: str) -> list[dict[str, np.ndarray]]:
    env = gym.make(
        tc.ENV_ID,
        backend=backend,
        sensors=sensor_names_with_distinct_keys(),
        image_size=IMAGE_SIZE,
        seed=SEED,
    )
    policy = POLICIES[policy_name]()
    obs, _ = env.reset(seed=SEED)
    frames = [obs]
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        frames.append(obs)
        done = terminated or truncated
    env.close()
    return frames


@pytest.fixture(scope="module", params=tc.backend_names())
def episodes(request: pytest.FixtureRequest) -> tuple[str, gym.spaces.Dict, dict]:
    backend = request.param
    env = gym.make(
        tc.ENV_ID, backend=backend, sensors=sensor_names_with_distinct_keys(), image_size=IMAGE_SIZE
    )
    space = env.observation_space
    env.close()
    runs = {p: run(backend, p) for p in POLICIES}
    runs["scripted_again"] = run(backend, "scripted")
    return backend, space, runs


@pytest.mark.parametrize("sensor", sensor_names_with_distinct_keys())
def test_sensor_observations_stay_in_their_space(sensor: str, episodes) -> None:
    backend, space, runs = episodes
    key = resolve_spec(sensor).key
    box = space[key]
    assert box.shape is not None and box.dtype is not None
    for policy, frames in runs.items():
        assert len(frames) > 1, f"{policy}: the episode ended at reset"
        for step, obs in enumerate(frames):
            value = obs[key]
            where = f"{sensor} on {backend}, {policy} policy, step {step}"
            assert isinstance(value, np.ndarray), where
            assert value.shape == box.shape, f"{where}: shape {value.shape} != {box.shape}"
            assert value.dtype == box.dtype, f"{where}: dtype {value.dtype} != {box.dtype}"
            if np.issubdtype(value.dtype, np.floating):
                assert np.isfinite(value).all(), f"{where}: NaN or inf"
            assert box.contains(value), f"{where}: outside its space"


@pytest.mark.parametrize("sensor", sensor_names_with_distinct_keys())
def test_sensor_is_deterministic_under_a_seed(sensor: str, episodes) -> None:
    backend, _, runs = episodes
    key = resolve_spec(sensor).key
    again = runs["scripted_again"]
    first = runs["scripted"]
    assert len(again) == len(first)
    for step, (a, b) in enumerate(zip(first, again, strict=True)):
        assert np.array_equal(a[key], b[key]), f"{sensor} on {backend} differs at step {step}"


@pytest.mark.parametrize("sensor", sensor_names_with_distinct_keys())
def test_sensor_reads_something_in_a_grasp(sensor: str, episodes) -> None:
    """Over a scripted grasp the reading changes: a sensor stuck at one value fails."""
    backend, _, runs = episodes
    key = resolve_spec(sensor).key
    frames = runs["scripted"]
    assert any(not np.array_equal(frames[0][key], f[key]) for f in frames[1:]), (
        f"{sensor} on {backend} never changes over a scripted grasp"
    )

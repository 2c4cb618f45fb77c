"""Sensor checks: whole episodes in the env on a real backend (scripted, always-close,
always-open, and the scripted one again), every observation of the sensor checked.

Episodes are recorded once (:func:`record_sensor_episodes`, any number of sensors with
distinct keys in one env) and every check reads the recording, so a suite over many sensors
pays for the episodes once per backend.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from tactile_core.envs.policies import ConstantPolicy, ScriptedGraspPolicy
from tactile_core.sensors import SensorSpec, resolve_spec
from tactile_core.testing.common import ConformanceError, expect

ENV_ID = "TactileGrasp-v0"  # registered by importing tactile_core, which imports this package
POLICIES: tuple[str, ...] = ("scripted", "always_close", "always_open")
"""The episodes recorded: the baseline grasp, a crush and no contact at all."""
_AGAIN = "scripted_again"
POLICY_INPUTS: tuple[tuple[str, str], ...] = (("tactile", "gel_depth"), ("proprio", "proprio"))
"""(key, sensor) the scripted policy reads; added to a recording whose sensors lack the key."""


def _policy(name: str, env: gym.Env) -> Callable[[Any], Any]:
    if name == "scripted":
        return ScriptedGraspPolicy.for_env(env)
    return ConstantPolicy(1.0 if name == "always_close" else -1.0)


@dataclass(frozen=True)
class SensorEpisodes:
    """Observations of recorded episodes: ``runs[policy]`` lists one dict per env step."""

    backend: str
    space: gym.spaces.Dict
    runs: Mapping[str, tuple[dict[str, np.ndarray], ...]]


def record_sensor_episodes(
    sensors: Sequence[str | SensorSpec],
    backend: str,
    *,
    image_size: int = 64,
    seed: int = 11,
) -> SensorEpisodes:
    """Run the :data:`POLICIES` episodes and the scripted one again (same seed) with
    ``sensors`` on in one env on ``backend`` (plus the :data:`POLICY_INPUTS` the scripted
    policy needs, where no sensor given has their key)."""
    keys = {resolve_spec(s).key for s in sensors}
    extra = tuple(name for key, name in POLICY_INPUTS if key not in keys)
    kwargs: dict[str, Any] = dict(
        backend=backend, sensors=(*sensors, *extra), image_size=image_size, seed=seed
    )
    runs: dict[str, tuple[dict[str, np.ndarray], ...]] = {}
    space = None
    for name in (*POLICIES, _AGAIN):
        env = gym.make(ENV_ID, **kwargs)
        try:
            space = env.observation_space
            policy = _policy("scripted" if name == _AGAIN else name, env)
            obs, _ = env.reset(seed=seed)
            frames = [obs]
            done = False
            while not done:
                obs, _, terminated, truncated, _ = env.step(policy(obs))
                frames.append(obs)
                done = terminated or truncated
        finally:
            env.close()
        runs[name] = tuple(frames)
    assert isinstance(space, gym.spaces.Dict)
    return SensorEpisodes(backend=backend, space=space, runs=runs)


def _key(sensor: str | SensorSpec) -> str:
    return resolve_spec(sensor).key


def observations_in_space(episodes: SensorEpisodes, sensor: str | SensorSpec) -> None:
    """Every observation, every step, every policy: an ndarray of the space's shape and dtype,
    finite, inside the space."""
    key = _key(sensor)
    box = episodes.space[key]
    expect(box.shape is not None and box.dtype is not None, "space", box, "a shape and dtype")
    for policy, frames in episodes.runs.items():
        expect(len(frames) > 1, f"{policy} episode length", len(frames), "> 1 (it ended at reset)")
        for step, obs in enumerate(frames):
            value, where = obs[key], f"{policy} policy, step {step}"
            expect(isinstance(value, np.ndarray), f"{where}: type", type(value).__name__, "ndarray")
            expect(value.shape == box.shape, f"{where}: shape", value.shape, str(box.shape))
            expect(value.dtype == box.dtype, f"{where}: dtype", value.dtype, str(box.dtype))
            if np.issubdtype(value.dtype, np.floating):
                bad = int((~np.isfinite(value)).sum())
                expect(bad == 0, f"{where}: non-finite entries", bad, "0")
            expect(box.contains(value), f"{where}: inside {box}", "outside", "inside")


def deterministic_under_seed(episodes: SensorEpisodes, sensor: str | SensorSpec) -> None:
    """The scripted episode run twice with one seed gives identical observations."""
    key = _key(sensor)
    first, again = episodes.runs["scripted"], episodes.runs[_AGAIN]
    expect(len(first) == len(again), "episode lengths of two seeded runs", len(again), len(first))
    for step, (a, b) in enumerate(zip(first, again, strict=True)):
        expect(np.array_equal(a[key], b[key]), f"step {step} of the second run", "differs", "same")


def reads_something_in_a_grasp(episodes: SensorEpisodes, sensor: str | SensorSpec) -> None:
    """Over a scripted grasp the reading changes: a sensor stuck at one value fails."""
    key = _key(sensor)
    frames = episodes.runs["scripted"]
    changed = any(not np.array_equal(frames[0][key], f[key]) for f in frames[1:])
    expect(changed, "readings over a scripted grasp", "all equal to the first", "a change")


SensorCheckFn = Callable[[SensorEpisodes, "str | SensorSpec"], None]
SENSOR_CHECKS: tuple[tuple[str, SensorCheckFn], ...] = tuple(
    (fn.__name__, fn)
    for fn in (observations_in_space, deterministic_under_seed, reads_something_in_a_grasp)
)


def sensor_checks() -> tuple[tuple[str, SensorCheckFn], ...]:
    """``(name, fn)`` of every sensor check; ``fn(episodes, sensor)``."""
    return SENSOR_CHECKS


def run_sensor_check(episodes: SensorEpisodes, sensor: str | SensorSpec, check: str) -> None:
    """Run one sensor check by name on recorded episodes; raises :class:`ConformanceError`
    naming the check, the sensor and the backend."""
    fns = dict(SENSOR_CHECKS)
    if check not in fns:
        raise ValueError(f"unknown sensor check {check!r}; valid checks: {', '.join(fns)}")
    name = sensor if isinstance(sensor, str) else type(sensor).__name__
    subject = f"sensor {name!r} on backend {episodes.backend!r}"
    try:
        fns[check](episodes, sensor)
    except ConformanceError as err:
        raise ConformanceError(err.detail, check, subject) from err


def check_sensor(
    sensor: str | SensorSpec,
    backend: str = "pybullet",
    *,
    image_size: int = 64,
    seed: int = 11,
) -> tuple[str, ...]:
    """Record the episodes with ``sensor`` on ``backend`` and run every sensor check; returns
    the names run. The first failure raises :class:`ConformanceError`."""
    resolve_spec(sensor)  # an unknown name is refused, listing the valid ones, before any episode
    episodes = record_sensor_episodes([sensor], backend, image_size=image_size, seed=seed)
    for name, _ in SENSOR_CHECKS:
        run_sensor_check(episodes, sensor, name)
    return tuple(name for name, _ in SENSOR_CHECKS)


def sensor_conformance_test(
    sensor: str | SensorSpec, backend: str = "pybullet", **record: Any
) -> Callable[[str], None]:
    """A pytest test parametrised over every sensor check, the episodes recorded once::

        from tactile_core.testing import sensor_conformance_test
        test_my_sensor = sensor_conformance_test("mine", backend="sapien")

    Imports pytest only when called."""
    import pytest

    cache: list[SensorEpisodes] = []
    names = [name for name, _ in SENSOR_CHECKS]

    @pytest.mark.parametrize("check", names, ids=names)
    def test_sensor_conformance(check: str) -> None:
        if not cache:
            cache.append(record_sensor_episodes([sensor], backend, **record))
        run_sensor_check(cache[0], sensor, check)

    return test_sensor_conformance

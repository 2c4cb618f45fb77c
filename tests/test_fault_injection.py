"""The fault contract on both engines: a backend wrapped to inject NaN and inf into every
field of its report, a far-flung object, or an engine exception; each fault ends its episode
with ``sim_error``, an observation inside the space and reward 0, and the next episode runs."""

from __future__ import annotations

from dataclasses import fields, replace
from typing import ClassVar

import gymnasium as gym
import numpy as np
import pytest

import tactile_core as tc
from tactile_core.backend import BACKENDS, BackendState, SimulationError

STATE_FIELDS = [f.name for f in fields(BackendState)]
FAULTS = [(name, v) for name in STATE_FIELDS for v in ("nan", "inf")] + [
    ("far_object", None),
    ("engine_error", None),
]
INJECT_AT_STEP = 3  # agent steps into the episode


def _corrupt(state: BackendState, field: str, kind: str | None) -> BackendState:
    if field == "far_object":
        return replace(state, object_vertices=state.object_vertices + [5.0, 0.0, 0.0])
    bad = np.nan if kind == "nan" else np.inf
    value = getattr(state, field)
    if np.ndim(value) == 0:
        return replace(state, **{field: bad})
    broken = np.array(value, dtype=np.float64, copy=True)
    broken.flat[0] = bad
    return replace(state, **{field: broken})


def faulty_backend(inner: str) -> str:
    """Register (once) a backend that forwards to ``inner`` until armed with a fault."""
    name = f"faulty_{inner}"
    if name in BACKENDS:
        return name

    class Faulty:
        inner_name: ClassVar[str] = inner

        def __init__(self) -> None:
            self.inner = tc.make_backend(self.inner_name)
            self.fault: tuple[str, str | None] | None = None
            self.countdown = -1

        def arm(self, fault: tuple[str, str | None], after_steps: int) -> None:
            self.fault, self.countdown = fault, after_steps

        def load(self, scene: tc.SceneSpec) -> None:
            self.inner.load(scene)

        def step(self, command: tc.GripperCommand) -> None:
            if self.fault is not None:
                self.countdown -= 1
                if self.countdown == 0 and self.fault[0] == "engine_error":
                    self.fault = None
                    raise SimulationError("injected engine failure")
            self.inner.step(command)

        def state(self) -> BackendState:
            state = self.inner.state()
            if self.fault is not None and self.countdown == 0:
                state = _corrupt(state, *self.fault)
                self.fault = None  # one faulty report, then the engine is healthy again
            return state

        def link_names(self) -> list[str]:
            return self.inner.link_names()

        def close(self) -> None:
            self.inner.close()

    Faulty.name = name  # type: ignore[attr-defined]
    tc.register_backend(name)(Faulty)
    return name


@pytest.fixture(scope="module", params=["pybullet", "sapien"])
def env(request: pytest.FixtureRequest):
    env = gym.make(tc.ENV_ID, backend=faulty_backend(request.param), image_size=32, seed=0)
    yield env
    env.close()


@pytest.mark.parametrize("fault", FAULTS, ids=[f"{a}-{b}" for a, b in FAULTS])
def test_fault_ends_the_episode_cleanly_and_the_next_one_runs(env, fault) -> None:
    obs, _ = env.reset(seed=1)
    env.unwrapped._backend.arm(fault, INJECT_AT_STEP)
    action = np.array([0.3], np.float32)
    for step in range(1, INJECT_AT_STEP + 1):
        obs, reward, terminated, truncated, info = env.step(action)
        if step < INJECT_AT_STEP:
            assert not terminated and not info["sim_error"]
    assert terminated and not truncated and info["sim_error"], info
    assert reward == 0.0 and info["sim_error_reason"]
    assert env.observation_space.contains(obs)
    with pytest.raises(RuntimeError, match="episode has ended"):
        env.step(action)
    obs, _ = env.reset(seed=2)
    for _ in range(INJECT_AT_STEP + 2):
        obs, reward, terminated, truncated, info = env.step(action)
        assert not info["sim_error"] and env.observation_space.contains(obs)

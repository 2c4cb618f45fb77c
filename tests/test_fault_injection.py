"""The fault contract on both engines: a backend wrapped to inject NaN and inf into every
field of its report, a far-flung object, or an engine exception (``SimulationError``, or any
other exception out of the backend's ``step()`` or ``state()``); each fault ends its episode
with ``sim_error``, an observation inside the space and reward 0, and the next episode runs.
``evaluate()`` records a faulted episode and keeps every other record; an env whose first
``reset()`` was refused stays usable."""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import pytest

import tactile_core as tc
from tactile_core.envs.evaluation import evaluate
from tactile_core.physics.backend import BACKENDS, BackendState, SimulationError

STATE_FIELDS = [f.name for f in fields(BackendState)]
FAULTS = [(name, v) for name in STATE_FIELDS for v in ("nan", "inf")] + [
    ("far_object", None),
    ("engine_error", None),
    ("step_raises", "RuntimeError"),
    ("step_raises", "TypeError"),
    ("state_raises", "RuntimeError"),
]
#: What an engine may raise besides SimulationError (a solver, a binding, a bad index...).
RAISED: dict[str, type[Exception]] = {"RuntimeError": RuntimeError, "TypeError": TypeError}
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
                if self.countdown == 0 and self.fault[0] == "step_raises":
                    kind = self.fault[1]
                    self.fault = None
                    raise RAISED[str(kind)]("injected step failure")
            self.inner.step(command)

        def state(self) -> BackendState:
            if self.fault is not None and self.countdown == 0 and self.fault[0] == "state_raises":
                kind = self.fault[1]
                self.fault = None
                raise RAISED[str(kind)]("injected state failure")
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
    if fault[0] in ("step_raises", "state_raises"):  # the reason names what was raised
        assert f"{fault[1]}: injected" in info["sim_error_reason"], info["sim_error_reason"]
    assert env.observation_space.contains(obs)
    with pytest.raises(RuntimeError, match="episode has ended"):
        env.step(action)
    obs, _ = env.reset(seed=2)
    for _ in range(INJECT_AT_STEP + 2):
        obs, reward, terminated, truncated, info = env.step(action)
        assert not info["sim_error"] and env.observation_space.contains(obs)


class _ArmedPolicy:
    """Closes the jaws; arms the env's faulty backend at the start of chosen episodes."""

    def __init__(self, env: gym.Env, fault: tuple[str, str | None], episodes: set[int]) -> None:
        self.env, self.fault, self.episodes, self.episode = env, fault, episodes, -1

    def reset(self) -> None:
        self.episode += 1
        self.armed = self.episode in self.episodes

    def __call__(self, obs: Any) -> np.ndarray:
        if self.armed:  # on the episode's first step, once reset() has run
            self.env.unwrapped._backend.arm(self.fault, INJECT_AT_STEP)
            self.armed = False
        return np.array([0.3], np.float32)


def test_evaluate_records_a_faulted_episode_and_keeps_the_others(env) -> None:
    policy = _ArmedPolicy(env, ("step_raises", "RuntimeError"), episodes={1})
    records = evaluate(env, policy, episodes=3, seed=0)
    assert [r.seed for r in records] == [0, 1, 2]
    assert records[1].outcome == "sim_error" and records[1].steps == INJECT_AT_STEP
    assert "RuntimeError: injected step failure" in records[1].error
    assert records[0].outcome != "sim_error" and records[2].outcome != "sim_error"
    assert records[0].error == records[2].error == ""


class _RaisingEnv(gym.Env):
    """An env (not TactileGrasp) whose reset or step raises in chosen episodes."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, raise_in_reset: set[int], raise_in_step: set[int]) -> None:
        self.raise_in_reset, self.raise_in_step, self.seed_now = raise_in_reset, raise_in_step, -1

    def reset(self, *, seed: int | None = None, options: Any = None) -> Any:
        self.seed_now = int(seed or 0)
        if self.seed_now in self.raise_in_reset:
            raise OSError("engine connection lost")
        return np.zeros(1, np.float32), {"object": "thing"}

    def step(self, action: Any) -> Any:
        if self.seed_now in self.raise_in_step:
            raise RuntimeError("solver diverged")
        return np.zeros(1, np.float32), 1.0, True, False, {"success": True, "object": "thing"}


def test_evaluate_records_an_env_that_raises_in_reset_or_step() -> None:
    env = _RaisingEnv(raise_in_reset={1}, raise_in_step={3})
    records = evaluate(env, lambda obs: np.zeros(1, np.float32), episodes=5, seed=0)
    outcomes = [r.outcome for r in records]
    assert outcomes == ["success", "sim_error", "success", "sim_error", "success"]
    assert records[1].error == "OSError: engine connection lost" and records[1].steps == 0
    assert records[3].error == "RuntimeError: solver diverged" and records[3].steps == 1


def test_evaluate_raises_a_refused_input_instead_of_recording_it() -> None:
    class Refusing(_RaisingEnv):
        def step(self, action: Any) -> Any:
            raise ValueError("action must have shape (1,), got (2,)")

    with pytest.raises(ValueError, match="action must have shape"):
        evaluate(Refusing(set(), set()), lambda obs: np.zeros(2, np.float32), episodes=2)


@pytest.fixture
def unreachable_object():
    """A registered box too wide for the open 2F-85 (removed again afterwards)."""
    spec = replace(tc.get_object("box"), name="fault_test_wide_box", size_m=(0.2, 0.2, 0.05))
    tc.OBJECTS.add(spec.name, spec, overwrite=True)
    yield spec.name
    tc.OBJECTS.remove(spec.name)


def test_a_refused_first_reset_leaves_the_env_usable(unreachable_object: str) -> None:
    env = gym.make(tc.ENV_ID, backend="pybullet", image_size=32, seed=0)
    try:
        with pytest.raises(ValueError, match="fault_test_wide_box"):
            env.reset(options={"object": unreachable_object})
        with pytest.raises(RuntimeError, match="call reset"):
            env.step(np.array([0.3], np.float32))
        obs, _ = env.reset(seed=0)
        for _ in range(3):
            obs, _, _, _, info = env.step(np.array([0.3], np.float32))
            assert env.observation_space.contains(obs) and not info["sim_error"]
    finally:
        env.close()


def test_the_train_command_line_stops_on_a_simulation_error_in_one_line(
    tmp_path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # A fault the env cannot contain (its reset() failed while the object settled) stops
    # training with one line and exit code 1, not a traceback.
    from fake_envs import ENV_ID as FAKE_ENV_ID

    import agents.training
    from agents.train import main as train_main

    def fail(self: Any) -> None:
        raise SimulationError("reset(): the simulation failed while object 'box' settled")

    monkeypatch.setattr(agents.training.Trainer, "train", fail)
    flags = ["--preset", "cpu-tiny", "--encoder", "ef", "--no-progress", "--eval-every", "0"]
    flags += ["--env-id", FAKE_ENV_ID, "--env-module", "", "--out", str(tmp_path / "run")]
    with pytest.raises(SystemExit) as exit_info:
        train_main(flags)
    assert exit_info.value.code == 1
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1, lines
    assert lines[0].startswith("python -m agents.train: error: simulation failed: reset()")


FAULTY_SIGN_ENV_ID = "FaultInjectionSign-v0"


def _faulty_sign_env(**kwargs: Any) -> gym.Env:
    """The fake sign env of the agent tests, whose every second episode ends in a fault at its
    third step, reported as TactileGrasp reports one (terminated, reward 0, ``sim_error``)."""
    from fake_envs import TactileSignEnv

    class FaultySign(TactileSignEnv):
        episodes = 0

        def reset(self, *, seed: int | None = None, options: Any = None) -> Any:
            FaultySign.episodes += 1
            return super().reset(seed=seed, options=options)

        def step(self, action: Any) -> Any:
            obs, reward, terminated, truncated, info = super().step(action)
            if FaultySign.episodes % 2 == 0 and self._t == 3:
                reason = "engine error: RuntimeError: injected"
                return obs, 0.0, True, False, {"sim_error": True, "sim_error_reason": reason}
            return obs, reward, terminated, truncated, info

    return FaultySign(**kwargs)


def test_training_goes_on_past_faulted_episodes(tmp_path) -> None:
    import csv

    from agents import TrainConfig, Trainer

    if FAULTY_SIGN_ENV_ID not in gym.registry:
        gym.register(FAULTY_SIGN_ENV_ID, entry_point=_faulty_sign_env)
    config = TrainConfig(
        env_id=FAULTY_SIGN_ENV_ID, env_module="", image_size=64, pad=4, encoder="ef",
        hidden_dim=32, batch_size=8, random_steps=16, total_steps=40, replay_capacity=200,
        eval_every=0, log_every=8, checkpoint_every=1000, tensorboard=False, progress=False,
        device="cpu", out=str(tmp_path / "run"), num_threads=1,
    )  # fmt: skip
    trainer = Trainer(config)
    try:
        trainer.train()
        assert trainer.step == 40  # every step was taken, faults or not
    finally:
        trainer.close()
    with open(tmp_path / "run" / "episode.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) >= 6  # 8-step episodes and 3-step faulted ones in 40 steps
    assert float(rows[-1]["sim_error_rate"]) > 0, rows[-1]
    lengths = {int(float(r["length"])) for r in rows}
    assert 3 in lengths and 8 in lengths, lengths

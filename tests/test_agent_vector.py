"""Env workers (num_envs, async_envs), mixed engines (backends), the thread default, and the
replay's interleaved streams."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from fake_envs import TactileSignEnv
from test_agent_drq import _assert_same, assert_same_checkpoint, log_table, tiny_config

from agents import ReplayBuffer, TrainConfig, Trainer, load_checkpoint
from agents.training import CHECKPOINT_NAME

pytestmark = pytest.mark.usefixtures("one_torch_thread")

#: Not seeded by the trainer (see test_agent_kill_resume.PROCESS_SEEDED).
PROCESS_SEEDED = ("rng.python", "rng.numpy")


def _run(config: TrainConfig, resume: Path | None = None) -> Trainer:
    trainer = Trainer(config, resume=resume)
    try:
        trainer.train()
    finally:
        trainer.close()
    return trainer


def _episodes(out: Path) -> list[dict[str, str]]:
    with open(out / "episode.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_two_env_workers_resume_mid_episode_bit_for_bit(tmp_path: Path) -> None:
    # 8-step episodes, 2 envs: at step 28 (14 steps each) both are mid-episode, so the
    # resume must reset them with their seeds and replay 6 actions each.
    cfg = dict(num_envs=2, total_steps=56, checkpoint_every=1000)
    full = _run(tiny_config(tmp_path / "full", **cfg))
    _run(tiny_config(tmp_path / "part", **{**cfg, "total_steps": 28}))
    ckpt = load_checkpoint(tmp_path / "part" / CHECKPOINT_NAME)
    assert [len(e["actions"]) for e in ckpt["envs"]] == [6, 6]
    resumed = _run(
        tiny_config(tmp_path / "part", **cfg), resume=tmp_path / "part" / CHECKPOINT_NAME
    )
    assert resumed.agent.num_updates == full.agent.num_updates == 56 - 16
    _assert_same(resumed.agent, full.agent)
    a = load_checkpoint(tmp_path / "full" / CHECKPOINT_NAME)
    b = load_checkpoint(tmp_path / "part" / CHECKPOINT_NAME)
    assert_same_checkpoint(a, b, ignore=PROCESS_SEEDED)
    with np.load(tmp_path / "full" / a["replay_file"]) as x:
        with np.load(tmp_path / "part" / b["replay_file"]) as y:
            assert x.files == y.files
            for key in x.files:
                assert np.array_equal(x[key], y[key]), key
    for kind in ("episode", "train"):
        assert log_table(tmp_path / "part" / f"{kind}.csv") == log_table(
            tmp_path / "full" / f"{kind}.csv"
        )
    # 28 steps per env of 8-step episodes: 3 episodes each ended, each logged once.
    assert [int(r["episode"]) for r in _episodes(tmp_path / "full")] == list(range(1, 7))


def test_resuming_with_another_env_layout_is_refused(tmp_path: Path) -> None:
    _run(tiny_config(tmp_path / "w", num_envs=2, total_steps=20))
    ckpt = tmp_path / "w" / CHECKPOINT_NAME
    with pytest.raises(ValueError, match=r"2 env workers.*num_envs"):
        Trainer(tiny_config(tmp_path / "w", total_steps=40), resume=ckpt)


def test_mixed_engines_alternate_per_episode_or_per_env(tmp_path: Path) -> None:
    engines = ("sapien", "pybullet")  # the fake env ignores them; the rows say which ran
    _run(tiny_config(tmp_path / "one", backends=engines, total_steps=40))
    rows = _episodes(tmp_path / "one")
    assert [r["backend"] for r in rows] == ["sapien", "pybullet"] * 2 + ["sapien"]
    _run(tiny_config(tmp_path / "two", backends=engines, num_envs=2, total_steps=40))
    # Both envs end their episodes on the same step, env 0 (sapien) logged first.
    assert [r["backend"] for r in _episodes(tmp_path / "two")] == ["sapien", "pybullet"] * 2
    # One worker (async_envs): its episodes alternate, as in-process.
    _run(tiny_config(tmp_path / "async", backends=engines, async_envs=True, total_steps=40))
    assert [r["backend"] for r in _episodes(tmp_path / "async")] == [r["backend"] for r in rows]


def test_backends_are_checked_against_the_registry() -> None:
    with pytest.raises(ValueError, match=r"'bulett' is not a registered backend.*pybullet"):
        tiny_config(backends=("sapien", "bulett"))
    with pytest.raises(ValueError, match="more than once"):
        tiny_config(backends=("sapien", "sapien"))


def test_thread_default_leaves_a_core_per_env() -> None:
    assert tiny_config().resolved_num_threads(cpus=2) == 1
    assert tiny_config().resolved_num_threads(cpus=8) == 7
    assert tiny_config(num_envs=3).resolved_num_threads(cpus=8) == 5
    assert tiny_config(num_envs=3).resolved_num_threads(cpus=2) == 1
    assert tiny_config(num_threads=4, num_envs=3).resolved_num_threads(cpus=2) == 4


def test_interleaved_streams_equal_separate_buffers() -> None:
    """Two episodes written step by step into one buffer sample like two separate buffers."""
    env = TactileSignEnv(image_size=64, episode_length=5)
    space = env.observation_space
    both = ReplayBuffer(space, 1, capacity=64, n_step=3, gamma=0.5, streams=2)
    alone = [ReplayBuffer(space, 1, capacity=64, n_step=3, gamma=0.5) for _ in range(2)]
    envs = [TactileSignEnv(image_size=64, episode_length=5) for _ in range(2)]
    slots: list[list[int]] = [[], []]
    for i, e in enumerate(envs):
        obs, _ = e.reset(seed=i)
        both.start_episode(obs, stream=i)
        alone[i].start_episode(obs)
    for t in range(5):
        for i, e in enumerate(envs):
            action = np.array([1.0 if (t + i) % 2 else -1.0], np.float32)
            obs, reward, term, trunc, _ = e.step(action)
            slots[i].append(both._cursor[i])
            both.add(action, reward, obs, term, trunc, stream=i)
            alone[i].add(action, reward, obs, term, trunc)
    for i in range(2):
        got, want = both.gather(np.array(slots[i])), alone[i].gather(np.arange(5))
        for name in ("action", "reward", "discount", "step_reward"):
            assert np.array_equal(getattr(got, name), getattr(want, name)), name
        for key in got.next_obs:
            assert np.array_equal(got.next_obs[key], want.next_obs[key]), key
            assert np.array_equal(got.obs[key], want.obs[key]), key


def test_a_single_env_is_a_vector_of_one(tmp_path: Path) -> None:
    # The in-process env goes through the same loop as the workers: every step is one
    # step_async / step_wait round of the vector.
    from agents.training import engine_configs
    from agents.vector import EnvWorkers, InProcessEnvs

    config = tiny_config(tmp_path / "run", total_steps=20)
    trainer = Trainer(config)
    assert isinstance(trainer.vector, InProcessEnvs) and trainer.env is trainer.vector.env
    rounds = []
    step_wait = trainer.vector.step_wait
    trainer.vector.step_wait = lambda: rounds.append(1) or step_wait()  # type: ignore[method-assign]
    try:
        trainer.train()
    finally:
        trainer.close()
    assert len(rounds) == 20
    # ... and steps like a worker holding the same env.
    local, workers = InProcessEnvs(engine_configs(config)), EnvWorkers(engine_configs(config), 1)
    try:
        results = [v.reset([(0, 0, 123)])[0][0] for v in (local, workers)]
        for action in np.linspace(-1.0, 1.0, 5, dtype=np.float32).reshape(5, 1):
            for v in (local, workers):
                v.step_async([action], envs=[0])
            results += [r[0][0] for r in (local.step_wait(), workers.step_wait())]
    finally:
        local.close()
        workers.close()
    for a, b in zip(results[::2], results[1::2], strict=True):
        assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    with pytest.raises(ValueError, match="one in-process env"):
        InProcessEnvs(engine_configs(config)).step_async([action, action], envs=[0, 1])


def test_a_worker_error_reaches_the_parent_as_its_kind() -> None:
    # An engine failure in a worker must reach the command line as a SimulationError (one
    # line, exit 1) and bad input as a ValueError (one line, exit 2), as in-process; anything
    # else is a bug and brings the worker's traceback.
    from multiprocessing import Pipe

    from agents.vector import EnvWorkers, _error_kind
    from tactile_core import SimulationError

    workers = EnvWorkers.__new__(EnvWorkers)
    parent, child = Pipe()
    workers._conns, workers._procs = [parent], [None]
    cases = [
        (SimulationError("solver diverged"), SimulationError, "solver diverged"),
        (ValueError("object 'x' is too low"), ValueError, "too low"),
        (KeyError("oops"), RuntimeError, "Traceback (most recent call last)"),
    ]
    for exc, kind, text in cases:
        child.send(("error", (_error_kind(exc), str(exc), "Traceback (most recent call last)")))
        with pytest.raises(kind, match="env worker 0") as info:
            workers._receive(0)
        assert text in str(info.value)
        assert isinstance(info.value, SimulationError) == (kind is SimulationError)

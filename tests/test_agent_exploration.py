"""Exploration settings for narrow success windows: the noise cap schedule, a fixed temperature,
held warm-up actions, updates every k env steps, and the defaults unchanged."""

from __future__ import annotations

import dataclasses
import hashlib
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from fake_envs import TactileSignEnv
from test_agent_drq import _all_state, _assert_same, _filled_buffer, tiny_config

from agents.config import TrainConfig, get_preset, parse_schedule, schedule_value
from agents.drq_sac import DrQSACAgent
from agents.training import Trainer

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("std_cap_schedule", "fast", r"std_cap_schedule='fast'.*linear\(start,end,steps\)"),
        ("std_cap_schedule", "linear(0.3,0.0,100)", r"std_cap_schedule.*\(4.54e-05, inf\)"),
        ("std_cap_schedule", "-0.1", r"std_cap_schedule.*\(4.54e-05, inf\)"),
        ("std_cap_schedule", "linear(0.3,0.03,0)", "std_cap_schedule.*steps must be >= 1"),
        ("std_cap_schedule", "linear(0.3,nan,10)", "std_cap_schedule"),
        ("env_steps_per_update", 0, r"env_steps_per_update=0 is out of range; allowed \[1, inf\)"),
        ("learn_temperature", 1, "learn_temperature=1 must be bool"),
    ],
)
def test_bad_exploration_values_name_the_field_and_range(
    field: str, value: object, match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        TrainConfig(**{field: value})


def test_std_cap_schedule_over_env_steps() -> None:
    schedule = parse_schedule("linear(0.3, 0.03, 1500)", "std_cap_schedule")
    assert schedule == (0.3, 0.03, 1500)
    values = [schedule_value(schedule, s) for s in (0, 750, 1500, 10_000)]
    assert values == pytest.approx([0.3, 0.165, 0.03, 0.03])
    assert schedule_value(parse_schedule("0.05", "x"), 123_456) == 0.05

    env = TactileSignEnv(image_size=64)
    config = tiny_config(std_cap_schedule="linear(0.3,0.03,100)", log_std_max=2.0)
    agent = DrQSACAgent(env.observation_space, env.action_space, config)
    # The actor's sigma never exceeds the cap at the agent's env step, whatever the input.
    state = 50.0 * torch.randn(256, agent.encoder.out_dim + 7)
    for step, cap in ((0, 0.3), (50, 0.165), (100, 0.03), (400, 0.03)):
        agent.env_step = step
        assert agent.log_std_cap() == pytest.approx(math.log(cap))
        std = agent.actor(state, agent.log_std_cap())[1].detach().exp()
        assert float(std.max()) <= cap + 1e-6
        assert float(std.max()) > 0.5 * cap  # the bound is reached, not just respected
    # A cap above exp(log_std_max) leaves the actor's own bound in place.
    loose = DrQSACAgent(
        env.observation_space, env.action_space, tiny_config(std_cap_schedule="100")
    )
    assert loose.log_std_cap() == 2.0
    assert DrQSACAgent(env.observation_space, env.action_space, tiny_config()).log_std_cap() is None


def test_acting_noise_follows_the_cap() -> None:
    env = TactileSignEnv(image_size=64)
    obs, _ = env.reset(seed=0)
    batch = {k: np.stack([v] * 2000) for k, v in obs.items()}
    config = tiny_config(std_cap_schedule="linear(0.5,0.02,1000)")
    agent = DrQSACAgent(env.observation_space, env.action_space, config)
    state = agent._state(
        agent.encoder,
        *(torch.from_numpy(agent._image_batch(obs[k], k)) for k in ("segmentation", "tactile")),
        torch.from_numpy(obs["proprio"][None]),
    )
    spreads = []
    for step, cap in ((0, 0.5), (1000, 0.02)):
        agent.env_step = step
        sigma = float(agent.actor(state, agent.log_std_cap())[1].exp())
        # The env actions are tanh of the pre-tanh sample: undo it to measure the spread.
        u = np.arctanh(np.clip(agent.act(batch), -0.999999, 0.999999))
        spreads.append(float(np.std(u)))
        assert spreads[-1] == pytest.approx(sigma, rel=0.1)
        assert spreads[-1] <= 1.1 * cap
    assert spreads[1] < 0.5 * spreads[0]


def test_fixed_temperature_stays_at_its_initial_value() -> None:
    env = TactileSignEnv(image_size=64)
    buf = _filled_buffer(env)
    alphas = {}
    for learn in (True, False):
        config = tiny_config(learn_temperature=learn, init_temperature=0.02, alpha_lr=1e-2)
        agent = DrQSACAgent(env.observation_space, env.action_space, config)
        metrics = [agent.update(buf.sample(8)) for _ in range(5)]
        assert all(np.isfinite(m["alpha_loss"]) for m in metrics)
        alphas[learn] = agent.alpha
    assert alphas[False] == pytest.approx(0.02, rel=1e-6)
    assert abs(alphas[True] - 0.02) > 1e-4


def test_an_inactive_cap_is_bit_identical_to_no_cap() -> None:
    # A cap above exp(log_std_max) passes log_std_max explicitly: the same maths as no cap.
    env = TactileSignEnv(image_size=64)

    def run(**fields: object) -> DrQSACAgent:
        agent = DrQSACAgent(env.observation_space, env.action_space, tiny_config(seed=2, **fields))
        buf = _filled_buffer(env, seed=2)
        for _ in range(4):
            agent.update(buf.sample(8))
        return agent

    _assert_same(run(), run(std_cap_schedule="1000"))
    with pytest.raises(AssertionError, match="tensors differ"):
        _assert_same(run(), run(std_cap_schedule="0.05"))


#: Recorded with the code before these fields existed, same calls (on an AVX2 CPU: other
#: kernels round differently, so the digest is only compared where the capability matches).
GOLDEN_CPU = "AVX2"
GOLDEN_AGENT = "bcd8bab92605652d440cd0ab1b210ba27e75ac3e9cfbb42b51d3974ca6935e86"
GOLDEN_TRAINER = (32, "d6f7a65edbbf7076eeace3f67eae85602805348de4818161274676b11da7d22b")


def _digest(agent: DrQSACAgent, *extra: bytes) -> str:
    h = hashlib.sha256()
    for key, value in sorted(_all_state(agent).items()):
        h.update(key.encode())
        h.update(value.detach().contiguous().numpy().tobytes())
    for chunk in extra:
        h.update(chunk)
    return h.hexdigest()


@pytest.mark.skipif(
    torch.backends.cpu.get_cpu_capability() != GOLDEN_CPU, reason="digest recorded on AVX2"
)
def test_defaults_are_bit_identical_to_the_code_before(tmp_path: Path) -> None:
    env = TactileSignEnv(image_size=64)
    agent = DrQSACAgent(env.observation_space, env.action_space, tiny_config(seed=3))
    buf = _filled_buffer(env, seed=3)
    for _ in range(4):
        agent.update(buf.sample(8))
    obs, _ = env.reset(seed=3)
    agent.generator.manual_seed(11)
    assert _digest(agent, np.asarray(agent.act(obs)).tobytes()) == GOLDEN_AGENT

    # The whole loop: acting, held warm-up actions, rounds of updates.
    config = tiny_config(tmp_path, update_every=2, random_action_repeat=3, save_replay=False)
    trainer = Trainer(config)
    try:
        trainer.train()
    finally:
        trainer.close()
    assert (trainer.agent.num_updates, _digest(trainer.agent)) == GOLDEN_TRAINER


@pytest.mark.parametrize(
    ("every", "k", "per_step", "expected"),
    [
        # Steps 17..48 are past random_steps=16; multiples of 3 among them: 18, 21, ..., 48.
        (1, 3, 1, 11),
        (2, 3, 1, 11),  # rounds at even steps, the same multiples counted once each
        (1, 3, 2, 22),
        (4, 1, 1, 32),  # k = 1: update_every * updates_per_step per round, as before
        (1, 5, 1, 6),  # 20, 25, ..., 45
    ],
)
def test_env_steps_per_update_counts_updates_exactly(
    tmp_path: Path, every: int, k: int, per_step: int, expected: int
) -> None:
    config = tiny_config(
        tmp_path,
        update_every=every,
        env_steps_per_update=k,
        updates_per_step=per_step,
        save_replay=False,
        hidden_dim=16,
        batch_size=4,
    )
    trainer = Trainer(config)
    counted: list[int] = []
    update = trainer.agent.update

    def counting_update(batch):  # type: ignore[no-untyped-def]
        counted.append(trainer.step)
        return update(batch)

    trainer.agent.update = counting_update  # type: ignore[method-assign]
    try:
        trainer.train()
    finally:
        trainer.close()
    assert trainer.agent.num_updates == expected == len(counted)
    if every == 1:  # each update runs at a step that is a multiple of k
        assert all(s % k == 0 and s > 16 for s in counted), counted


def test_resume_with_updates_every_k_steps_and_a_cap_is_exact(tmp_path: Path) -> None:
    fields = dict(env_steps_per_update=3, std_cap_schedule="linear(0.5,0.05,40)")
    whole = Trainer(tiny_config(tmp_path / "whole", **fields))
    try:
        whole.train()
    finally:
        whole.close()
    first = Trainer(tiny_config(tmp_path / "split", total_steps=24, **fields))
    try:
        first.train()
    finally:
        first.close()
    second = Trainer(tiny_config(tmp_path / "split", **fields), resume=first.out / "checkpoint.pt")
    try:
        second.train()
    finally:
        second.close()
    assert second.agent.num_updates == whole.agent.num_updates == 11
    _assert_same(whole.agent, second.agent)


def test_warm_up_action_held_for_a_whole_episode(tmp_path: Path) -> None:
    # A repeat longer than an episode (8 steps here) draws one action per episode: e.g. a
    # closing speed held from reset to the end, so warm-up episodes squeeze, not only drop.
    config = tiny_config(tmp_path, random_steps=32, total_steps=32, random_action_repeat=1000)
    trainer = Trainer(dataclasses.replace(config))
    try:
        trainer.train()
        buf = trainer.replay
        episodes, current = [], []
        for slot in range(32 + trainer.episode + 1):
            if buf.valid[slot]:
                current.append(float(buf.action[slot, 0]))
            elif current:
                episodes.append(current)
                current = []
    finally:
        trainer.close()
    assert [len(e) for e in episodes] == [8, 8, 8, 8]
    assert all(len(set(e)) == 1 for e in episodes), episodes
    assert len({e[0] for e in episodes}) == 4  # a fresh draw each episode


def test_paper_and_cpu_small_keep_sac_defaults_and_cpu_explore_adds_only_exploration() -> None:
    for name in ("paper", "cpu-small"):
        config = get_preset(name)
        assert (config.std_cap_schedule, config.learn_temperature) == ("", True)
        assert (config.env_steps_per_update, config.target_entropy) == (1, None)
        assert config.random_action_repeat == 1
    small, explore = get_preset("cpu-small").to_dict(), get_preset("cpu-explore").to_dict()
    changed = {k for k in small if small[k] != explore[k]}
    assert changed == {"std_cap_schedule", "target_entropy", "random_action_repeat", "out"}

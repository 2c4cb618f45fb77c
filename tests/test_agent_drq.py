"""DrQ-SAC agent: acting, update mechanics, seeding, checkpoint/resume and bad checkpoints."""

from __future__ import annotations

import csv
import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from fake_envs import ENV_ID, TactileSignEnv
from gymnasium import spaces

from agents import DrQSACAgent, ReplayBuffer, TrainConfig, load_checkpoint
from agents.evaluate import main as evaluate_main
from agents.train import Trainer
from agents.train import main as train_main

REPO = Path(__file__).resolve().parents[1]


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def tiny_config(out: Path | str = "runs/test", **overrides: object) -> TrainConfig:
    """A seconds-fast config on the fake env (64 px is the smallest encoder input)."""
    base = dict(
        env_id=ENV_ID,
        env_module="",  # registered by importing fake_envs above
        image_size=64,
        pad=4,
        encoder="ef",
        hidden_dim=32,
        batch_size=8,
        random_steps=16,
        total_steps=48,
        replay_capacity=500,
        eval_every=0,
        log_every=8,
        checkpoint_every=16,
        tensorboard=False,
        progress=False,
        device="cpu",
        out=str(out),
    )
    base.update(overrides)
    return TrainConfig(**base)


def _filled_buffer(env: TactileSignEnv, steps: int = 40, seed: int = 0) -> ReplayBuffer:
    buf = ReplayBuffer(env.observation_space, 1, capacity=200, seed=seed)
    obs, _ = env.reset(seed=seed)
    buf.start_episode(obs)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        action = rng.uniform(-1, 1, 1).astype(np.float32)
        obs, r, term, trunc, _ = env.step(action)
        buf.add(action, r, obs, term, trunc)
        if term or trunc:
            obs, _ = env.reset()
            buf.start_episode(obs)
    return buf


def _all_state(agent: DrQSACAgent) -> dict[str, torch.Tensor]:
    """Flat name -> tensor view of every network parameter and optimiser buffer."""
    out: dict[str, torch.Tensor] = {"log_alpha": agent.log_alpha.detach()}
    for name in ("encoder", "encoder_target", "critic", "critic_target", "actor"):
        for key, value in getattr(agent, name).state_dict().items():
            out[f"{name}.{key}"] = value
    for name in ("critic_opt", "actor_opt", "alpha_opt"):
        for pid, st in getattr(agent, name).state_dict()["state"].items():
            for key, value in st.items():
                out[f"{name}.{pid}.{key}"] = torch.as_tensor(value)
    return out


def _assert_same(a: DrQSACAgent, b: DrQSACAgent) -> None:
    sa, sb = _all_state(a), _all_state(b)
    assert sa.keys() == sb.keys()
    diff = [k for k in sa if not torch.equal(sa[k], sb[k])]
    assert not diff, f"{len(diff)} tensors differ, e.g. {diff[:3]}"


def test_act_shapes_bounds_and_float_tactile() -> None:
    env = TactileSignEnv(image_size=64, float_tactile=True)
    agent = DrQSACAgent(env.observation_space, env.action_space, tiny_config())
    obs, _ = env.reset(seed=0)
    for eval_mode in (True, False):
        a = agent.act(obs, eval=eval_mode)
        assert a.shape == (1,) and a.dtype == np.float32 and np.all(np.abs(a) <= 1)
    batched = {k: np.stack([v, v]) for k, v in obs.items()}
    assert agent.act(batched, eval=True).shape == (2, 1)
    assert agent.act(obs, eval=True) == agent.act(obs, eval=True)  # eval is deterministic


def test_log_std_is_bounded() -> None:
    env = TactileSignEnv(image_size=64)
    agent = DrQSACAgent(env.observation_space, env.action_space, tiny_config())
    with torch.no_grad():
        agent.actor.net[-1].bias.fill_(1e4)
        _, log_std = agent.actor(torch.zeros(3, agent.encoder.out_dim + 7))
    assert float(log_std.max()) <= 2.0
    with torch.no_grad():
        agent.actor.net[-1].bias.fill_(-1e4)
        _, log_std = agent.actor(torch.zeros(3, agent.encoder.out_dim + 7))
    assert float(log_std.min()) >= -10.0


def test_update_metrics_and_gradient_routing() -> None:
    env = TactileSignEnv(image_size=64)
    agent = DrQSACAgent(env.observation_space, env.action_space, tiny_config())
    buf = _filled_buffer(env)
    batch = buf.sample(8)
    target_before = [p.clone() for p in agent.encoder_target.parameters()]
    metrics = agent.update(batch)
    expected = {"critic_loss", "actor_loss", "alpha", "alpha_loss", "q_mean", "batch_reward"}
    assert expected | {"entropy"} <= set(metrics)
    assert all(np.isfinite(v) for v in metrics.values())
    assert metrics["batch_reward"] == pytest.approx(float(batch.step_reward.mean()))
    assert metrics["alpha"] == pytest.approx(0.1, rel=1e-2)
    # Targets move by EMA (tau = 0.01): close to, but not equal to, the old values.
    moved = [
        not torch.equal(a, b)
        for a, b in zip(target_before, agent.encoder_target.parameters(), strict=True)
    ]
    assert any(moved)
    # The actor loss must not reach the encoder: run only the actor step and compare.
    enc_before = [p.clone() for p in agent.encoder.parameters()]
    state = torch.randn(8, agent.encoder.out_dim + 7)
    agent.encoder.zero_grad(set_to_none=True)
    agent.critic.zero_grad(set_to_none=True)
    agent._update_actor_and_alpha(state)
    assert all(p.grad is None for p in agent.encoder.parameters())
    assert all(p.grad is None for p in agent.critic.parameters())
    assert all(
        torch.equal(a, b) for a, b in zip(enc_before, agent.encoder.parameters(), strict=True)
    )


def test_termination_gets_zero_discount_in_the_target() -> None:
    env = TactileSignEnv(image_size=64, terminate_on_wrong=True)
    buf = _filled_buffer(env, steps=60)
    batch = buf.gather(np.flatnonzero(buf.valid))
    terminal = buf.terminated[np.flatnonzero(buf.valid)]
    assert terminal.any()
    assert np.all(batch.discount[terminal] == 0.0)
    assert np.allclose(batch.discount[~terminal], 0.99)


@pytest.mark.parametrize("updates", [30, pytest.param(1000, marks=pytest.mark.slow)])
def test_same_seed_same_updates(updates: int) -> None:
    env = TactileSignEnv(image_size=64)

    def run() -> tuple[DrQSACAgent, list[dict[str, float]]]:
        agent = DrQSACAgent(env.observation_space, env.action_space, tiny_config(seed=5))
        buf = _filled_buffer(env, seed=5)
        return agent, [agent.update(buf.sample(8)) for _ in range(updates)]

    (a, ma), (b, mb) = run(), run()
    assert ma == mb
    _assert_same(a, b)
    c = DrQSACAgent(env.observation_space, env.action_space, tiny_config(seed=6))
    assert not torch.equal(c.actor.net[0].weight, a.actor.net[0].weight)


def _train_rows(out: Path) -> list[dict[str, str]]:
    with open(out / "train.csv", newline="") as fh:
        return [{k: v for k, v in row.items() if k != "sps"} for row in csv.DictReader(fh)]


def test_resume_continues_the_same_run(tmp_path: Path) -> None:
    # Uninterrupted: 152 env steps = 136 updates.
    full = Trainer(tiny_config(tmp_path / "full", total_steps=152))
    full.train()
    full.close()
    # Interrupted after 48 steps (32 updates); a fresh Trainer resumes for 104 more updates.
    part = Trainer(tiny_config(tmp_path / "part", total_steps=48))
    part.train()
    part.close()
    ckpt_path = tmp_path / "part" / "checkpoint.pt"
    assert torch.load(ckpt_path, weights_only=True)["counters"]["updates"] == 32
    resumed = Trainer(tiny_config(tmp_path / "part", total_steps=152), resume=ckpt_path)
    assert resumed.step == 48 and resumed.agent.num_updates == 32
    resumed.train()
    resumed.close()
    assert resumed.agent.num_updates == full.agent.num_updates == 136
    _assert_same(resumed.agent, full.agent)
    assert _train_rows(tmp_path / "part") == _train_rows(tmp_path / "full")
    # Old replay files are cleaned up, and the kept one belongs to the checkpoint.
    replays = list((tmp_path / "part").glob("checkpoint-replay-*.npz"))
    assert [p.name for p in replays] == [load_checkpoint(ckpt_path)["replay_file"]]


def test_corrupt_foreign_and_mismatched_checkpoints(tmp_path: Path) -> None:
    trainer = Trainer(tiny_config(tmp_path / "run", total_steps=24))
    trainer.train()
    trainer.close()
    good = tmp_path / "run" / "checkpoint.pt"
    assert load_checkpoint(good, expected_encoder="ef")["encoder"] == "ef"

    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good.read_bytes()[:1000])
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(os.urandom(4096))
    foreign = tmp_path / "foreign.pt"
    torch.save({"model": torch.zeros(3)}, foreign)
    pickled = tmp_path / "pickled.pt"
    torch.save({"obj": Path("x")}, pickled)  # not loadable with weights_only=True
    for path, match in [
        (truncated, "not a readable"),
        (garbage, "not a readable"),
        (pickled, "not a readable"),
        (foreign, "not a DrQ-SAC checkpoint"),
        (tmp_path / "missing.pt", "does not exist"),
    ]:
        with pytest.raises(ValueError, match=match):
            load_checkpoint(path)
    with pytest.raises(ValueError, match=r"encoder 'ef'.*'csca' was requested"):
        Trainer(tiny_config(tmp_path / "other", encoder="csca"), resume=good)
    old_format = torch.load(good, weights_only=True)
    old_format["version"] = 1
    torch.save(old_format, tmp_path / "v1.pt")
    with pytest.raises(ValueError, match="version 1 encoders flattened"):
        load_checkpoint(tmp_path / "v1.pt")
    # A hand-edited checkpoint whose networks do not match the agent is rejected too.
    data = torch.load(good, weights_only=True)
    data["agent"]["critic"] = {"q1.0.weight": torch.zeros(2, 2)}
    torch.save(data, tmp_path / "edited.pt")
    env = TactileSignEnv(image_size=64)
    agent = DrQSACAgent(env.observation_space, env.action_space, tiny_config())
    with pytest.raises(ValueError, match="does not match"):
        agent.load_state_dict(load_checkpoint(tmp_path / "edited.pt")["agent"])


def test_wrong_image_size_is_a_clear_error() -> None:
    env = TactileSignEnv(image_size=64)
    with pytest.raises(ValueError, match="image_size"):
        DrQSACAgent(env.observation_space, env.action_space, tiny_config(image_size=96))


def test_train_and_evaluate_cli(tmp_path: Path, capsys) -> None:
    out = tmp_path / "cli"
    common = ["--env-id", ENV_ID, "--env-module", "", "--out", str(out), "--no-progress"]
    flags = "--preset cpu-tiny --encoder so --total-steps 40 --random-steps 24"
    train_main([*flags.split(), "--eval-every", "40", "--log-every", "8", *common])
    assert {"train.csv", "episode.csv", "eval.csv", "checkpoint.pt"} <= {
        p.name for p in out.iterdir()
    }
    flags = "--episodes 2 --scenario basic --backend fake --no-progress"
    result = evaluate_main(
        [*flags.split(), "--checkpoint", str(out / "checkpoint.pt"), "--env-module", "",
         "--out", str(out / "eval")]
    )  # fmt: skip
    assert 0.0 <= result["success_rate"] <= 1.0
    assert "| success_rate |" in capsys.readouterr().out
    assert (out / "eval" / "eval.json").is_file()


@pytest.mark.slow
def test_kill_and_resume_in_a_fresh_process(tmp_path: Path) -> None:
    """SIGKILL a CLI run after its first checkpoint; the resumed run ends like an unbroken one."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    flags = (
        "--preset cpu-tiny --encoder ef --env-module tests.fake_envs --hidden-dim 32 "
        "--batch-size 8 --random-steps 16 --total-steps 200 --checkpoint-every 32 "
        "--eval-every 0 --no-progress --device cpu --num-threads 1"
    )
    args = [sys.executable, "-m", "agents.train", "--env-id", ENV_ID, *flags.split()]
    subprocess.run([*args, "--out", str(tmp_path / "full")], cwd=REPO, env=env, check=True)
    proc = subprocess.Popen([*args, "--out", str(tmp_path / "killed")], cwd=REPO, env=env)
    ckpt = tmp_path / "killed" / "checkpoint.pt"
    deadline = time.time() + 300
    while not ckpt.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    step = load_checkpoint(ckpt)["counters"]["updates"]
    assert step < 184  # killed before the end
    subprocess.run(
        [sys.executable, "-m", "agents.train", "--resume", str(ckpt), "--no-progress"],
        cwd=REPO, env=env, check=True,
    )  # fmt: skip
    a = load_checkpoint(tmp_path / "full" / "checkpoint.pt")["agent"]
    b = load_checkpoint(ckpt)["agent"]
    assert a["num_updates"] == b["num_updates"] == 184
    for name in ("encoder", "critic", "actor", "encoder_target", "critic_target"):
        for key in a[name]:
            assert torch.equal(a[name][key], b[name][key]), f"{name}.{key}"


def test_config_field_names_match_cli_flags() -> None:
    from agents.train import build_parser

    flags = {a.dest for a in build_parser()._actions}
    assert {f.name for f in dataclasses.fields(TrainConfig)} <= flags


def test_random_action_repeat_holds_each_exploration_action(tmp_path: Path) -> None:
    def random_phase_actions(repeat: int) -> list[np.ndarray]:
        config = tiny_config(tmp_path / str(repeat), random_steps=24, total_steps=24)
        trainer = Trainer(dataclasses.replace(config, random_action_repeat=repeat))
        try:
            trainer.train()
            buf = trainer.replay
            # One array of actions per episode, in step order (a slot per frame, the slot of
            # an episode's last frame holds no transition).
            episodes, current = [], []
            for slot in range(24 + trainer.episode + 1):
                if buf.valid[slot]:
                    current.append(buf.action[slot, 0])
                elif current:
                    episodes.append(np.array(current))
                    current = []
            return episodes
        finally:
            trainer.close()

    held = random_phase_actions(4)
    assert sum(len(e) for e in held) == 24
    for actions in held:
        for start in range(0, len(actions), 4):
            block = actions[start : start + 4]
            assert np.all(block == block[0]), actions
        assert len(set(actions.tolist())) == -(-len(actions) // 4)  # a fresh draw per block
    iid = np.concatenate(random_phase_actions(1))
    assert len(set(iid.tolist())) == 24


def test_proprio_scaling_maps_finite_bounds_to_unit_range() -> None:
    env = TactileSignEnv(image_size=64)

    low = np.array([0.0, -np.inf, -2.0, 1.0, 1.0, 1.0, 1.0], np.float32)
    high = np.array([0.0425, np.inf, 2.0, 1.0, 1.0, 1.0, 1.0], np.float32)  # last four: empty
    obs_space = spaces.Dict(
        {
            **{k: env.observation_space[k] for k in ("segmentation", "tactile")},
            "proprio": spaces.Box(low, high, dtype=np.float32),
        }
    )
    obs, _ = env.reset(seed=0)
    seg = torch.from_numpy(obs["segmentation"][None])
    tac = torch.from_numpy(obs["tactile"][None])
    raw = torch.tensor([[0.0425, 5.0, -1.0, 1.0, 1.0, 1.0, 1.0]])
    states = {}
    for scaling in ("bounds", "none"):
        agent = DrQSACAgent(obs_space, env.action_space, tiny_config(proprio_scaling=scaling))
        with torch.no_grad():
            states[scaling] = agent._state(agent.encoder, seg, tac, raw)[0, -7:]
    # Finite dims onto [-1, 1]; infinite or zero-width dims pass through unchanged.
    assert torch.allclose(states["bounds"], torch.tensor([1.0, 5.0, -0.5, 1, 1, 1, 1]))
    assert torch.equal(states["none"], raw[0])
    with pytest.raises(ValueError, match="proprio_scaling"):
        tiny_config(proprio_scaling="minmax")

"""DrQ-SAC agent: acting, update mechanics, seeding, checkpoint/resume and bad checkpoints."""

from __future__ import annotations

import csv
import dataclasses
import json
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

from agents import (
    DrQSACAgent,
    ReplayBuffer,
    TrainConfig,
    Trainer,
    evaluate_policy,
    load_agent,
    load_checkpoint,
)
from agents.evaluate import main as evaluate_main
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


@pytest.mark.parametrize("updates", [30, pytest.param(1000, marks=pytest.mark.nightly)])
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


#: Log columns measured with the wall clock: the only ones two equal runs may differ in.
WALL_CLOCK_COLUMNS = frozenset({"sps"})


def log_table(path: Path) -> list[list[str]]:
    """A log CSV as raw rows (header first), without the :data:`WALL_CLOCK_COLUMNS`."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    keep = [i for i, name in enumerate(rows[0]) if name not in WALL_CLOCK_COLUMNS]
    return [[row[i] for i in keep] for row in rows]


def tb_scalars(out: Path) -> dict[str, list[tuple[int, float]]]:
    """TensorBoard scalars of ``out/tb`` as a reader sees them (purged events dropped), by
    tag, without the wall-clock ones."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    if not (out / "tb").is_dir():
        return {}
    acc = EventAccumulator(str(out / "tb"), size_guidance={"scalars": 0})
    acc.Reload()
    return {
        tag: [(e.step, e.value) for e in acc.Scalars(tag)]
        for tag in sorted(acc.Tags()["scalars"])
        if tag.split("/")[-1] not in WALL_CLOCK_COLUMNS
    }


def _differences(a: object, b: object, where: str, ignore: frozenset[str]) -> list[str]:
    """Paths at which two checkpoint payloads differ (tensors compared bit for bit)."""
    if where in ignore:
        return []
    if isinstance(a, torch.Tensor) or isinstance(b, torch.Tensor):
        same = (
            isinstance(a, torch.Tensor)
            and isinstance(b, torch.Tensor)
            and a.dtype == b.dtype
            and a.shape == b.shape
            and torch.equal(a, b)
        )
        return [] if same else [where]
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            return [f"{where} keys {sorted(map(str, a.keys() ^ b.keys()))}"]
        return [d for k in a for d in _differences(a[k], b[k], f"{where}.{k}".lstrip("."), ignore)]
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if type(a) is not type(b) or len(a) != len(b):
            return [where]
        pairs = enumerate(zip(a, b, strict=True))
        return [d for i, (x, y) in pairs for d in _differences(x, y, f"{where}[{i}]", ignore)]
    same = type(a) is type(b) and (a == b or (a != a and b != b))  # NaN equals NaN here
    return [] if same else [f"{where}: {a!r} != {b!r}"]


def assert_same_checkpoint(a: dict, b: dict, ignore: tuple[str, ...] = ()) -> None:
    """Two checkpoints are equal in everything (weights, optimiser state, counters, RNG
    states, replay file name, pending update-metric means) but the output folder they were
    made for and the dotted paths in ``ignore`` (e.g. ``"rng.python"``)."""
    a = {**a, "config": {**a["config"], "out": None}}
    b = {**b, "config": {**b["config"], "out": None}}
    diff = _differences(a, b, "", frozenset(ignore))
    assert not diff, f"{len(diff)} checkpoint entries differ, e.g. {diff[:5]}"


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
    for kind in ("train", "episode"):
        assert log_table(tmp_path / "part" / f"{kind}.csv") == log_table(
            tmp_path / "full" / f"{kind}.csv"
        )
    # Old replay files are cleaned up, and the kept one belongs to the checkpoint.
    replays = list((tmp_path / "part").glob("checkpoint-replay-*.npz"))
    assert [p.name for p in replays] == [load_checkpoint(ckpt_path)["replay_file"]]


class _Crash(Exception):
    pass


def test_a_run_that_dies_after_its_checkpoint_resumes_with_exact_logs(tmp_path: Path) -> None:
    """The rows (and TensorBoard events) a run logs between its last checkpoint and its death
    are cut on resume and logged again: the logs equal an unbroken run's, not a repeat."""
    # Train rows every 5 steps, checkpoints every other episode end (16 steps): the checkpoint
    # at 32 holds update means not yet logged (steps 31-32), and the crash at 45 follows train
    # rows at 35, 40 and 45 and an episode row at 40.
    config = tiny_config(
        tmp_path / "full",
        total_steps=64,
        log_every=5,
        checkpoint_every=16,
        tensorboard=True,
        encoder_kwargs={"num_filters": 8},
    )
    full = Trainer(config)
    full.train()
    full.close()
    broken = Trainer(dataclasses.replace(config, out=str(tmp_path / "broken")))
    real_step = broken.env.step

    def step(action: np.ndarray):  # dies right after the 45th step's rows are logged
        if broken.step == 45:
            raise _Crash
        return real_step(action)

    broken.env.step = step
    with pytest.raises(_Crash):
        broken.train()
    broken.close()  # files closed: what was logged after the checkpoint is all on disk
    ckpt = tmp_path / "broken" / "checkpoint.pt"
    assert load_checkpoint(ckpt)["counters"]["step"] == 32
    assert [r[0] for r in log_table(tmp_path / "broken" / "train.csv")][-3:] == ["35", "40", "45"]
    resumed = Trainer(dataclasses.replace(config, out=str(tmp_path / "broken")), resume=ckpt)
    resumed.train()
    resumed.close()
    for kind in ("train", "episode"):
        rows = log_table(tmp_path / "broken" / f"{kind}.csv")
        assert rows == log_table(tmp_path / "full" / f"{kind}.csv"), kind
    scalars = tb_scalars(tmp_path / "full")
    assert scalars["train/critic_loss"][-1][0] == 60
    assert tb_scalars(tmp_path / "broken") == scalars
    assert_same_checkpoint(
        load_checkpoint(ckpt), load_checkpoint(tmp_path / "full" / "checkpoint.pt")
    )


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
    flags = "--episodes 8 --seed 123 --scenario basic --backend fake --no-progress"
    result = evaluate_main(
        [*flags.split(), "--checkpoint", str(out / "checkpoint.pt"), "--env-module", "",
         "--out", str(out / "eval")]
    )  # fmt: skip
    # The same eight episodes played by hand (episode i resets with seed 123 + i).
    env = TactileSignEnv(image_size=64)
    agent = load_agent(out / "checkpoint.pt", env, device="cpu")
    returns, successes = [], 0
    for i in range(8):
        obs, _ = env.reset(seed=123 + i)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(agent.act(obs, eval=True))
            total, done = total + reward, terminated or truncated
        returns.append(total)
        successes += info["success"]
    assert result["success_rate"] == successes / 8
    assert result["mean_return"] == pytest.approx(np.mean(returns), abs=1e-12)
    assert result["std_return"] == pytest.approx(np.std(returns), abs=1e-12)
    assert result["episodes"] == 8 and result["mean_length"] == 8
    assert "| success_rate |" in capsys.readouterr().out
    saved = json.loads((out / "eval" / "eval.json").read_text())
    assert saved["result"] == result


class _SignReader:
    """Answers the fake env from its tactile image: the blob's half (``flip``: the other)."""

    def __init__(self, flip: bool = False) -> None:
        self.flip = flip

    def act(self, obs: dict[str, np.ndarray], eval: bool = True) -> np.ndarray:
        tactile = obs["tactile"][0].astype(np.float64)
        right = tactile[:, 32:].sum() > tactile[:, :32].sum()
        return np.array([1.0 if right != self.flip else -1.0], np.float32)


def test_evaluate_policy_counts_outcomes_exactly() -> None:
    env = TactileSignEnv(image_size=64, terminate_on_wrong=True)
    perfect = evaluate_policy(_SignReader(), env, episodes=5, seed=0)
    assert perfect["success_rate"] == 1.0 and perfect["dropped_rate"] == 0.0
    assert perfect["mean_return"] == 8.0 and perfect["mean_length"] == 8.0
    wrong = evaluate_policy(_SignReader(flip=True), env, episodes=5, seed=0)
    assert wrong["success_rate"] == 0.0 and wrong["dropped_rate"] == 1.0  # ends at step 1
    assert wrong["mean_return"] == 0.0 and wrong["mean_length"] == 1.0


@pytest.mark.slow
def test_kill_and_resume_in_a_fresh_process(tmp_path: Path) -> None:
    """SIGKILL a CLI run after its first checkpoint; the resumed run ends like an unbroken one:
    same checkpoint (weights, optimisers, counters, RNG streams) and the same CSV logs."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    flags = (
        "--preset cpu-tiny --encoder ef --env-module tests.fake_envs --hidden-dim 32 "
        "--batch-size 8 --random-steps 16 --total-steps 200 --checkpoint-every 32 "
        "--log-every 10 --eval-every 0 --no-progress --device cpu --num-threads 1"
    )
    args = [sys.executable, "-m", "agents.train", "--env-id", ENV_ID, *flags.split()]
    subprocess.run([*args, "--out", str(tmp_path / "full")], cwd=REPO, env=env, check=True)
    proc = subprocess.Popen([*args, "--out", str(tmp_path / "killed")], cwd=REPO, env=env)
    ckpt = tmp_path / "killed" / "checkpoint.pt"
    episodes = tmp_path / "killed" / "episode.csv"

    def logged_past_the_first_checkpoint() -> bool:  # at step 32; the next one is at 64
        if not (ckpt.exists() and episodes.exists()):
            return False
        with open(episodes, newline="") as fh:  # possibly mid-write: a torn row matches nothing
            return any(row[:1] in (["40"], ["48"], ["56"]) for row in csv.reader(fh))

    deadline = time.time() + 300
    while not logged_past_the_first_checkpoint() and time.time() < deadline:
        if proc.poll() is not None:
            break
        time.sleep(0.01)
    # Killed with rows logged after its checkpoint: the resumed run must not repeat them.
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    updates = load_checkpoint(ckpt)["counters"]["updates"]
    assert proc.returncode == -signal.SIGKILL and updates < 184  # killed before the end
    subprocess.run(
        [sys.executable, "-m", "agents.train", "--resume", str(ckpt), "--no-progress"],
        cwd=REPO, env=env, check=True,
    )  # fmt: skip
    a, b = load_checkpoint(tmp_path / "full" / "checkpoint.pt"), load_checkpoint(ckpt)
    assert a["agent"]["num_updates"] == b["agent"]["num_updates"] == 184
    # Python's and numpy's global RNGs are seeded per process; no training stream uses them.
    assert_same_checkpoint(a, b, ignore=("rng.python", "rng.numpy"))
    for kind in ("train", "episode"):
        assert log_table(tmp_path / "killed" / f"{kind}.csv") == log_table(
            tmp_path / "full" / f"{kind}.csv"
        ), kind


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


def test_resuming_a_finished_run_changes_nothing(tmp_path: Path) -> None:
    # A resume from the last checkpoint of a run that reached total_steps steps nothing and
    # saves the same checkpoint (the in-process env's next episode is not started early).
    config = tiny_config(tmp_path / "run", total_steps=24, save_replay=True)
    first = Trainer(config)
    first.train()
    first.close()
    ckpt = tmp_path / "run" / "checkpoint.pt"
    before = load_checkpoint(ckpt)
    again = Trainer(config, resume=ckpt)
    again.train()
    again.close()
    assert_same_checkpoint(before, load_checkpoint(ckpt), ignore=("rng.python", "rng.numpy"))

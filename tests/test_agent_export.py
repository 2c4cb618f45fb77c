"""Released weights (agents.export): a tiny trained run exported to float16, loaded and
evaluated, acts as its checkpoint does within float16 rounding; the file is verified on load
like a checkpoint; a sweep's best seed of each method is picked and reproduced by one command.

How the actions are compared: the exported agent's deterministic actions must equal, bit for
bit, those of the checkpoint's agent with its encoder and actor weights rounded to float16 and
back (so rounding the weights is the only change), and stay within 0.02 of the checkpoint's
own actions (in [-1, 1]).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from fake_envs import ENV_ID
from test_agent_checkpoint import flip_a_byte_inside

from agents import TrainConfig, Trainer
from agents.evaluate import main as evaluate_main
from agents.export import (
    best_runs,
    export_sweep,
    export_weights,
    is_weights_file,
    load_weights,
    load_weights_agent,
)
from agents.policies import evaluate_policy, load_agent

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A cpu-tiny run of a few dozen steps on the fake env; its checkpoint."""
    out = tmp_path_factory.mktemp("run")
    config = TrainConfig(
        **{
            **dict(
                image_size=64, pad=4, hidden_dim=64, batch_size=16, replay_capacity=1_000,
                tensorboard=False,
            ),
            "env_id": ENV_ID, "env_module": "", "encoder": "csca", "random_steps": 16,
            "total_steps": 48, "eval_every": 0, "log_every": 16, "checkpoint_every": 48,
            "progress": False, "device": "cpu", "save_replay": False, "out": str(out),
        }
    )  # fmt: skip
    trainer = Trainer(config)
    try:
        trainer.train()
    finally:
        trainer.close()
    return out / "checkpoint.pt"


def _observations(env: gym.Env, n: int) -> list[dict[str, Any]]:
    obs, _ = env.reset(seed=3)
    out = [obs]
    rng = np.random.default_rng(0)
    while len(out) < n:
        obs, _, term, trunc, _ = env.step(rng.uniform(-1, 1, env.action_space.shape))
        out.append(obs)
        if term or trunc:
            obs, _ = env.reset(seed=len(out))
            out.append(obs)
    return out


def test_exported_weights_act_as_the_checkpoint_within_float16_rounding(
    trained: Path, tmp_path: Path
) -> None:
    path = export_weights(trained, tmp_path / "w.pt", {"episodes": 3, "seed": 7})
    assert is_weights_file(path) and not is_weights_file(trained)
    assert path.stat().st_size < trained.stat().st_size / 2  # no critic, targets, optimisers
    weights = load_weights(path)
    assert weights["encoder"] == "csca" and weights["evaluation"]["episodes"] == 3
    env = gym.make(ENV_ID, image_size=64)
    try:
        full = load_agent(trained, env, device="cpu")
        exported = load_weights_agent(weights, env)
        rounded = load_agent(trained, env, device="cpu")
        with torch.no_grad():
            for module in (rounded.encoder, rounded.actor):
                for tensor in module.state_dict().values():
                    if tensor.is_floating_point():
                        tensor.copy_(tensor.half().float())
        observations = _observations(env, 24)
        a_full = np.stack([full.act(o, eval=True) for o in observations])
        a_exported = np.stack([exported.act(o, eval=True) for o in observations])
        a_rounded = np.stack([rounded.act(o, eval=True) for o in observations])
        np.testing.assert_array_equal(a_exported, a_rounded)
        assert np.abs(a_exported - a_full).max() < 0.02
        # The recorded evaluation is the command line's default: one command, same numbers.
        result = evaluate_main(["--checkpoint", str(path), "--no-progress", "--device", "cpu"])
        assert result == evaluate_policy(exported, env, episodes=3, seed=7)
    finally:
        env.close()


def test_a_damaged_weights_file_is_refused_naming_it(trained: Path, tmp_path: Path) -> None:
    path = export_weights(trained, tmp_path / "w.pt")
    flip_a_byte_inside(path)
    with pytest.raises(ValueError, match=r"w.pt is damaged: member '.*' does not match"):
        load_weights(path)
    with pytest.raises(ValueError, match="not an exported weights file"):
        torch.save({"format": "other"}, tmp_path / "x.pt")
        load_weights(tmp_path / "x.pt")


def test_the_best_seed_of_each_method_is_exported_with_its_row(
    trained: Path, tmp_path: Path
) -> None:
    """best_runs picks by basic success on the training engine (then the mean over the
    scenarios there, then the lower seed); the manifest names the file and the command."""

    def run(method: str, seed: int) -> dict[str, Any]:
        return {"id": f"train-sapien-{method}-s{seed}", "method": method, "seed": seed,
                "status": "ok", "checkpoint": str(trained)}  # fmt: skip

    def ev(method: str, seed: int, scenario: str, rate: float, backend: str = "sapien"):
        return {
            "train_id": f"train-sapien-{method}-s{seed}", "train_backend": "sapien",
            "backend": backend, "scenario": scenario, "episodes": 20, "eval_seed": 10_000,
            "variation": "trial", "status": "ok", "summary": {"success_rate": rate},
        }  # fmt: skip

    results = {
        "train_backend": "sapien",
        "train_sets": ["sapien"],
        "runs": [run("DRQ-CMA", 0), run("DRQ-CMA", 1), run("DRQ-CMA", 2), run("DRQ-EF", 0)],
        "evaluations": [
            ev("DRQ-CMA", 0, "basic", 0.8), ev("DRQ-CMA", 0, "varied", 0.1),
            ev("DRQ-CMA", 1, "basic", 0.8), ev("DRQ-CMA", 1, "varied", 0.4),
            ev("DRQ-CMA", 2, "basic", 0.7), ev("DRQ-CMA", 2, "basic", 1.0, backend="pybullet"),
            ev("DRQ-EF", 0, "basic", 0.5),
        ],
    }  # fmt: skip
    picks = best_runs(results)
    assert {m: p["run"]["seed"] for m, p in picks.items()} == {"DRQ-CMA": 1, "DRQ-EF": 0}
    (tmp_path / "results.json").write_text(json.dumps(results))
    manifest = export_sweep(tmp_path)
    entry = manifest["methods"]["DRQ-CMA"]
    assert entry["seed"] == 1 and entry["success_rate"] == 0.8
    assert entry["evaluation"] == {
        "backend": "sapien", "scenario": "basic", "episodes": 20, "seed": 10_000,
        "variation": "trial",
    }  # fmt: skip
    assert entry["command"].endswith(f"--checkpoint {tmp_path / 'weights' / 'DRQ-CMA.pt'}")
    assert load_weights(tmp_path / "weights" / "DRQ-CMA.pt")["source"]["seed"] == 1
    saved = json.loads((tmp_path / "weights" / "manifest.json").read_text())
    assert saved["methods"]["DRQ-EF"]["bytes"] > 0


def test_the_cpu_sweep_records_every_training_setting(tmp_path: Path) -> None:
    """results.json of the cpu preset holds the resolved TrainConfig of its runs (the
    exploration settings of its training preset included), its gel model and scenarios."""
    from benchmarks.grasp.presets import get_sweep_preset
    from benchmarks.grasp.sweep import Sweep

    results = Sweep(get_sweep_preset("cpu"), tmp_path, "sapien", ["sapien"]).collect()
    config = TrainConfig.from_dict(results["train_config"])  # every field, valid
    assert config.std_cap_schedule == "linear(0.3,0.03,1500)" and config.target_entropy == -3
    assert (config.random_action_repeat, config.total_steps, config.batch_size) == (8, 4500, 32)
    assert results["preset"]["gel_model"] == "indentation"
    assert "varied" in results["preset"]["scenarios"]
    assert {e["policy"] for e in results["evaluations"]} >= {"blind", "scripted", "DRQ-CMA"}

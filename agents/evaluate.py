"""Evaluate a trained DrQ-SAC policy (deterministic actions) and report outcome rates.

CLI::

    python -m agents.evaluate --checkpoint runs/x/checkpoint.pt --episodes 20 \
        --scenario basic --backend pybullet [--out runs/x/eval]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from tactile_core.evaluation import evaluate

__all__ = ["OUTCOME_FLAGS", "evaluate_policy", "load_agent", "main"]

#: Boolean ``info`` keys reported at an episode's end; their means become ``<flag>_rate``.
OUTCOME_FLAGS = ("success", "dropped", "broken", "sim_error")


def evaluate_policy(
    policy: Any, env: gym.Env, episodes: int, seed: int = 0, progress: bool = False
) -> dict[str, float]:
    """Mean return / length and ``<flag>_rate`` over ``episodes`` seeded episodes of
    ``policy.act(obs, eval=True)`` (deterministic actions).

    Episode ``i`` resets with seed ``seed + i``, so two evaluations with the same seed see the
    same initial states. The episode loop is the library's one
    (:func:`tactile_core.evaluation.evaluate`), which works on any env.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    with tqdm(total=episodes, desc="eval", disable=not progress, leave=False) as bar:
        records = evaluate(
            env,
            lambda obs: policy.act(obs, eval=True),
            episodes,
            seed,
            progress=lambda _record: bar.update(),
        )
    returns = [r.episode_return for r in records]
    out = {
        "episodes": float(episodes),
        "mean_return": float(np.mean(returns)),
        "std_return": float(np.std(returns)),
        "mean_length": float(np.mean([r.steps for r in records])),
    }
    out.update(
        {f"{f}_rate": float(np.mean([r.outcome == f for r in records])) for f in OUTCOME_FLAGS}
    )
    return out


def load_agent(checkpoint: str | Path | dict[str, Any], env: gym.Env, device: str = "auto") -> Any:
    """The agent saved in ``checkpoint`` (a path, or a dict from ``load_checkpoint``), built for
    ``env``'s spaces (ValueError if the file is corrupt, foreign, or for other shapes)."""
    from agents.checkpoint import load_checkpoint
    from agents.config import TrainConfig
    from agents.drq_sac import DrQSACAgent

    ckpt = checkpoint if isinstance(checkpoint, dict) else load_checkpoint(checkpoint)
    config = TrainConfig.from_dict({**ckpt["config"], "device": device})
    agent = DrQSACAgent(env.observation_space, env.action_space, config)
    agent.load_state_dict(ckpt["agent"])
    return agent


def _markdown(rows: dict[str, float], title: str) -> str:
    lines = [f"### {title}", "", "| metric | value |", "|---|---|"]
    lines += [f"| {k} | {v:.4g} |" for k, v in rows.items()]
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> dict[str, float]:
    """CLI entry point; prints a Markdown table and optionally writes JSON/MD to ``--out``."""
    from agents.checkpoint import load_checkpoint
    from agents.config import TrainConfig
    from agents.train import make_env

    parser = argparse.ArgumentParser(
        prog="python -m agents.evaluate",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--checkpoint", required=True, help="checkpoint.pt written by training")
    parser.add_argument("--episodes", type=int, default=20, help="evaluation episodes")
    parser.add_argument("--scenario", help="scenario (default: the training one)")
    parser.add_argument("--backend", help="physics backend (default: the training one)")
    parser.add_argument("--env-id", help="gymnasium id (default: the training one)")
    parser.add_argument("--env-module", help="module that registers the env id")
    parser.add_argument("--env-kwargs", type=json.loads, help="extra env kwargs as JSON")
    parser.add_argument("--seed", type=int, default=10_000, help="seed of the first episode")
    parser.add_argument("--device", default="auto", help="auto, cpu or cuda")
    parser.add_argument("--out", help="directory for eval.json / eval.md")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")

    try:
        ckpt = load_checkpoint(args.checkpoint)
        overrides = {
            "scenario": args.scenario,
            "backend": args.backend,
            "env_id": args.env_id,
            "env_module": args.env_module,
            "env_kwargs": args.env_kwargs,
            "device": args.device,
        }
        data = {**ckpt["config"], **{k: v for k, v in overrides.items() if v is not None}}
        config = TrainConfig.from_dict(data)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    env = make_env(config)
    agent = load_agent(ckpt, env, device=config.device)
    result = evaluate_policy(agent, env, args.episodes, args.seed, progress=not args.no_progress)
    env.close()
    title = f"{config.encoder} on {config.env_id} ({config.backend}/{config.scenario})"
    table = _markdown(result, title)
    print(table)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        meta = {"checkpoint": str(args.checkpoint), "config": config.to_dict()}
        (out / "eval.json").write_text(json.dumps({**meta, "result": result}, indent=2))
        (out / "eval.md").write_text(table)
    return result


if __name__ == "__main__":
    main()

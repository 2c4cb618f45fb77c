"""Evaluate a trained DrQ-SAC policy (deterministic actions) and report outcome rates.

The command line over :func:`agents.policies.load_agent` and
:func:`agents.policies.evaluate_policy`.

CLI::

    python -m agents.evaluate --checkpoint runs/x/checkpoint.pt --episodes 20 \
        --scenario basic --backend pybullet [--out runs/x/eval]
    python -m agents.evaluate --checkpoint benchmarks/results/cpu/weights/DRQ-CMA.pt

``--checkpoint`` also takes an exported weights file (:mod:`agents.export`): the evaluation it
records (backend, scenario, episodes, first seed, variation) is then the default of each of
those flags, so the bare command reproduces the row of the table the weights were released
for.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

# Only what parsing and checking the arguments needs: `--help` and a mistake on the command
# line answer without importing torch or an engine (the checkpoint, networks and env are
# imported in _run, after the cheap checks).
from agents.cli import (
    ArgumentParser,
    check_checkpoint_path,
    check_device,
    check_env,
    check_writable_dir,
    int_at_least,
    lazy_attributes,
    simulation_errors,
    user_errors,
)
from agents.config import TrainConfig, parse_json_dict

if TYPE_CHECKING:
    from agents.policies import OUTCOME_FLAGS, evaluate_policy, load_agent

#: The library lives in agents.policies; these names stay importable from here for callers
#: written before the split (loaded on first use, see __getattr__).
_FROM_POLICIES = ("OUTCOME_FLAGS", "evaluate_policy", "load_agent")

__all__ = [
    "OUTCOME_FLAGS",
    "build_parser",
    "console_main",
    "evaluate_policy",
    "load_agent",
    "main",
]


__getattr__ = lazy_attributes(__name__, dict.fromkeys(_FROM_POLICIES, "agents.policies"), globals())


def _markdown(rows: dict[str, float], title: str) -> str:
    lines = [f"### {title}", "", "| metric | value |", "|---|---|"]
    lines += [f"| {k} | {v:.4g} |" for k, v in rows.items()]
    return "\n".join(lines) + "\n"


def build_parser() -> argparse.ArgumentParser:
    """The ``python -m agents.evaluate`` argument parser (errors are one line, exit code 2)."""
    parser = ArgumentParser(
        prog="python -m agents.evaluate",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--checkpoint",
        required=True,
        help="checkpoint.pt written by training, or a weights file from agents.export",
    )
    parser.add_argument(
        "--episodes",
        type=int_at_least(1),
        help="evaluation episodes (>= 1; default 20, or the weights file's)",
    )
    parser.add_argument("--scenario", help="scenario (default: the training one)")
    parser.add_argument("--backend", help="physics backend (default: the training one)")
    parser.add_argument("--env-id", help="gymnasium id (default: the training one)")
    parser.add_argument("--env-module", help="module that registers the env id")
    parser.add_argument(
        "--env-kwargs", type=parse_json_dict, metavar="JSON", help="extra env kwargs as JSON"
    )
    parser.add_argument(
        "--seed",
        type=int_at_least(0),
        help="seed of the first episode (>= 0; default 10000, or the weights file's)",
    )
    parser.add_argument("--device", default="auto", help="auto, cpu or cuda")
    parser.add_argument("--out", help="directory for eval.json / eval.md")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    return parser


def main(argv: Sequence[str] | None = None) -> dict[str, float]:
    """CLI entry point; prints a Markdown table and optionally writes JSON/MD to ``--out``.

    A user error (ValueError, OSError: a bad flag; a missing, damaged or non-finite checkpoint)
    is one line and exit code 2.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    with user_errors(parser), simulation_errors(parser):
        return _run(args)


def console_main() -> None:
    """The ``tactile-evaluate`` console script: :func:`main`, exit code 0 on success."""
    main()
    sys.exit(0)


def _run(args: argparse.Namespace) -> dict[str, float]:
    # Checked before anything slow (checkpoint, env, networks, episodes).
    out = check_writable_dir(args.out) if args.out else None
    check_device(args.device)
    check_checkpoint_path(args.checkpoint, "--checkpoint")
    from agents.checkpoint import load_checkpoint
    from agents.export import is_weights_file, load_weights

    weights = load_weights(args.checkpoint) if is_weights_file(args.checkpoint) else None
    ckpt = weights if weights is not None else load_checkpoint(args.checkpoint)
    # An exported weights file records the evaluation it was released for: its defaults.
    row = weights["evaluation"] if weights is not None else {}
    episodes = args.episodes if args.episodes is not None else int(row.get("episodes", 20))
    seed = args.seed if args.seed is not None else int(row.get("seed", 10_000))
    env_kwargs = args.env_kwargs
    if row.get("variation") is not None and "variation" not in (env_kwargs or {}):
        env_kwargs = {**ckpt["config"].get("env_kwargs", {}), **(env_kwargs or {})}
        env_kwargs["variation"] = row["variation"]
    overrides = {
        "scenario": args.scenario or row.get("scenario"),
        "backend": args.backend or row.get("backend"),
        "env_id": args.env_id,
        "env_module": args.env_module,
        "env_kwargs": env_kwargs,
        "device": args.device,
    }
    data = {**ckpt["config"], **{k: v for k, v in overrides.items() if v is not None}}
    config = TrainConfig.from_dict(data)
    check_env(config.env_id, config.env_module, config.env_make_kwargs())
    from agents.export import load_weights_agent
    from agents.policies import evaluate_policy, load_agent
    from agents.training import make_env

    env = make_env(config)
    try:
        if weights is not None:
            agent = load_weights_agent(weights, env, device=config.device)
        else:
            agent = load_agent(ckpt, env, device=config.device)
        result = evaluate_policy(agent, env, episodes, seed, progress=not args.no_progress)
    finally:
        env.close()
    title = f"{config.encoder} on {config.env_id} ({config.backend}/{config.scenario})"
    table = _markdown(result, title)
    print(table)
    if out is not None:
        meta = {"checkpoint": str(args.checkpoint), "config": config.to_dict()}
        (out / "eval.json").write_text(json.dumps({**meta, "result": result}, indent=2))
        (out / "eval.md").write_text(table)
    return result


if __name__ == "__main__":
    main()

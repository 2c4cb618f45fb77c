"""The training command line: ``python -m agents.train`` over :class:`agents.training.Trainer`.

CLI::

    python -m agents.train --preset cpu-small --encoder csca --seed 0 --out runs/x
    python -m agents.train --resume runs/x/checkpoint.pt --total-steps 10000
    python -m agents.train --preset cpu-small --sensors gel_rgb,wrist_rgb,proprio --frame-stack 3
    python -m agents.train --preset cpu-small --num-envs 2 --backends sapien,pybullet

Resuming is exact: periodic checkpoints are taken at episode ends, every episode ``i`` is reset
with a seed derived from ``(seed, i)``, and every random stream (agent generator, replay and
exploration generators, global RNGs) is saved, so a resumed run makes the same updates as an
uninterrupted one. Fields given on the command line override the preset, or with ``--resume``
the checkpoint's config (e.g. a longer ``--total-steps``).

``--num-envs N`` steps N envs in worker processes while the learner updates (see
:mod:`agents.training`); a resume replays each env's episode so far, so it stays exact, and
must keep the checkpoint's ``--num-envs``. ``--backends`` spreads episodes over engines.

``--sensors`` builds the env from other registered sensors; the observation keys the agent reads
are ``--vision-key``, ``--tactile-key`` and ``--proprio-key``, and each one not given next to
``--sensors`` is picked from the env (:func:`keys_from_sensors`). The chosen keys are part of the
saved config.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

# Only what parsing and checking the arguments needs: `--help` and a mistake on the command
# line answer without importing torch or an engine. The checkpoint, the networks and the envs
# are imported in _run, after the arguments have been checked.
from agents import cli
from agents.config import (
    KEY_FIELDS,
    PRESETS,
    TrainConfig,
    add_config_arguments,
    config_from_args,
    get_preset,
)
from agents.malloc import tune_malloc

if TYPE_CHECKING:
    from agents.training import (
        CHECKPOINT_NAME,
        Trainer,
        episode_seed,
        keys_from_sensors,
        make_env,
    )

#: The library lives in agents.training; these names stay importable from here for callers
#: written before the split (loaded on first use, see __getattr__).
_FROM_TRAINING = ("CHECKPOINT_NAME", "Trainer", "episode_seed", "keys_from_sensors", "make_env")

__all__ = [
    "CHECKPOINT_NAME",
    "Trainer",
    "build_parser",
    "console_main",
    "episode_seed",
    "keys_from_sensors",
    "main",
    "make_env",
]


__getattr__ = cli.lazy_attributes(
    __name__, dict.fromkeys(_FROM_TRAINING, "agents.training"), globals()
)


def build_parser() -> argparse.ArgumentParser:
    """The ``python -m agents.train`` argument parser (errors are one line, exit code 2)."""
    parser = cli.ArgumentParser(
        prog="python -m agents.train",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--preset", choices=sorted(PRESETS), default="paper", help="named base configuration"
    )
    parser.add_argument("--resume", help="checkpoint to continue (its config is the base)")
    parser.add_argument(
        "--print-config", action="store_true", help="print the resolved config and exit"
    )
    parser.add_argument(
        "--no-malloc-tuning",
        action="store_true",
        help="leave glibc malloc at its defaults (see agents.malloc; tuning is ~1.3x faster)",
    )
    add_config_arguments(parser)
    return parser


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """CLI entry point. A user error (ValueError, OSError: a bad flag, a missing, damaged or
    malformed checkpoint, a full disk) is one line and exit code 2; a simulation that fails
    while an episode starts is one line and exit code 1 (the last checkpoint stays valid)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    with cli.user_errors(parser), cli.simulation_errors(parser):
        return _run(args)


def console_main() -> None:
    """The ``tactile-train`` console script: :func:`main`, exit code 0 on success."""
    main()
    sys.exit(0)


def _run(args: argparse.Namespace) -> dict[str, Any]:
    if args.resume:
        cli.check_checkpoint_path(args.resume, "--resume")
        from agents.checkpoint import check_resume_state, load_checkpoint

        ckpt = load_checkpoint(args.resume)
        # Before the config is used: counters and RNG states a resume could not restore.
        check_resume_state(ckpt, args.resume)
        base = TrainConfig.from_dict(ckpt["config"])
    else:
        base = get_preset(args.preset)
    config = config_from_args(args, base)
    # Checked before anything slow (env, networks, replay): names, keywords, device, --out.
    cli.check_env(config.env_id, config.env_module, config.env_make_kwargs())
    cli.check_encoder_kwargs(config.encoder, config.encoder_kwargs)
    given = vars(args)
    derive = [k for k in KEY_FIELDS if "sensors" in given and k not in given]
    if args.print_config:
        for f in dataclasses.fields(config):
            note = "  # picked from the env's sensors at start" if f.name in derive else ""
            print(f"{f.name} = {getattr(config, f.name)!r}{note}")
        return {}
    cli.check_device(config.device)
    cli.check_writable_dir(config.out)
    if not args.no_malloc_tuning:
        tune_malloc()  # a command line owns its process; see agents.malloc
    from agents.training import Trainer

    trainer = Trainer(config, resume=args.resume, derive_keys=derive)
    try:
        return trainer.train()
    finally:
        trainer.close()


if __name__ == "__main__":
    main()

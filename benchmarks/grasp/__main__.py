"""The paper's experiment in one command.

    python -m benchmarks.grasp --preset smoke --backend pybullet --out results/smoke

trains DRQ-CMA, DRQ-EF, DRQ-LF and DRQ-SO on ``basic``, evaluates them and the scripted baseline
on ``basic``, ``random_move`` and ``more_objects`` on every backend, and writes results.json,
results.md, batch_reward.png, success_rate.png and videos/*.gif into ``--out``. Running the same
command again resumes an interrupted sweep.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from dataclasses import replace
from pathlib import Path

import tactile_core as tc
from agents.cli import ArgumentParser, check_writable_dir, int_at_least, user_errors
from tactile_core.sensors.gel_depth import GEL_MODELS

from .presets import PRESETS, get_sweep_preset
from .report import write_report
from .sweep import Sweep


def main(argv: list[str] | None = None) -> int:
    """CLI entry point. A user error (ValueError, OSError) is one line and exit code 2."""
    parser = ArgumentParser(
        prog="python -m benchmarks.grasp",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--preset", default="smoke", choices=sorted(PRESETS))
    parser.add_argument(
        "--backend", default=None, help="backend that training runs on (default: the preset's)"
    )
    parser.add_argument(
        "--eval-backends",
        nargs="+",
        default=None,
        help="backends to evaluate on (default: all registered)",
    )
    parser.add_argument("--out", default=None, help="results folder (default results/PRESET)")
    parser.add_argument(
        "--gel-model",
        choices=GEL_MODELS,
        default=None,
        help="the env's tactile image and reward in training and evaluation (default: the "
        "preset's, indentation; proximity: the paper's, that of every sweep before #15)",
    )
    parser.add_argument(
        "--workers", type=int_at_least(1), default=None, help="parallel local processes (>= 1)"
    )
    parser.add_argument(
        "--ray-address", default=None, help="run jobs on this Ray cluster (optional extra 'ray')"
    )
    parser.add_argument(
        "--no-retry-failed", action="store_true", help="on resume, keep failed jobs as failed"
    )
    parser.add_argument(
        "--report-only",
        action="store_true",
        help="only regenerate tables and plots from results.json",
    )
    args = parser.parse_args(argv)
    with user_errors(parser):
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    out = args.out or f"results/{args.preset}"
    if args.report_only:
        if not (Path(out) / "results.json").is_file():
            raise ValueError(
                f"--report-only: {out}/results.json does not exist; run the sweep into "
                f"--out {out} first"
            )
        for path in write_report(out):
            print(path)
        return 0
    # Checked before any job starts: names, the worker count and the results folder.
    names = tc.backend_names()
    preset = get_sweep_preset(args.preset)
    backend = args.backend or preset.backend
    flags = [("--backend", backend), *(("--eval-backends", b) for b in args.eval_backends or [])]
    for flag, name in flags:
        if name not in names:
            raise ValueError(f"{flag}: unknown backend {name!r}; valid names: {', '.join(names)}")
    if args.ray_address and importlib.util.find_spec("ray") is None:
        raise ValueError("--ray-address needs Ray: pip install 'tactile-grasp[ray]'")
    if args.workers is not None:
        preset = replace(preset, workers=args.workers)
    if args.gel_model is not None:
        preset = replace(preset, gel_model=args.gel_model)
    check_writable_dir(out)
    sweep = Sweep(
        preset,
        out,
        backend,
        args.eval_backends or names,
        ray_address=args.ray_address,
        retry_failed=not args.no_retry_failed,
    )
    sweep.run()
    paths = write_report(out)
    print("\nResults:")
    for path in paths:
        print(f"  {path}")
    print(f"  {out}/results.json, {out}/videos/")
    return 0


if __name__ == "__main__":
    sys.exit(main())

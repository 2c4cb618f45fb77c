"""The paper's experiment in one command.

    python -m benchmarks.grasp --preset smoke --backend pybullet --out results/smoke

trains DRQ-CMA, DRQ-EF, DRQ-LF and DRQ-SO on ``basic``, evaluates them and the scripted baseline
on ``basic``, ``random_move`` and ``more_objects`` on every backend, and writes results.json,
results.md, batch_reward.png, success_rate.png and videos/*.gif into ``--out``. Running the same
command again resumes an interrupted sweep.
"""

from __future__ import annotations

import argparse
import sys

import tactile_core as tc

from .presets import PRESETS, get_sweep_preset
from .report import write_report
from .sweep import Sweep


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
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
    parser.add_argument("--workers", type=int, default=None, help="parallel local processes")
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
    out = args.out or f"results/{args.preset}"
    if args.report_only:
        for path in write_report(out):
            print(path)
        return 0
    names = tc.backend_names()
    preset = get_sweep_preset(args.preset)
    backend = args.backend or preset.backend
    for name in [backend, *(args.eval_backends or [])]:
        if name not in names:
            parser.error(f"unknown backend {name!r}; valid names: {', '.join(names)}")
    if args.workers is not None:
        from dataclasses import replace

        preset = replace(preset, workers=args.workers)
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

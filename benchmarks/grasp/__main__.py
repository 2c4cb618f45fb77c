"""The paper's experiment in one command.

    python -m benchmarks.grasp --preset smoke --backend pybullet --out results/smoke

trains DRQ-CMA, DRQ-EF, DRQ-LF and DRQ-SO on ``basic``, evaluates them and the scripted baseline
on ``basic``, ``random_move`` and ``more_objects`` on every backend, and writes results.json,
results.md, batch_reward.png, success_rate.png and videos/*.gif into ``--out``. Running the same
command again resumes an interrupted sweep and retries the jobs that failed.

``--reuse DIR`` first takes the jobs another results folder has finished with exactly this
sweep's specs (copied in; see :mod:`benchmarks.grasp.reuse`).

Every job runs in a worker process with a wall-time limit (--job-timeout-s); one sweep at a time
writes into a results folder (a second one is refused). Exit codes: 0 every job finished; 3 the
sweep ran to its end but some jobs failed (listed in results.md and results.json; run the same
command again to retry only those); 2 a user error (one line on stderr, before any job starts).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from dataclasses import replace
from pathlib import Path
from types import ModuleType

from .presets import PRESETS, get_sweep_preset

EXIT_JOBS_FAILED = 3
"""Exit code of a sweep that ran to its end with some jobs failed."""


def _cli_helpers() -> ModuleType:
    """:mod:`agents.cli` (the command lines' shared one-line errors and checks), loaded from
    its file: importing it as ``agents.cli`` would run the ``agents`` package's ``__init__``,
    which imports torch, and ``--help`` or a misspelt flag should answer at once."""
    if "agents.cli" in sys.modules:
        return sys.modules["agents.cli"]
    package = importlib.util.find_spec("agents")  # a top-level find_spec imports nothing
    if package is None or package.origin is None:
        raise ModuleNotFoundError("the agents package is not installed")
    path = Path(package.origin).parent / "cli.py"
    spec = importlib.util.spec_from_file_location("benchmarks.grasp._agents_cli", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def main(argv: list[str] | None = None) -> int:
    """CLI entry point. A user error (ValueError, OSError) is one line and exit code 2; a sweep
    with failed jobs exits with :data:`EXIT_JOBS_FAILED`."""
    from tactile_core.sensors.gel_depth import GEL_MODELS

    cli = _cli_helpers()
    parser = cli.ArgumentParser(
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
        "--workers",
        type=cli.int_at_least(1),
        default=None,
        help="parallel local processes (>= 1)",
    )
    parser.add_argument(
        "--job-timeout-s",
        type=_positive_seconds,
        default=None,
        help="wall-time limit of one job, in seconds: a job past it is killed and recorded as "
        "failed (default: the preset's, smoke 1200, cpu and transfer 10800)",
    )
    parser.add_argument(
        "--ray-address", default=None, help="run jobs on this Ray cluster (optional extra 'ray')"
    )
    parser.add_argument(
        "--no-retry-failed", action="store_true", help="on resume, keep failed jobs as failed"
    )
    parser.add_argument(
        "--reuse",
        metavar="DIR",
        default=None,
        help="first take the finished jobs of another results folder whose specs equal this "
        "sweep's (copied, paths rewritten; e.g. the transfer preset's SAPIEN runs from a cpu "
        "sweep)",
    )
    parser.add_argument(
        "--report-only",
        action="store_true",
        help="only regenerate tables and plots from results.json",
    )
    args = parser.parse_args(argv)
    with cli.user_errors(parser):
        return _run(args, cli)


def _positive_seconds(text: str) -> float:
    """An argparse ``type``: a finite number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds > 0, got {text!r}") from None
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be a number of seconds > 0, got {text!r}")
    return value


def _run(args: argparse.Namespace, cli: ModuleType) -> int:
    import tactile_core as tc

    from .report import write_report
    from .reuse import reuse_finished_jobs
    from .sweep import Sweep, holding_folder

    out = args.out or f"results/{args.preset}"
    if args.report_only:
        if not (Path(out) / "results.json").is_file():
            raise ValueError(
                f"--report-only: {out}/results.json does not exist; run the sweep into "
                f"--out {out} first"
            )
        with holding_folder(Path(out)):  # not while a sweep writes into it
            paths = write_report(out)
        for path in paths:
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
    if args.job_timeout_s is not None:
        preset = replace(preset, job_timeout_s=args.job_timeout_s)
    cli.check_writable_dir(out)
    sweep = Sweep(
        preset,
        out,
        backend,
        args.eval_backends or names,
        ray_address=args.ray_address,
        retry_failed=not args.no_retry_failed,
    )
    with sweep.locked():  # refused here, in one line, if another sweep writes into `out`
        if args.reuse is not None:
            taken = reuse_finished_jobs(sweep, args.reuse)
            print(f"--reuse: took {len(taken)} finished job(s) from {args.reuse}")
        sweep.run()
        paths = write_report(out)
    print("\nResults:")
    for path in paths:
        print(f"  {path}")
    print(f"  {out}/results.json, {out}/videos/")
    failed = sweep.failed()
    if failed:
        print(
            f"\n{len(failed)} job(s) failed (see {out}/results.md); run the same command "
            "again to retry only those.",
            file=sys.stderr,
        )
        return EXIT_JOBS_FAILED
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Fake sweep jobs for the fault tests: importable by name in a sweep's spawned workers
(``Sweep(job_functions={"train": "sweep_fake_jobs:train", "eval": "sweep_fake_jobs:evaluate"})``).

Each job appends its id to the file ``SWEEP_FAKE_LOG`` names, if any (one line per run, so a
job run twice shows twice), and behaves as the ``SWEEP_FAKE`` environment variable tells it
(read in the worker, which inherits the environment): ``SWEEP_FAKE=segv:<job id part>`` kills
the worker running a matching job with SIGSEGV, ``hang:<part>`` sleeps for an hour,
``raise:<part>`` raises ``RuntimeError``; ``SWEEP_FAKE_SLEEP_S`` makes every job sleep first.

Run as a script, ``python tests/sweep_fake_jobs.py OUT`` runs the tiny fake sweep into OUT and
exits as the command line does (2 and one line when the folder is locked).
"""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

FUNCTIONS = {"train": "sweep_fake_jobs:train", "eval": "sweep_fake_jobs:evaluate"}


def _log(spec: dict[str, Any]) -> None:
    path = os.environ.get("SWEEP_FAKE_LOG")
    if path:
        with open(path, "a") as fh:
            fh.write(spec["id"] + "\n")


def _behave(spec: dict[str, Any]) -> None:
    time.sleep(float(os.environ.get("SWEEP_FAKE_SLEEP_S", "0")))
    action, _, part = os.environ.get("SWEEP_FAKE", "").partition(":")
    if not part or part not in spec["id"]:
        return
    if action == "segv":
        os.kill(os.getpid(), signal.SIGSEGV)
    elif action == "hang":
        time.sleep(3600)
    elif action == "raise":
        raise RuntimeError(f"fake failure of {spec['id']}")


def train(spec: dict[str, Any], progress: Any = None) -> dict[str, Any]:
    _log(spec)
    _behave(spec)
    if progress is not None:
        progress(1, 1)
    return {"checkpoint": spec["run_dir"] + "/checkpoint.pt", "curve": {"step": [], "value": []}}


def evaluate(spec: dict[str, Any], progress: Any = None) -> dict[str, Any]:
    _log(spec)
    _behave(spec)
    n = int(spec["episodes"])
    if progress is not None:
        progress(n, n)
    summary = {"success_rate": 1.0, "dropped_rate": 0.0, "broken_rate": 0.0, "episodes": n}
    return {"records": [{"outcome": "success"}] * n, "summary": summary}


def preset(**changes: Any) -> Any:
    """One method, one seed, three scenarios: 1 training and 6 evaluation jobs on sapien,
    each evaluation with a video path (so that every job knows its results folder)."""
    from dataclasses import replace

    from benchmarks.grasp.presets import SweepPreset

    base = SweepPreset(
        name="fake",
        train_preset="cpu-tiny",
        methods=("DRQ-EF",),
        seeds=(0,),
        eval_episodes=1,
        workers=2,
        video=True,
    )
    return replace(base, **changes)


def sweep(out: str | Path, **changes: Any) -> Any:
    from benchmarks.grasp.sweep import Sweep

    return Sweep(preset(**changes), out, "sapien", ["sapien"], job_functions=FUNCTIONS)


if __name__ == "__main__":
    from benchmarks.grasp.sweep import SweepLocked

    sys.path.insert(0, str(Path(__file__).parent))  # the workers import this module by name
    try:
        sweep(sys.argv[1]).run()
    except SweepLocked as err:
        print(f"sweep_fake_jobs: error: {err}", file=sys.stderr)
        sys.exit(2)

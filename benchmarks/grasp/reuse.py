"""Take finished jobs from another results folder into a sweep: ``--reuse DIR``.

Two presets often share jobs (the ``transfer`` preset's SAPIEN training runs are the ``cpu``
preset's, same config). A job is taken only when its whole spec, every field the sweep would
hand to the worker, equals the finished one's once paths inside the other folder are read
relative to it; a job that differs in anything (an override, the trial count, the variation,
the gel model) runs again. Taken jobs are copied (run folder, video), their paths rewritten to
this folder, and their job file records ``reused_from``; the other folder is only read.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .sweep import Sweep

PATH_FIELDS = ("run_dir", "checkpoint", "video_path", "video")
"""Job and result fields that hold paths inside a results folder."""


def _inside(value: Any, folder: Path) -> str | None:
    """The path ``value`` relative to ``folder`` when it names a path inside it, else None."""
    if not isinstance(value, str):
        return None
    try:
        return str(Path(value).resolve().relative_to(folder.resolve()))
    except ValueError:
        return None


def _moved(value: Any, source: Path, target: Path) -> Any:
    """A path inside ``source`` as the same path inside ``target``; anything else unchanged."""
    relative = _inside(value, source)
    return value if relative is None else str(target / relative)


def _same_spec(job: dict[str, Any], done: dict[str, Any], source: Path, target: Path) -> bool:
    # Through JSON: the job file holds lists where the plan holds tuples.
    for key, value in json.loads(json.dumps(job)).items():
        recorded = done.get(key)
        if key in PATH_FIELDS:  # compared inside their own folders
            value, recorded = _inside(value, target) or value, _inside(recorded, source) or recorded
        if value != recorded:
            return False
    return True


def _take(sweep: Sweep, job: dict[str, Any], source: Path) -> bool:
    """Copy one finished job of ``source`` into ``sweep`` if its spec matches; True if taken."""
    path = source / "jobs" / f"{job['id']}.json"
    if sweep.done(job["id"]) is not None or not path.is_file():
        return False
    done = json.loads(path.read_text())
    if done.get("status") != "ok" or not _same_spec(job, done, source, sweep.out):
        return False
    if job["kind"] == "train":
        run_dir = Path(job["run_dir"])
        if run_dir.exists():  # a run of this sweep's own, maybe half done: never overwritten
            return False
        shutil.copytree(done["run_dir"], run_dir)
    video = done.get("video")
    if isinstance(video, str) and Path(video).is_file():
        target = Path(_moved(video, source, sweep.out))
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(video, target)
    result = {k: _moved(v, source, sweep.out) for k, v in done.items() if k not in job}
    sweep.record(job, {**result, "reused_from": str(source)})
    return True


def reuse_finished_jobs(sweep: Sweep, source: str | Path) -> list[str]:
    """Take every finished job of the results folder ``source`` whose spec equals one of
    ``sweep``'s unfinished jobs (training first: an evaluation's spec names its checkpoint).
    Returns the ids taken. Call it while holding the sweep's lock (:meth:`Sweep.locked`)."""
    source = Path(source)
    if not (source / "jobs").is_dir():
        raise ValueError(f"--reuse: {source} holds no jobs/ folder (not a sweep's results)")
    if source.resolve() == sweep.out.resolve():
        raise ValueError(f"--reuse: {source} is this sweep's own results folder")
    taken = [job["id"] for job in sweep.train_jobs() if _take(sweep, job, source)]
    evals = sweep.eval_jobs(sweep.finished_training())
    taken += [job["id"] for job in evals if _take(sweep, job, source)]
    if taken:
        sweep.write_results()
    return taken

"""Plan, run and resume a sweep: train every (method, seed), then evaluate every policy.

Each finished job leaves ``jobs/<id>.json`` in the results folder (written atomically), and
``results.json`` is rebuilt from those files after every job. Re-running the same command skips
the jobs already done and retries the failed ones; a training run cut off mid-way resumes from
its last checkpoint.

Faults stay with the job that had them:

- every job runs in a worker process of its own (``workers`` of them at a time, spawned); a job
  that raises, a worker that dies (a segfault, the OOM killer) and a job that runs past
  ``SweepPreset.job_timeout_s`` (killed) are each recorded as ``failed`` with the reason, a
  fresh worker replaces a lost one, and the other jobs go on;
- one sweep at a time writes into a results folder: :meth:`Sweep.locked` holds a lock on
  ``<out>/.sweep.lock`` (:mod:`filelock`) and a second sweep into the same folder is refused
  at once with :class:`SweepLocked`, so no run folder, log row or job file is written twice.
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib
import importlib.util
import json
import os
import signal
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import asdict, replace
from multiprocessing import get_context
from multiprocessing.connection import Connection
from multiprocessing.connection import wait as wait_any
from pathlib import Path
from typing import Any

from filelock import FileLock, Timeout
from tqdm import tqdm

from tactile_core.base.atomic import atomic_write
from tactile_core.envs.observation import DEFAULT_SENSORS
from tactile_core.sensors import gel_model_entries

from .jobs import eval_job, train_job
from .presets import BASELINES, METHODS, SweepPreset

EVAL_SEED = 10_000
"""First reset seed of evaluation trials (training episodes use other seeds)."""
LOCK_NAME = ".sweep.lock"
"""The lock file a running sweep holds in its results folder."""
JOB_FUNCTIONS: dict[str, str] = {
    "train": "benchmarks.grasp.jobs:train_job",
    "eval": "benchmarks.grasp.jobs:eval_job",
}
"""``module:function`` run by a worker for each job kind (importable in a fresh process)."""
WORKER_START_S = 300.0
"""Time a fresh worker has to start (imports) before a job's own wall-time limit runs."""
PROGRESS_INTERVAL_S = 0.5
"""A worker reports a job's progress at most this often."""

Progress = Callable[[int, int], None]
"""``progress(done, total)``: a job's steps (training) or episodes (evaluation) so far."""


class SweepLocked(ValueError):
    """Another process holds the results folder's lock (a user error: one line, exit 2)."""


@contextlib.contextmanager
def holding_folder(out: Path, lock: FileLock | None = None) -> Iterator[None]:
    """Hold ``out``'s sweep lock (``lock``, or a new one on ``out/.sweep.lock``) or raise
    :class:`SweepLocked` at once, naming the folder."""
    lock = FileLock(out / LOCK_NAME) if lock is None else lock
    try:
        lock.acquire(timeout=0)
    except Timeout as err:
        raise SweepLocked(
            f"--out {out}: another sweep is writing into this folder (it holds "
            f"{out / LOCK_NAME}); wait for it to end or choose another --out"
        ) from err
    try:
        yield
    finally:
        lock.release()


def write_json_atomic(path: Path, data: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    # unique: a temp of its own per write, so that even a stray writer cannot tear a file.
    with atomic_write(path, "w", unique=True) as fh:
        json.dump(data, fh, indent=1)


def failure(error: str, trace: str = "") -> dict[str, Any]:
    """A job's result when it failed: status, a one-line error and, if any, the traceback."""
    return {"status": "failed", "error": error, **({"traceback": trace} if trace else {})}


def run_job(
    kind: str,
    spec: dict[str, Any],
    function: Callable[..., dict[str, Any]] | None = None,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Run one job, turning any exception into a recorded failure. ``function`` defaults to
    this module's ``train_job`` / ``eval_job``; ``progress`` is passed on when given."""
    try:
        fn = function or (train_job if kind == "train" else eval_job)
        result = fn(spec) if progress is None else fn(spec, progress=progress)
        return {"status": "ok", **result}
    except Exception as err:  # a failed run is data, the sweep goes on
        return failure(f"{type(err).__name__}: {err}", traceback.format_exc())


def resolve_function(path: str) -> Callable[..., dict[str, Any]]:
    """``"package.module:name"`` -> the function."""
    module, _, name = path.partition(":")
    function: Callable[..., dict[str, Any]] = getattr(importlib.import_module(module), name)
    return function


def _die_with_parent() -> None:
    """Linux: the kernel kills this worker when the sweep process dies (even by SIGKILL), so
    that no orphan keeps writing into a folder whose lock has been released."""
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL(None, use_errno=True)
        pr_set_pdeathsig = 1
        libc.prctl(pr_set_pdeathsig, signal.SIGKILL, 0, 0, 0)


def _silence_engine_banners() -> None:
    """Import PyBullet with the C-level stdout and stderr pointed at /dev/null: its "pybullet
    build time" line would otherwise be printed once per worker process."""
    if importlib.util.find_spec("pybullet") is None:
        return
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            os.dup2(null.fileno(), 2)
            import pybullet  # noqa: F401

            with contextlib.suppress(OSError, AttributeError):
                ctypes.CDLL(None).fflush(None)  # anything left in C's stdio buffers
    finally:
        for fd, copy in zip((1, 2), saved, strict=True):
            os.dup2(copy, fd)
            os.close(copy)


def _worker_main(conn: Connection, functions: dict[str, str]) -> None:
    """A worker process: run the jobs sent on ``conn`` one at a time until ``None``."""
    _die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C: the sweep process stops us
    _silence_engine_banners()
    last = [0.0]

    def progress(done: int, total: int) -> None:
        now = time.monotonic()
        if now - last[0] >= PROGRESS_INTERVAL_S or done >= total:
            last[0] = now
            conn.send(("progress", int(done), int(total)))

    while True:
        try:
            message = conn.recv()
        except EOFError:
            return
        if message is None:
            return
        kind, spec = message
        last[0] = 0.0
        conn.send(("started",))  # the job's clock starts now, not at the worker's start-up
        conn.send(("done", run_job(kind, spec, resolve_function(functions[kind]), progress)))


def _death(exitcode: int | None) -> str:
    """How a worker process ended, in words."""
    if exitcode is not None and exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exit code {exitcode}"


class _Worker:
    """One spawned worker process, its pipe, and the job it runs."""

    def __init__(self, ctx: Any, functions: dict[str, str], position: int) -> None:
        self.conn, child = ctx.Pipe()
        # Not a daemon: a job may start processes of its own (the trainer's env workers).
        self.process = ctx.Process(target=_worker_main, args=(child, functions), daemon=False)
        self.process.start()
        child.close()
        self.position = position
        self.job: dict[str, Any] | None = None
        self.timeout_s: float | None = None
        self.deadline = float("inf")
        self.bar: Any = None

    def start(self, kind: str, job: dict[str, Any], timeout_s: float | None) -> None:
        self.job = job
        self.timeout_s = timeout_s
        # Until the worker says it started, the clock runs from now, with time for a fresh
        # worker's imports (a busy CPU can take a minute over torch and an engine).
        self.deadline = time.monotonic() + WORKER_START_S + timeout_s if timeout_s else float("inf")
        with contextlib.suppress(OSError):  # a worker that died at start: seen by the poll
            self.conn.send((kind, job))
        self.bar = tqdm(desc=job["id"][-40:], position=self.position, leave=False, mininterval=1.0)

    def idle(self) -> None:
        self.job, self.deadline = None, float("inf")
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def stop(self, grace_s: float = 5.0) -> None:
        """Ask the process to end, kill it if it does not (a job may hang in a C call)."""
        self.idle()
        if self.process.is_alive():
            with contextlib.suppress(OSError):
                self.conn.send(None)
            self.process.join(grace_s)
        self.kill()

    def kill(self) -> None:
        if self.process.is_alive():
            self.process.kill()
        self.process.join()
        self.conn.close()


def train_set_label(names: tuple[str, ...]) -> str:
    """``("sapien", "pybullet")`` -> ``"sapien+pybullet"``: a training set's name in job ids,
    run folders and the transfer table."""
    return "+".join(names)


class Sweep:
    def __init__(
        self,
        preset: SweepPreset,
        out_dir: str | Path,
        train_backend: str,
        eval_backends: Iterable[str],
        ray_address: str | None = None,
        retry_failed: bool = True,
        job_functions: Mapping[str, str] | None = None,
        isolate: bool = True,
    ) -> None:
        """``job_functions``: ``module:function`` per job kind (default :data:`JOB_FUNCTIONS`).
        ``isolate=False`` runs the jobs in this process, one after the other, with this
        module's ``train_job`` / ``eval_job``: for a debugger, with no wall-time limit and no
        protection from a crash."""
        self.preset = preset
        self.out = Path(out_dir)
        self.train_backend = train_backend
        self.eval_backends = [train_backend] + [b for b in eval_backends if b != train_backend]
        self.ray_address = ray_address
        self.retry_failed = retry_failed
        self.job_functions = {**JOB_FUNCTIONS, **(job_functions or {})}
        self.isolate = isolate
        self.jobs_dir = self.out / "jobs"
        self._lock: FileLock | None = None
        self.image_size = int(self._train_config_value("image_size"))
        # The training backend first, then the preset's extra sets (the transfer rows).
        self.train_sets = [(train_backend,)] + [
            names
            for names in (tuple(t.split(",")) for t in preset.train_sets)
            if names != (train_backend,)
        ]

    # -- planning ------------------------------------------------------------------------
    def _train_config(self) -> Any:
        from agents.config import get_preset

        return get_preset(self.preset.train_preset, **self._train_overrides())

    def _train_config_value(self, field: str) -> Any:
        return getattr(self._train_config(), field)

    def train_jobs(self) -> list[dict[str, Any]]:
        threads = 1 if self.preset.workers > 1 else 0
        jobs = []
        for k, names in enumerate(self.train_sets):
            label = train_set_label(names)
            methods = self.preset.methods
            if k and self.preset.train_set_methods is not None:
                methods = self.preset.train_set_methods
            for method in methods:
                for seed in self.preset.seeds:
                    job = {
                        "id": f"train-{label}-{method}-s{seed}",
                        "kind": "train",
                        "method": method,
                        "encoder": METHODS[method],
                        "seed": seed,
                        "backend": names[0],
                        "train_set": label,
                        "train_preset": self.preset.train_preset,
                        "train_overrides": self._train_overrides(),
                        "run_dir": str(self.out / "runs" / f"{label}-{method}-s{seed}"),
                        "threads": threads,
                    }
                    if len(names) > 1:
                        job["backends"] = list(names)  # TrainConfig.backends: a mix
                    jobs.append(job)
        return jobs

    def _train_overrides(self) -> dict[str, Any]:
        """The preset's TrainConfig overrides, with its gel model set on the gel-pad sensors
        of the env kwargs' ``sensors``."""
        overrides = dict(self.preset.train_overrides)
        if self.preset.gel_model != "indentation":  # default runs keep their job specs
            names = list(overrides.get("sensors", DEFAULT_SENSORS))
            sensors = gel_model_entries(names, self.preset.gel_model)
            overrides["env_kwargs"] = {**overrides.get("env_kwargs", {}), "sensors": sensors}
        return overrides

    def eval_jobs(self, trained: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
        """Evaluation jobs for the baseline and each trained policy (``trained``: id -> spec)."""
        main = train_set_label(self.train_sets[0])
        # The baseline is trained on nothing: it sits in the main set's rows on every engine.
        policies: list[tuple[str, Any, Any, str]] = [(b, None, None, main) for b in BASELINES] + [
            (job["method"], job["seed"], job["id"], job["train_set"]) for job in self.train_jobs()
        ]
        jobs = []
        for method, seed, train_id, train_set in policies:
            trained_on = train_set.split("+")
            scenarios = self.preset.scenarios
            if train_set != main:
                scenarios = self.preset.train_set_scenarios
            for backend in self.eval_backends:
                cross = backend not in trained_on and method not in BASELINES
                cross = cross or (method in BASELINES and backend != self.train_backend)
                episodes = (
                    self.preset.cross_engine_episodes or self.preset.eval_episodes
                    if cross
                    else self.preset.eval_episodes
                )
                for scenario in scenarios:
                    tag = method if seed is None else f"{method}-s{seed}"
                    video = (
                        self.preset.video
                        and train_set == main
                        and not cross
                        and scenario == "basic"
                        and seed in (None, self.preset.seeds[0])
                    )
                    jobs.append(
                        {
                            "id": f"eval-{tag}-train_{train_set}-on_{backend}-{scenario}",
                            "kind": "eval",
                            "policy": method,
                            "seed": seed,
                            "train_id": train_id,
                            "checkpoint": trained.get(train_id, {}).get("checkpoint"),
                            "train_backend": train_set,
                            "variation": self.preset.eval_variation,
                            "gel_model": self.preset.gel_model,
                            "backend": backend,
                            "scenario": scenario,
                            "episodes": episodes,
                            "eval_seed": EVAL_SEED,
                            "image_size": self.image_size,
                            "video_path": str(self.out / "videos" / f"{method}.gif")
                            if video
                            else None,
                            "threads": 1 if self.preset.workers > 1 else 0,
                        }
                    )
        return jobs

    # -- bookkeeping ---------------------------------------------------------------------
    def done(self, job_id: str) -> dict[str, Any] | None:
        path = self.jobs_dir / f"{job_id}.json"
        if not path.is_file():
            return None
        result = json.loads(path.read_text())
        if result.get("status") == "failed" and self.retry_failed:
            return None
        return result

    def finished_training(self) -> dict[str, dict[str, Any]]:
        """Training job id -> its recorded result, for the runs that finished ``ok``."""
        return {
            job["id"]: result
            for job in self.train_jobs()
            if (result := self.done(job["id"])) is not None and result.get("status") == "ok"
        }

    def record(self, job: dict[str, Any], result: dict[str, Any]) -> None:
        write_json_atomic(self.jobs_dir / f"{job['id']}.json", {**job, **result})

    def _recorded(self, job_id: str) -> dict[str, Any]:
        """The job's file as written (a failed job stays ``failed`` with its error), or {}."""
        path = self.jobs_dir / f"{job_id}.json"
        result: dict[str, Any] = json.loads(path.read_text()) if path.is_file() else {}
        return result

    def collect(self) -> dict[str, Any]:
        """results.json content, from the job files on disk (pending jobs included)."""
        trained = {}
        runs = []
        for job in self.train_jobs():
            done = self._recorded(job["id"])
            runs.append({**job, "status": "pending", **done})
            if done.get("status") == "ok":
                trained[job["id"]] = done
        evaluations = []
        for job in self.eval_jobs(trained):
            evaluations.append({**job, "status": "pending", **self._recorded(job["id"])})
        return {
            "preset": asdict(self.preset),
            # Every TrainConfig field of the training runs, resolved from the training preset
            # and the overrides, on the training backend (each run's own config sets its
            # encoder, seed and, for a mix, its backends: see runs[]).
            "train_config": replace(self._train_config(), backend=self.train_backend).to_dict(),
            "train_backend": self.train_backend,
            "train_sets": [train_set_label(names) for names in self.train_sets],
            "eval_backends": self.eval_backends,
            "image_size": self.image_size,
            "updated": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "runs": runs,
            "evaluations": evaluations,
        }

    def write_results(self) -> Path:
        path = self.out / "results.json"
        write_json_atomic(path, self.collect())
        return path

    def _check_same_gel_model(self) -> None:
        """Refuse to resume a results folder made on another gel model: job ids do not name
        it, so its finished jobs would join this sweep's table. A folder from before #15
        records none; those sweeps ran on the proximity image."""
        path = self.out / "results.json"
        if not path.is_file():
            return
        preset = json.loads(path.read_text()).get("preset", {})
        recorded = preset.get("gel_model", "proximity")
        if recorded != self.preset.gel_model:
            raise ValueError(
                f"gel_model: {self.out} holds a sweep on {recorded!r}, this run asks for "
                f"{self.preset.gel_model!r}; resume it with --gel-model {recorded} or use "
                "another --out"
            )

    def failed(self) -> list[str]:
        """Ids of the jobs recorded as failed in the results folder."""
        results = self.collect()
        jobs = results["runs"] + results["evaluations"]
        return [j["id"] for j in jobs if j["status"] == "failed"]

    # -- execution -----------------------------------------------------------------------
    @contextlib.contextmanager
    def locked(self) -> Iterator[None]:
        """Hold the results folder's lock (re-entrant); refuse at once if another process
        holds it: two sweeps into one folder would run the same jobs and write every log row
        twice."""
        self.out.mkdir(parents=True, exist_ok=True)
        if self._lock is None:
            self._lock = FileLock(self.out / LOCK_NAME)
        with holding_folder(self.out, self._lock):
            yield

    def run(self) -> Path:
        with self.locked():
            return self._run()

    def _run(self) -> Path:
        self._check_same_gel_model()
        self._execute([j for j in self.train_jobs() if self.done(j["id"]) is None], "train")
        evals = []
        for job in self.eval_jobs(self.finished_training()):
            if self.done(job["id"]) is not None:
                continue
            if job["policy"] not in BASELINES and job["checkpoint"] is None:
                self.record(
                    job,
                    {"status": "failed", "error": f"training run {job['train_id']} did not finish"},
                )
                continue
            evals.append(job)
        self._execute(evals, "eval")
        return self.write_results()

    def _execute(self, jobs: list[dict[str, Any]], kind: str) -> None:
        if not jobs:
            return
        bar = tqdm(total=len(jobs), desc=f"{kind} jobs", unit="job", position=0)

        def finished(job: dict[str, Any], result: dict[str, Any]) -> None:
            self.record(job, result)
            self.write_results()
            if result["status"] != "ok":
                bar.write(f"{job['id']} failed: {result['error']}")
            bar.update(1)

        try:
            if self.ray_address:
                self._execute_ray(jobs, kind, finished)
            elif not self.isolate:
                for job in jobs:
                    finished(job, run_job(kind, job))
            else:
                self._execute_isolated(jobs, kind, finished)
        finally:
            bar.close()

    def _execute_isolated(
        self,
        jobs: list[dict[str, Any]],
        kind: str,
        finished: Callable[[dict[str, Any], dict[str, Any]], None],
    ) -> None:
        """Each job in a worker process; a dead or timed-out worker fails its own job only
        and is replaced by a fresh one."""
        # spawn, not fork: torch and the GL/physics libraries do not survive a fork safely.
        ctx = get_context("spawn")
        timeout_s = self.preset.job_timeout_s
        queue = list(jobs)
        workers: list[_Worker] = []
        try:
            while queue or any(w.job is not None for w in workers):
                for i in range(self.preset.workers):
                    if not queue:
                        break
                    if i == len(workers):
                        workers.append(_Worker(ctx, self.job_functions, i + 1))
                    if workers[i].job is None:
                        workers[i].start(kind, queue.pop(0), timeout_s)
                busy = [w for w in workers if w.job is not None]
                wait_s = max(0.0, min(w.deadline for w in busy) - time.monotonic())
                wait_any(
                    [w.conn for w in busy] + [w.process.sentinel for w in busy],
                    timeout=None if wait_s == float("inf") else wait_s,
                )
                for w in busy:
                    result = self._poll(w, timeout_s)
                    if result is None:
                        continue
                    job = w.job
                    assert job is not None
                    w.idle()
                    if result["status"] == "lost":  # the worker is gone: a fresh one
                        result = failure(result["error"])
                        w.kill()
                        workers[workers.index(w)] = _Worker(ctx, self.job_functions, w.position)
                    finished(job, result)
        finally:
            for w in workers:
                w.stop()

    @staticmethod
    def _poll(worker: _Worker, timeout_s: float | None) -> dict[str, Any] | None:
        """The worker's job result if it has one (status ``lost`` when the worker died or ran
        out of time), else None; progress messages update its bar on the way."""
        try:
            while worker.conn.poll():
                message = worker.conn.recv()
                if message[0] == "started":
                    if worker.timeout_s:
                        worker.deadline = time.monotonic() + worker.timeout_s
                elif message[0] == "progress":
                    _, done, total = message
                    worker.bar.total = total
                    worker.bar.n = done
                    worker.bar.refresh()
                else:
                    result: dict[str, Any] = message[1]
                    return result
        except (EOFError, OSError):
            pass  # the pipe closed: the process is gone, told below
        if not worker.process.is_alive() or worker.conn.closed:
            worker.process.join()
            how = _death(worker.process.exitcode)
            return {
                "status": "lost",
                "error": f"WorkerDied: the worker process running this job died ({how}); "
                "the other jobs went on",
            }
        if time.monotonic() >= worker.deadline:
            return {
                "status": "lost",
                "error": f"JobTimeout: the job ran past its wall-time limit of {timeout_s:g} s "
                "(job_timeout_s, --job-timeout-s) and was killed",
            }
        return None

    def _execute_ray(
        self,
        jobs: list[dict[str, Any]],
        kind: str,
        finished: Callable[[dict[str, Any], dict[str, Any]], None],
    ) -> None:
        try:
            import ray
        except ImportError as err:
            raise ValueError("--ray-address needs Ray: pip install 'tactile-grasp[ray]'") from err
        ray.init(address=self.ray_address, ignore_reinit_error=True)
        remote = ray.remote(num_cpus=1)(run_job)
        refs = {remote.remote(kind, job): job for job in jobs}
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            for ref in ready:
                job = refs.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as err:  # a lost node or worker
                    result = failure(f"{type(err).__name__}: {err}")
                finished(job, result)

"""Plan, run and resume a sweep: train every (method, seed), then evaluate every policy.

Each finished job leaves ``jobs/<id>.json`` in the results folder (written atomically), and
``results.json`` is rebuilt from those files after every job. Re-running the same command skips
the jobs already done (and retries failed ones), and a training run cut off mid-way resumes
from its last checkpoint. A job that raises is recorded with its error and the sweep goes on.
"""

from __future__ import annotations

import json
import time
import traceback
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from tqdm import tqdm

from tactile_core.atomic import atomic_write

from .jobs import eval_job, train_job
from .presets import BASELINE, METHODS, SweepPreset

EVAL_SEED = 10_000
"""First reset seed of evaluation trials (training episodes use other seeds)."""


def write_json_atomic(path: Path, data: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    # unique: a temp of its own per write, as two sweeps may share a results folder.
    with atomic_write(path, "w", unique=True) as fh:
        json.dump(data, fh, indent=1)


def run_job(kind: str, spec: dict[str, Any]) -> dict[str, Any]:
    """Run one job, turning any exception into a recorded failure."""
    try:
        result = (train_job if kind == "train" else eval_job)(spec)
        return {"status": "ok", **result}
    except Exception as err:  # a failed run is data, the sweep goes on
        return {
            "status": "failed",
            "error": f"{type(err).__name__}: {err}",
            "traceback": traceback.format_exc(),
        }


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
    ) -> None:
        self.preset = preset
        self.out = Path(out_dir)
        self.train_backend = train_backend
        self.eval_backends = [train_backend] + [b for b in eval_backends if b != train_backend]
        self.ray_address = ray_address
        self.retry_failed = retry_failed
        self.jobs_dir = self.out / "jobs"
        self.image_size = int(self._train_config_value("image_size"))
        # The training backend first, then the preset's extra sets (the transfer rows).
        self.train_sets = [(train_backend,)] + [
            names
            for names in (tuple(t.split(",")) for t in preset.train_sets)
            if names != (train_backend,)
        ]

    # -- planning ------------------------------------------------------------------------
    def _train_config_value(self, field: str) -> Any:
        from agents.config import get_preset

        config = get_preset(self.preset.train_preset, **self.preset.train_overrides)
        return getattr(config, field)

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
        """The preset's TrainConfig overrides, with its gel model in the env kwargs."""
        overrides = dict(self.preset.train_overrides)
        if self.preset.gel_model != "indentation":  # default runs keep their job specs
            env_kwargs = {**overrides.get("env_kwargs", {}), "gel_model": self.preset.gel_model}
            overrides["env_kwargs"] = env_kwargs
        return overrides

    def eval_jobs(self, trained: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
        """Evaluation jobs for the baseline and each trained policy (``trained``: id -> spec)."""
        main = train_set_label(self.train_sets[0])
        # The baseline is trained on nothing: it sits in the main set's rows on every engine.
        policies: list[tuple[str, Any, Any, str]] = [(BASELINE, None, None, main)] + [
            (job["method"], job["seed"], job["id"], job["train_set"]) for job in self.train_jobs()
        ]
        jobs = []
        for method, seed, train_id, train_set in policies:
            trained_on = train_set.split("+")
            scenarios = self.preset.scenarios
            if train_set != main:
                scenarios = self.preset.train_set_scenarios
            for backend in self.eval_backends:
                cross = backend not in trained_on and method != BASELINE
                cross = cross or (method == BASELINE and backend != self.train_backend)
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
    def _done(self, job_id: str) -> dict[str, Any] | None:
        path = self.jobs_dir / f"{job_id}.json"
        if not path.is_file():
            return None
        result = json.loads(path.read_text())
        if result.get("status") == "failed" and self.retry_failed:
            return None
        return result

    def _record(self, job: dict[str, Any], result: dict[str, Any]) -> None:
        write_json_atomic(self.jobs_dir / f"{job['id']}.json", {**job, **result})

    def collect(self) -> dict[str, Any]:
        """results.json content, from the job files on disk (pending jobs included)."""
        trained = {}
        runs = []
        for job in self.train_jobs():
            done = self._done(job["id"]) or {}
            runs.append({**job, "status": "pending", **done})
            if done.get("status") == "ok":
                trained[job["id"]] = done
        evaluations = []
        for job in self.eval_jobs(trained):
            path = self.jobs_dir / f"{job['id']}.json"
            done = json.loads(path.read_text()) if path.is_file() else {}
            evaluations.append({**job, "status": "pending", **done})
        return {
            "preset": asdict(self.preset),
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

    # -- execution -----------------------------------------------------------------------
    def run(self) -> Path:
        self._check_same_gel_model()
        self.out.mkdir(parents=True, exist_ok=True)
        self._execute([j for j in self.train_jobs() if self._done(j["id"]) is None], "train")
        trained = {
            j["id"]: r
            for j in self.train_jobs()
            if (r := self._done(j["id"])) is not None and r.get("status") == "ok"
        }
        evals = []
        for job in self.eval_jobs(trained):
            if self._done(job["id"]) is not None:
                continue
            if job["policy"] != BASELINE and job["checkpoint"] is None:
                self._record(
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
        bar = tqdm(total=len(jobs), desc=f"{kind} jobs", unit="job")

        def finished(job: dict[str, Any], result: dict[str, Any]) -> None:
            self._record(job, result)
            self.write_results()
            if result["status"] != "ok":
                bar.write(f"{job['id']} failed: {result['error']}")
            bar.update(1)

        if self.ray_address:
            self._execute_ray(jobs, kind, finished)
        elif self.preset.workers == 1:
            for job in jobs:
                finished(job, run_job(kind, job))
        else:
            self._execute_pool(jobs, kind, finished)
        bar.close()

    def _execute_pool(
        self,
        jobs: list[dict[str, Any]],
        kind: str,
        finished: Callable[[dict[str, Any], dict[str, Any]], None],
    ) -> None:
        # spawn, not fork: torch and the GL/physics libraries do not survive a fork safely.
        with ProcessPoolExecutor(self.preset.workers, mp_context=get_context("spawn")) as pool:
            pending: dict[Future, dict[str, Any]] = {
                pool.submit(run_job, kind, job): job for job in jobs
            }
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    job = pending.pop(future)
                    try:
                        result = future.result()
                    except Exception as err:  # e.g. a worker killed by the OS
                        result = {"status": "failed", "error": f"{type(err).__name__}: {err}"}
                    finished(job, result)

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
                    result = {"status": "failed", "error": f"{type(err).__name__}: {err}"}
                finished(job, result)

"""Faults in a grasp sweep stay with the job that had them: a worker killed by SIGSEGV, a job
past its wall-time limit, a job that raises; a second sweep into a locked folder is refused in
one line; failed jobs are ``failed`` in results.json, make the command exit 3 and are the only
ones a rerun runs. The jobs are fakes (``sweep_fake_jobs``) run in real spawned workers."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

import pytest
import sweep_fake_jobs

from benchmarks.grasp import presets
from benchmarks.grasp import sweep as sweep_module
from benchmarks.grasp.sweep import LOCK_NAME, SweepLocked

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture
def calls(tmp_path, monkeypatch) -> Path:
    """The log every fake job appends its id to (workers inherit the environment)."""
    log = tmp_path / "calls.log"
    monkeypatch.setenv("SWEEP_FAKE_LOG", str(log))
    monkeypatch.delenv("SWEEP_FAKE", raising=False)
    monkeypatch.delenv("SWEEP_FAKE_SLEEP_S", raising=False)
    return log


def _statuses(results: dict) -> dict[str, str]:
    return {j["id"]: j["status"] for j in results["runs"] + results["evaluations"]}


def test_a_worker_killed_by_sigsegv_fails_only_its_own_job(tmp_path, calls, monkeypatch) -> None:
    monkeypatch.setenv("SWEEP_FAKE", "segv:scripted-train_sapien-on_sapien-random_move")
    out = tmp_path / "out"
    results = json.loads(sweep_fake_jobs.sweep(out).run().read_text())
    status = _statuses(results)
    failed = [k for k, v in status.items() if v != "ok"]
    assert failed == ["eval-scripted-train_sapien-on_sapien-random_move"], status
    assert len(status) == 10  # 1 training run, 9 evaluations (2 baselines, EF): 9 ok
    job = next(e for e in results["evaluations"] if e["status"] == "failed")
    assert "WorkerDied" in job["error"] and "SIGSEGV" in job["error"]
    # The jobs queued after the crash ran on a fresh worker: every job ran exactly once.
    assert sorted(Counter(calls.read_text().split()).values()) == [1] * 10


def test_a_job_past_its_wall_time_is_killed_and_the_sweep_goes_on(
    tmp_path, calls, monkeypatch
) -> None:
    monkeypatch.setenv("SWEEP_FAKE", "hang:DRQ-EF-s0-train_sapien-on_sapien-basic")
    start = time.monotonic()
    run = sweep_fake_jobs.sweep(tmp_path / "out", job_timeout_s=4.0)
    results = json.loads(run.run().read_text())
    assert time.monotonic() - start < 120  # the hung job sleeps an hour
    status = _statuses(results)
    assert [k for k, v in status.items() if v != "ok"] == [
        "eval-DRQ-EF-s0-train_sapien-on_sapien-basic"
    ]
    job = next(e for e in results["evaluations"] if e["status"] == "failed")
    assert job["error"].startswith("JobTimeout: the job ran past its wall-time limit of 4 s")
    with pytest.raises(ValueError, match=r"job_timeout_s must be > 0, got -1"):
        replace(sweep_fake_jobs.preset(), job_timeout_s=-1.0)


def test_failed_jobs_are_failed_exit_3_and_a_rerun_retries_only_them(
    tmp_path, calls, monkeypatch, capsys
) -> None:
    from benchmarks.grasp import __main__ as cli

    # The command line on the fake preset and jobs (workers import the fakes by name).
    monkeypatch.setitem(presets.PRESETS, "fake", sweep_fake_jobs.preset())
    monkeypatch.setattr(sweep_module, "JOB_FUNCTIONS", sweep_fake_jobs.FUNCTIONS)
    monkeypatch.setenv("SWEEP_FAKE", "raise:scripted-train_sapien-on_sapien-basic")
    out = tmp_path / "out"
    argv = ["--preset", "fake", "--backend", "sapien", "--eval-backends", "sapien"]
    argv += ["--out", str(out)]
    assert cli.main(argv) == cli.EXIT_JOBS_FAILED == 3
    assert "1 job(s) failed" in capsys.readouterr().err
    results = json.loads((out / "results.json").read_text())
    (job,) = [e for e in results["evaluations"] if e["status"] != "ok"]
    assert job["status"] == "failed" and "RuntimeError: fake failure of" in job["error"]
    assert "pending" not in _statuses(results).values()
    assert "- `eval-scripted-train_sapien-on_sapien-basic`: failed: RuntimeError" in (
        (out / "results.md").read_text()
    )
    # Rerun: only the failed job runs again, and now everything is ok.
    monkeypatch.delenv("SWEEP_FAKE")
    assert cli.main(argv) == 0
    runs = Counter(calls.read_text().split())
    assert runs.pop(job["id"]) == 2 and set(runs.values()) == {1}
    results = json.loads((out / "results.json").read_text())
    assert set(_statuses(results).values()) == {"ok"}


def _hold_lock_in_another_process(path: Path) -> subprocess.Popen:
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from filelock import FileLock; lock = FileLock(sys.argv[1]); "
            "lock.acquire(); "
            "print('held', flush=True); time.sleep(120)",
            str(path),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
    return holder


def test_a_sweep_into_a_folder_another_process_holds_is_refused_in_one_line(
    tmp_path, calls, capsys
) -> None:
    from benchmarks.grasp import __main__ as cli

    out = tmp_path / "out"
    out.mkdir()
    holder = _hold_lock_in_another_process(out / LOCK_NAME)
    try:
        with pytest.raises(SweepLocked, match="another sweep is writing into this folder"):
            sweep_fake_jobs.sweep(out).run()
        with pytest.raises(SystemExit) as exc:
            cli.main(["--preset", "smoke", "--backend", "sapien", "--out", str(out)])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "another sweep is writing into this folder" in err
        (out / "results.json").write_text("{}")
        with pytest.raises(SystemExit):  # a report is not rewritten under a running sweep
            cli.main(["--report-only", "--out", str(out)])
        assert "another sweep is writing" in capsys.readouterr().err
        (out / "results.json").unlink()
    finally:
        holder.kill()
        holder.wait()
    assert not calls.exists()  # no job ran
    sweep_fake_jobs.sweep(out).run()  # released: the folder is usable again
    assert len(calls.read_text().split()) == 10


def test_two_sweeps_into_one_folder_write_every_job_once(tmp_path, calls) -> None:
    """The issue's case: the second sweep starts while the first runs. It is refused in one
    line (exit 2); the first finishes (exit 0) and no job ran twice."""
    out = tmp_path / "out"
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(REPO), str(REPO / "tests")]),
        "SWEEP_FAKE_SLEEP_S": "1",
    }
    script = [sys.executable, str(REPO / "tests" / "sweep_fake_jobs.py"), str(out)]
    first = subprocess.Popen(script, env=env, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not calls.exists():  # the first is running jobs, so it holds the lock
        assert first.poll() is None and time.monotonic() < deadline
        time.sleep(0.2)
    second = subprocess.run(script, env=env, stderr=subprocess.PIPE, text=True, timeout=120)
    _, first_err = first.communicate(timeout=120)
    assert first.returncode == 0, first_err
    assert second.returncode == 2
    assert second.stderr.count("\n") == 1 and "another sweep is writing" in second.stderr
    ids = calls.read_text().split()
    assert len(ids) == 10 and len(set(ids)) == 10


@pytest.mark.parametrize(
    "argv",
    [["--help"], ["--preset", "smoke", "--backend", "nosuchengine"], ["--workers", "0"]],
)
def test_help_and_user_errors_answer_without_torch_or_an_engine(argv: list[str]) -> None:
    done = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "benchmarks.grasp", *argv],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == (0 if argv == ["--help"] else 2), done.stderr[-2000:]
    imported = {
        line.rsplit("|", 1)[1].strip().split(".")[0]
        for line in done.stderr.splitlines()
        if line.startswith("import time:") and "|" in line
    }
    assert "tactile_core" in imported  # the check above sees the imports
    assert not imported & {"torch", "pybullet", "sapien", "mujoco"}
    errors = [line for line in done.stderr.splitlines() if not line.startswith("import time:")]
    if argv == ["--help"]:
        assert "--job-timeout-s" in done.stdout and not errors
    else:
        assert len(errors) == 1 and errors[0].startswith("python -m benchmarks.grasp: error:")


def test_a_failed_training_run_is_failed_not_pending(tmp_path, calls, monkeypatch) -> None:
    """results.json once listed a failed run as "pending" with no error (a rerun retries it,
    but until then it failed)."""
    monkeypatch.setenv("SWEEP_FAKE", "raise:train-sapien-DRQ-EF")
    run = sweep_fake_jobs.sweep(tmp_path / "out", workers=1)
    results = json.loads(run.run().read_text())
    (train,) = results["runs"]
    assert train["status"] == "failed" and "fake failure of train-sapien" in train["error"]
    ef = [e for e in results["evaluations"] if e["policy"] == "DRQ-EF"]
    assert [e["status"] for e in ef] == ["failed"] * 3
    assert all("did not finish" in e["error"] for e in ef)
    assert len(run.failed()) == 4

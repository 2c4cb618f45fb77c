"""benchmarks.bench_throughput: both trees train, the figures come out, the worktree goes away.

The end-to-end test trains on the fake image env (no physics) with ``--baseline HEAD``, so both
sides are the same code; it checks behaviour only (never timings): both sides ran from their
own tree, the outputs exist, every figure is positive and finite, the worktree is removed.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from agents.config import TrainConfig
from benchmarks import bench_throughput as bt

REPO = Path(__file__).resolve().parents[1]
TINY = (
    "--env-module tests.fake_envs --env-id FakeTactileSign-v0 --hidden-dim 32 --batch-size 8 "
    "--random-steps 10 --log-every 10 --eval-every 0 --checkpoint-every 1000 --no-tensorboard "
    "--device cpu --num-threads 1"
)


def _worktrees() -> list[str]:
    out = subprocess.run(
        ["git", "worktree", "list", "--porcelain"], cwd=REPO, capture_output=True, text=True
    )
    return [
        line.split(" ", 1)[1] for line in out.stdout.splitlines() if line.startswith("worktree")
    ]


def _run(tmp_path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "benchmarks.bench_throughput", "--out", str(tmp_path / "out")]
    return subprocess.run([*cmd, *args], cwd=REPO, capture_output=True, text=True, timeout=300)


@pytest.mark.slow  # ~20 s idle, over a minute on the loaded 2-core machine: four processes
def test_end_to_end_against_head(tmp_path: Path) -> None:
    before = _worktrees()
    done = _run(
        tmp_path,
        *("--baseline", "HEAD", "--steps", "40", "--rounds", "1", "--encoder", "ef"),
        *("--preset", "cpu-tiny", "--extra-args", TINY),
    )
    assert done.returncode == 0, done.stderr + done.stdout
    out = tmp_path / "out"
    assert (out / "throughput.md").read_text().startswith("# Training throughput")
    data = json.loads((out / "throughput.json").read_text())

    base, new = (s["name"] for s in data["sides"])
    assert base == "baseline HEAD" and new == "new"
    assert {r["side"] for r in data["runs"]} == {base, new}
    for run in data["runs"]:
        assert run["env_steps"] == 40 and run["updates"] > 0  # both trained to the end
        assert len(run["rows"]) == 4  # log_every 10 of 40 steps: every row was seen
        for key in ("process_s", "window_s", "window_throughput", "process_throughput"):
            assert math.isfinite(run[key]) and run[key] > 0, (key, run)
    for stats in data["summary"].values():
        assert all(math.isfinite(v) and v > 0 for v in stats.values()), stats
    assert data["summary"][base]["window_ratio"] == 1.0
    assert len(data["load"]) == 3 and data["complete"] is True
    # HEAD against the working tree: only uncommitted edits can differ, each naming a field.
    fields = {f.name for f in dataclasses.fields(TrainConfig)}
    assert all(d.split(":")[0] in fields for d in data["config_differences"])

    # The baseline ran in its own worktree, which is gone; the checkout's list is as it was.
    worktree = data["baseline_worktree"]
    assert Path(worktree) != REPO and not Path(worktree).exists()
    assert _worktrees() == before


def test_worktree_removed_after_a_failed_run(tmp_path: Path) -> None:
    """A trainer that refuses its options fails the benchmark (exit 2), worktree removed."""
    before = _worktrees()
    done = _run(tmp_path, "--baseline", "HEAD", "--extra-args", "--no-such-option 1")
    assert done.returncode == 2
    assert "baseline HEAD" in done.stderr and "--no-such-option" in done.stderr
    assert _worktrees() == before
    assert not (tmp_path / "out").exists()


def test_unknown_baseline_is_refused(tmp_path: Path) -> None:
    done = _run(tmp_path, "--baseline", "no-such-rev-pc13")
    assert done.returncode == 2 and "'no-such-rev-pc13' is not a commit" in done.stderr


def test_config_differences_name_each_field() -> None:
    base = {"lr": "0.0003", "out": "'a'", "num_threads": "0"}
    new = {"lr": "0.0003", "out": "'b'", "num_threads": "1", "num_envs": "1"}
    assert bt.config_differences(base, new) == [
        "num_envs: (no such field) -> 1",
        "num_threads: 0 -> 1",
    ]  # 'out' is per run by design


def test_too_few_train_rows_refused_before_any_run() -> None:
    with pytest.raises(ValueError, match="log_every=100 logs 1 train row"):
        bt.check_rows_expected("new", {"total_steps": "150", "log_every": "100"})
    bt.check_rows_expected("new", {"total_steps": "200", "log_every": "100"})


def test_read_train_rows_skips_a_torn_line(tmp_path: Path) -> None:
    path = tmp_path / "train.csv"
    path.write_text("step,loss,updates\n10,nan,0\n20,0.5,10\n30,0.4,2")
    assert bt.read_train_rows(path) == [(10, 0), (20, 10)]
    assert bt.read_train_rows(tmp_path / "missing.csv") == []


def test_run_result_figures() -> None:
    rows = ((1.0, 5, 0), (2.0, 10, 0), (6.0, 30, 20))
    run = bt.RunResult("new", 0, process_s=10.0, rows=rows)
    assert run.window_s == 5.0 and run.window_work == 45
    assert run.window_throughput == 9.0  # (25 steps + 20 updates) / 5 s
    assert run.updating_throughput == 10.0  # from the last row without updates: 40 / 4 s
    assert run.process_throughput == 5.0  # (30 + 20) / 10 s
    idle = bt.RunResult("new", 0, process_s=10.0, rows=rows[:2])
    assert math.isnan(idle.updating_throughput)  # never updated


def test_summary_ratios_to_the_baseline() -> None:
    sides = [bt.Side("base", REPO), bt.Side("new", REPO)]
    runs = [
        bt.RunResult("base", 0, 10.0, ((0.0, 0, 0), (4.0, 20, 20))),  # window 10/s
        bt.RunResult("new", 0, 10.0, ((0.0, 0, 0), (2.0, 20, 20))),  # window 20/s
        bt.RunResult("new", 1, 10.0, ((0.0, 0, 0), (1.0, 20, 20))),  # window 40/s
    ]
    summary = bt.summarise(sides, runs)
    assert summary["new"]["runs"] == 2 and summary["new"]["median_window_throughput"] == 30.0
    assert summary["new"]["window_ratio"] == 3.0 and summary["base"]["window_ratio"] == 1.0
    assert bt.summarise(sides, runs[1:]).keys() == {"new"}  # a side without runs yet is left out

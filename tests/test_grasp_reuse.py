"""``--reuse DIR``: a sweep takes another folder's finished jobs only where the specs match."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from benchmarks.grasp import sweep
from benchmarks.grasp.reuse import reuse_finished_jobs
from benchmarks.grasp.sweep import Sweep
from tests.test_grasp_benchmark import tiny_preset


@pytest.fixture
def fake_jobs(monkeypatch) -> dict[str, list[dict[str, Any]]]:
    """Jobs replaced by fakes that write a checkpoint file and a video and log their specs."""
    calls: dict[str, list[dict[str, Any]]] = {"train": [], "eval": []}

    def fake_train(spec: dict[str, Any]) -> dict[str, Any]:
        calls["train"].append(spec)
        checkpoint = Path(spec["run_dir"]) / "checkpoint.pt"
        checkpoint.parent.mkdir(parents=True, exist_ok=True)
        checkpoint.write_text(f"weights of seed {spec['seed']}")
        return {"checkpoint": str(checkpoint), "curve": {"step": [], "value": []}}

    def fake_eval(spec: dict[str, Any]) -> dict[str, Any]:
        calls["eval"].append(spec)
        if spec["video_path"]:
            Path(spec["video_path"]).parent.mkdir(parents=True, exist_ok=True)
            Path(spec["video_path"]).write_text("gif")
        records = [{"outcome": "success"}] * spec["episodes"]
        summary = {"success_rate": 1.0, "dropped_rate": 0.0, "broken_rate": 0.0}
        return {
            "records": records,
            "summary": {**summary, "episodes": spec["episodes"]},
            "video": spec["video_path"],
        }

    monkeypatch.setattr(sweep, "train_job", fake_train)
    monkeypatch.setattr(sweep, "eval_job", fake_eval)
    return calls


def _sweep(preset, out: Path) -> Sweep:  # type: ignore[no-untyped-def]
    return Sweep(preset, out, "sapien", ["sapien", "pybullet"], isolate=False)


def test_matching_jobs_are_copied_in_and_the_rest_run(tmp_path, fake_jobs) -> None:
    source, target = tmp_path / "cpu", tmp_path / "transfer"
    first = replace(tiny_preset(), seeds=(0, 1), cross_engine_episodes=1, eval_episodes=2)
    _sweep(first, source).run()
    fake_jobs["train"].clear()
    fake_jobs["eval"].clear()
    # The second sweep adds a training set and asks for more trials on the other engine.
    second = replace(first, cross_engine_episodes=3, train_sets=("pybullet",))
    plan = _sweep(second, target)
    with plan.locked():
        taken = reuse_finished_jobs(plan, source)
    on_sapien = {
        f"eval-{tag}-train_sapien-on_sapien-basic"
        for tag in ("scripted", "blind", "DRQ-EF-s0", "DRQ-EF-s1")
    }
    assert set(taken) == {"train-sapien-DRQ-EF-s0", "train-sapien-DRQ-EF-s1"} | on_sapien
    results = json.loads(plan.run().read_text())
    # Only the new training set trained; the SAPIEN runs were not trained again.
    assert [s["train_set"] for s in fake_jobs["train"]] == ["pybullet", "pybullet"]
    ran = {s["id"] for s in fake_jobs["eval"]}
    assert not ran & on_sapien
    assert "eval-DRQ-EF-s0-train_sapien-on_pybullet-basic" in ran  # 3 trials now, not 1
    # Taken jobs point into the new folder, carry their files, and say where they came from.
    runs = {r["id"]: r for r in results["runs"]}
    reused = runs["train-sapien-DRQ-EF-s1"]
    assert reused["reused_from"] == str(source)
    assert Path(reused["checkpoint"]) == target / "runs" / "sapien-DRQ-EF-s1" / "checkpoint.pt"
    assert Path(reused["checkpoint"]).read_text() == "weights of seed 1"
    assert "reused_from" not in runs["train-pybullet-DRQ-EF-s0"]
    evals = {e["id"]: e for e in results["evaluations"]}
    scripted = evals["eval-scripted-train_sapien-on_sapien-basic"]
    assert Path(scripted["video"]) == target / "videos" / "scripted.gif"
    assert Path(scripted["video"]).is_file()
    cross = evals["eval-DRQ-EF-s0-train_sapien-on_pybullet-basic"]
    assert cross["episodes"] == 3 and Path(cross["checkpoint"]).is_relative_to(target)
    assert (source / "runs" / "sapien-DRQ-EF-s1" / "checkpoint.pt").is_file()  # only read


def test_a_job_that_differs_in_any_setting_is_not_taken(tmp_path, fake_jobs) -> None:
    source = tmp_path / "cpu"
    _sweep(tiny_preset(), source).run()
    overrides = {**tiny_preset().train_overrides, "total_steps": 32}
    for changed in (
        replace(tiny_preset(), train_overrides=overrides),
        replace(tiny_preset(), eval_variation="trial", train_overrides=overrides),
    ):
        plan = _sweep(changed, tmp_path / f"other-{len(list(tmp_path.iterdir()))}")
        with plan.locked():
            taken = reuse_finished_jobs(plan, source)
        # The baselines' evaluations match unless the variation changed; nothing trained does.
        baselines = {
            f"eval-{name}-train_sapien-on_{engine}-basic"
            for name in ("scripted", "blind")
            for engine in ("sapien", "pybullet")
        }
        assert set(taken) == (set() if changed.eval_variation else baselines)


def test_a_folder_that_is_no_sweep_or_its_own_is_refused(tmp_path) -> None:
    plan = _sweep(tiny_preset(), tmp_path / "out")
    with pytest.raises(ValueError, match=r"--reuse: .* holds no jobs/ folder"):
        reuse_finished_jobs(plan, tmp_path / "nothing")
    (tmp_path / "out" / "jobs").mkdir(parents=True)
    with pytest.raises(ValueError, match="this sweep's own results folder"):
        reuse_finished_jobs(plan, tmp_path / "out")

"""The grasp benchmark sweep: presets stay valid, failures are recorded, sweeps resume, and
tables and plots regenerate from results.json alone."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from agents import load_checkpoint
from agents.config import get_preset
from benchmarks.grasp import jobs, report, sweep
from benchmarks.grasp.presets import (
    BASELINE,
    BASELINES,
    METHODS,
    PRESETS,
    SweepPreset,
    get_sweep_preset,
)
from benchmarks.grasp.report import results_markdown, write_report
from benchmarks.grasp.sweep import Sweep


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_preset_builds_valid_training_configs(name: str, tmp_path) -> None:
    preset = PRESETS[name]
    plan = Sweep(preset, tmp_path, "pybullet", ["pybullet", "sapien"])
    train = plan.train_jobs()
    main = [j for j in train if j["train_set"] == "pybullet"]
    assert len(main) == len(preset.methods) * len(preset.seeds)
    for job in train:
        mix = {"backends": tuple(job["backends"])} if "backends" in job else {}
        config = get_preset(
            job["train_preset"], **job["train_overrides"], encoder=job["encoder"], **mix
        )
        assert config.encoder == METHODS[job["method"]]
    evals = plan.eval_jobs({})
    extra = len(train) - len(main)
    # Both engines: every scenario for the main set, the transfer scenarios for the others.
    expected = 2 * (
        (len(BASELINES) + len(main)) * len(preset.scenarios)
        + extra * len(preset.train_set_scenarios)
    )
    assert len(evals) == expected
    assert {e["variation"] for e in evals} == {preset.eval_variation}
    assert {e["gel_model"] for e in evals} == {"indentation"}


def test_a_proximity_sweep_trains_and_evaluates_on_the_papers_image(tmp_path, monkeypatch) -> None:
    import tactile_core.envs.grasp_env
    from tactile_core.sensors import GelDepthSpec, sensor_specs

    def tactile_model(sensors) -> str:  # type: ignore[no-untyped-def]
        return next(s.gel_model for s in sensor_specs(sensors) if isinstance(s, GelDepthSpec))

    seen: list[str] = []
    original = tactile_core.envs.grasp_env.TactileGraspEnv.__init__

    def spy(self, *args, **kwargs) -> None:  # type: ignore[no-untyped-def]
        seen.append(tactile_model(kwargs.get("sensors", ("gel_depth",))))
        original(self, *args, **kwargs)

    monkeypatch.setattr(tactile_core.envs.grasp_env.TactileGraspEnv, "__init__", spy)
    preset = replace(get_sweep_preset("smoke"), gel_model="proximity")
    plan = Sweep(preset, tmp_path, "sapien", ["sapien"])
    for job in plan.train_jobs():
        config = get_preset(job["train_preset"], **job["train_overrides"], encoder=job["encoder"])
        assert tactile_model(config.env_make_kwargs()["sensors"]) == "proximity"
    evals = plan.eval_jobs({})
    assert {e["gel_model"] for e in evals} == {"proximity"}
    scripted = next(e for e in evals if e["policy"] == BASELINE)
    result = jobs.eval_job({**scripted, "episodes": 1, "video_path": None})
    assert result["records"][0]["outcome"] == "success"
    assert seen == ["proximity"]
    # The default keeps the job specs of before (no env kwargs added).
    default = Sweep(get_sweep_preset("smoke"), tmp_path, "sapien", ["sapien"]).train_jobs()[0]
    assert "sensors" not in default["train_overrides"].get("env_kwargs", {})
    # One model for training and evaluation: the preset's field, not an env kwarg of training.
    overrides = {"env_kwargs": {"gel_model": "proximity"}}
    with pytest.raises(ValueError, match=r"env_kwargs'\]\['gel_model'\]: set SweepPreset"):
        replace(get_sweep_preset("smoke"), train_overrides=overrides)


def test_a_sweep_does_not_resume_a_folder_made_on_another_gel_model(tmp_path) -> None:
    """Job ids do not name the gel model: resuming a folder of the other model would mix two
    images' results in one table. A folder from before #15 (no gel_model) is proximity."""
    preset = get_sweep_preset("smoke")
    out = tmp_path / "old"
    out.mkdir()
    old_preset = {k: v for k, v in dataclasses.asdict(preset).items() if k != "gel_model"}
    (out / "results.json").write_text(json.dumps({"preset": old_preset}))
    with pytest.raises(ValueError, match=r"gel_model: .* 'proximity', this run asks for 'indent"):
        Sweep(preset, out, "sapien", ["sapien"]).run()
    # Refused before any job (the lock file is the sweep's, not a job's).
    assert sorted(p.name for p in out.iterdir() if p.name != sweep.LOCK_NAME) == ["results.json"]
    # The same folder with the model it was made on passes the check (and the plan is empty).
    empty = replace(preset, gel_model="proximity", methods=(), scenarios=())
    Sweep(empty, out, "sapien", ["sapien"]).run()


def test_paper_preset_runs_a_few_updates(tmp_path) -> None:
    preset = PRESETS["paper"]
    config = get_preset(preset.train_preset, **preset.train_overrides)
    assert (config.image_size, config.batch_size, config.random_steps) == (128, 216, 20_000)
    assert config.lr == pytest.approx(1e-4)
    spec = Sweep(preset, tmp_path, "sapien", ["sapien"]).train_jobs()[0]
    assert spec["encoder"] == "csca"
    # Only the duration, the random phase, the batch and the buffer shrink: networks, images and
    # optimiser are the paper's. Steps 3 and 4 each run one update; the train row at 4 logs them.
    spec["train_overrides"] = {
        **spec["train_overrides"],
        "total_steps": 4,
        "random_steps": 2,
        "batch_size": 2,
        "log_every": 4,
        "replay_capacity": 64,
        "tensorboard": False,
        "save_replay": False,
    }
    result = jobs.train_job(spec)
    assert result["total_steps"] == 4 and result["image_size"] == 128
    assert load_checkpoint(result["checkpoint"])["counters"]["updates"] == 2
    with open(Path(spec["run_dir"]) / "train.csv", newline="") as fh:
        (row,) = list(csv.DictReader(fh))
    assert row["step"] == "4" and row["updates"] == "2"
    for loss in ("critic_loss", "actor_loss", "alpha_loss"):
        assert math.isfinite(float(row[loss])), (loss, row[loss])
    assert result["curve"]["step"] == [4.0] and math.isfinite(result["curve"]["value"][0])


def test_unknown_names_are_refused() -> None:
    with pytest.raises(
        ValueError, match="unknown preset 'huge'; valid names: cpu, paper, smoke, transfer"
    ):
        get_sweep_preset("huge")
    with pytest.raises(ValueError, match="unknown methods"):
        SweepPreset(name="x", train_preset="cpu-tiny", methods=("DRQ-XX",))


def tiny_preset() -> SweepPreset:
    return SweepPreset(
        name="tiny",
        train_preset="cpu-tiny",
        train_overrides={
            "total_steps": 24,
            "random_steps": 16,
            "batch_size": 4,
            "eval_every": 0,
            "log_every": 8,
            "checkpoint_every": 8,
            "save_replay": False,
            "hidden_dim": 16,
            "tensorboard": False,
        },
        methods=("DRQ-EF",),
        seeds=(0,),
        scenarios=("basic",),
        eval_episodes=1,
        workers=1,
        video=True,
    )


def test_sweep_records_a_failure_goes_on_and_resumes(tmp_path, monkeypatch) -> None:
    real_eval = jobs.eval_job

    def flaky_eval(spec):
        if spec["policy"] == "scripted":
            raise RuntimeError("simulated crash")
        return real_eval(spec)

    monkeypatch.setattr(sweep, "eval_job", flaky_eval)
    # In this process (isolate=False), so that the monkeypatched jobs are the ones that run.
    run = Sweep(tiny_preset(), tmp_path, "sapien", ["sapien"], isolate=False)
    results = json.loads(run.run().read_text())
    status = {e["policy"]: e["status"] for e in results["evaluations"]}
    assert status == {"scripted": "failed", "blind": "ok", "DRQ-EF": "ok"}
    failed = next(e for e in results["evaluations"] if e["status"] == "failed")
    assert "simulated crash" in failed["error"]
    assert results["runs"][0]["status"] == "ok" and results["runs"][0]["curve"]["step"]
    assert (tmp_path / "videos" / "DRQ-EF.gif").stat().st_size > 0
    assert min(_gif_durations_ms(tmp_path / "videos" / "DRQ-EF.gif")) >= 20

    # Resume: finished jobs are kept (not re-run), the failed one is retried.
    monkeypatch.setattr(sweep, "eval_job", real_eval)
    monkeypatch.setattr(sweep, "train_job", lambda spec: pytest.fail("training re-ran"))
    results = json.loads(run.run().read_text())
    assert {e["status"] for e in results["evaluations"]} == {"ok"}
    paths = write_report(tmp_path)
    assert len(paths) == 6 and all(p.stat().st_size > 0 for p in paths)


def _evaluation(job_id: str, policy: str, seed: int | None, rate: float, episodes: int) -> dict:
    """One finished evaluation job of ``basic`` on PyBullet, as results.json records it."""
    return {
        "id": job_id,
        "policy": policy,
        "seed": seed,
        "backend": "pybullet",
        "scenario": "basic",
        "status": "ok",
        "summary": {
            "success_rate": rate,
            "dropped_rate": 1 - rate,
            "broken_rate": 0.0,
            "episodes": episodes,
        },
    }


def _fake_results() -> dict:
    evals = []
    rates = {
        "DRQ-CMA": (0.8, 0.6),
        "DRQ-EF": (0.5, 0.4),
        "DRQ-LF": (0.4, 0.5),
        "DRQ-SO": (0.1, 0.0),
    }
    for method, per_seed in rates.items():
        for seed, rate in enumerate(per_seed):
            evals.append(_evaluation(f"{method}{seed}", method, seed, rate, 20))
    curve = {"step": [100.0, 200.0], "value": [0.0, 0.01]}
    runs = [{"id": m, "method": m, "status": "ok", "curve": curve, "seconds": 1.0} for m in rates]
    return {
        "preset": {"name": "t", "seeds": [0, 1], "scenarios": ["basic"]},
        "train_backend": "pybullet",
        "eval_backends": ["pybullet"],
        "image_size": 64,
        "runs": runs,
        "evaluations": evals,
    }


def test_tables_and_plots_regenerate_from_results_json_alone(tmp_path) -> None:
    results = _fake_results()
    (tmp_path / "results.json").write_text(json.dumps(results))
    md, reward_png, success_png, *_ = write_report(tmp_path)
    text = md.read_text()
    assert "| DRQ-CMA | 70 ± 10% |" in text
    # One verdict per scenario, from the intervals: EF and LF overlap, so undecided.
    assert "| basic | The data cannot decide the paper's order CMA > EF > LF > SO" in text
    assert text.count("paper's order CMA > EF > LF > SO") == 2  # basic, all scenarios
    assert "hold" not in text and "Plumbing check" not in text
    assert reward_png.stat().st_size > 1000 and success_png.stat().st_size > 1000
    for cma_seed in results["evaluations"][:2]:
        cma_seed["summary"]["success_rate"] = 0.0  # CMA 0%: far below EF (45%)
    text = results_markdown(results)
    assert "| basic | The paper's order CMA > EF > LF > SO is contradicted" in text


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("eval_episodes", 0, "eval_episodes"),
        ("workers", 0, "workers"),
        ("seeds", (), "seeds"),
        ("methods", ("DRQ-XX",), r"unknown methods \['DRQ-XX'\]"),
        ("gel_model", "gelsight", "gel_model"),
    ],
)
def test_sweep_preset_is_frozen_and_validated(field: str, value: object, match: str) -> None:
    preset = get_sweep_preset("smoke")
    before = getattr(preset, field)
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(preset, field, value)
    assert getattr(get_sweep_preset("smoke"), field) == before
    with pytest.raises(ValueError, match=match):  # replace() validates like the constructor
        replace(preset, **{field: value})


def test_command_line_uses_the_presets_backend_unless_told(tmp_path, monkeypatch) -> None:
    from benchmarks.grasp import __main__ as cli

    seen = []
    monkeypatch.setattr(sweep.Sweep, "run", lambda self: seen.append(self.train_backend))
    monkeypatch.setattr(report, "write_report", lambda out: [])
    cli.main(["--preset", "cpu", "--out", str(tmp_path)])
    cli.main(["--preset", "cpu", "--backend", "pybullet", "--out", str(tmp_path)])
    assert seen == ["sapien", "pybullet"]
    with pytest.raises(SystemExit):
        cli.main(["--preset", "cpu", "--backend", "nosuchengine", "--out", str(tmp_path)])


def test_sweep_runs_on_a_ray_cluster(tmp_path) -> None:
    ray = pytest.importorskip("ray")  # the optional extra; .ci/setup installs it
    try:
        preset = replace(tiny_preset(), workers=2, video=False)
        run = Sweep(preset, tmp_path, "sapien", ["sapien"], ray_address="local")
        results = json.loads(run.run().read_text())
    finally:
        ray.shutdown()
    assert [r["status"] for r in results["runs"]] == ["ok"]
    assert {e["status"] for e in results["evaluations"]} == {"ok"}


def test_report_gives_intervals_and_a_pairwise_verdict(tmp_path) -> None:
    results = _fake_results()
    (tmp_path / "results.json").write_text(json.dumps(results))
    paths = write_report(tmp_path)
    text = paths[0].read_text()
    assert "### Success with 95% confidence intervals, evaluated on pybullet" in text
    assert "| DRQ-CMA | 70% [" in text  # rebuilt from the summaries: 28 of 40 trials
    assert "- DRQ-EF > DRQ-LF: undecided: the intervals overlap (difference +0 points" in text
    assert "- DRQ-LF > DRQ-SO: supported (difference +40 points" in text
    stats = json.loads((tmp_path / "stats.json").read_text())["pybullet"]
    assert stats["success"]["DRQ-SO"]["all"]["rate"] == pytest.approx(0.05)
    assert [p["verdict"] for p in stats["pairs"]][1:] == [
        "undecided: the intervals overlap",
        "supported",
    ]
    assert write_report(tmp_path)[0].read_text() == text  # fixed RNG: reproducible


def test_report_says_whether_each_fusion_method_beats_vision_alone_and_blind(tmp_path) -> None:
    """Known answers: CMA (70% of 40) beats SO (5%) and the blind baseline (10%), LF (45%) is
    undecided against a blind baseline of 40%; one verdict per cell."""
    results = _fake_results()
    for rate, name in ((0.1, "blind-low"), (0.4, "blind-mid")):
        results_copy = json.loads(json.dumps(results))
        results_copy["evaluations"].append(_evaluation(name, "blind", None, rate, 40))
        folder = tmp_path / name
        folder.mkdir()
        (folder / "results.json").write_text(json.dumps(results_copy))
        text = write_report(folder)[0].read_text()
        rows = {
            tuple(cell.strip() for cell in line.strip("|").split("|")[:2]): line
            for line in text.splitlines()
            if line.startswith("| DRQ-") and ("| DRQ-SO |" in line or "| blind |" in line)
        }
        assert rows[("DRQ-CMA", "DRQ-SO")].endswith("beats it |")
        assert rows[("DRQ-LF", "DRQ-SO")].endswith("beats it |")
        if name == "blind-low":
            assert rows[("DRQ-CMA", "blind")].endswith("beats it |")
        else:
            assert "+5 [" in rows[("DRQ-LF", "blind")]
            assert rows[("DRQ-LF", "blind")].endswith("undecided |")
        touch = json.loads((folder / "stats.json").read_text())["pybullet"]["touch"]["basic"]
        assert len(touch) == 6  # three fusion methods x two references
    # Without a blind row, only the SO comparisons are made.
    (tmp_path / "results.json").write_text(json.dumps(results))
    text = write_report(tmp_path)[0].read_text()
    assert "| DRQ-EF | DRQ-SO |" in text and "| DRQ-EF | blind |" not in text


def _fake_transfer_sweep(
    tmp_path, monkeypatch, succeeds, failure: str, **changes: Any
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Run a fake sweep (jobs replaced, planning and report real) of three seeds x 4 trials
    whose evaluation succeeds where ``succeeds(spec)`` says, else fails with ``failure``;
    returns results.json and the training specs."""
    seen: list[dict] = []

    def fake_train(spec):
        seen.append(spec)
        return {"checkpoint": spec["run_dir"] + "/ckpt.pt", "curve": {"step": [], "value": []}}

    def fake_eval(spec):
        ok = succeeds(spec)
        records = [{"outcome": "success" if ok else failure}] * spec["episodes"]
        rates = {f"{o}_rate": float(not ok and o == failure) for o in ("dropped", "broken")}
        summary = {"success_rate": float(ok), **rates, "episodes": spec["episodes"]}
        return {"records": records, "summary": summary}

    monkeypatch.setattr(sweep, "train_job", fake_train)
    monkeypatch.setattr(sweep, "eval_job", fake_eval)
    preset = replace(tiny_preset(), seeds=(0, 1, 2), video=False, eval_episodes=4, **changes)
    run = Sweep(preset, tmp_path, "sapien", ["sapien", "pybullet"], isolate=False).run()
    return json.loads(run.read_text()), seen


def _trained_here(spec: dict[str, Any]) -> bool:
    return spec["backend"] in spec["train_backend"].split("+")


def test_transfer_path_trains_every_set_and_evaluates_it_everywhere(tmp_path, monkeypatch) -> None:
    """Every training set, the mix included, is evaluated on every engine with the trial
    variation, beside the baseline. The known answer: a policy succeeds exactly on the
    engines it was trained on."""
    results, seen = _fake_transfer_sweep(
        tmp_path,
        monkeypatch,
        lambda spec: spec["policy"] == "scripted" or _trained_here(spec),
        "dropped",
        eval_variation="trial",
        train_sets=("pybullet", "sapien,pybullet"),
    )
    assert results["train_sets"] == ["sapien", "pybullet", "sapien+pybullet"]
    assert [s["backends"] for s in seen if "backends" in s] == [["sapien", "pybullet"]] * 3
    assert {e["variation"] for e in results["evaluations"]} == {"trial"}
    write_report(tmp_path)
    text = (tmp_path / "transfer.md").read_text()
    # 12 trials each (3 seeds x 4): the exact binomial bound of 12 of 12 is [74, 100].
    assert "| DRQ-EF | sapien | 100% [74, 100] | 0% [0, 26] |" in text
    assert "| DRQ-EF | pybullet | 0% [0, 26] | 100% [74, 100] |" in text
    assert "| DRQ-EF | sapien+pybullet | 100% [74, 100] | 100% [74, 100] |" in text
    assert "| scripted | - | 100% [40, 100] | 100% [40, 100] |" in text  # 4 of 4
    rows = json.loads((tmp_path / "transfer.json").read_text())
    mix = next(r for r in rows if r["trained_on"] == "sapien+pybullet")
    assert mix["pybullet"]["seeds"] == 3 and mix["pybullet"]["trials"] == 12
    # The main tables keep to policies trained on the training backend: on pybullet the
    # sapien-trained EF fails (the pybullet- and mix-trained ones are not averaged in).
    main = (tmp_path / "results.md").read_text()
    assert main.count("| DRQ-EF | 100 ± 0% |") == 1 and "| DRQ-EF | 0 ± 0% |" in main


def test_a_mix_needs_train_config_backends() -> None:
    spec = {"backends": ["sapien", "pybullet"]}
    assert jobs.mix_overrides(spec, {"backend", "backends"}) == {"backends": ("sapien", "pybullet")}
    assert jobs.mix_overrides({"backend": "sapien"}, {"backend"}) == {}
    with pytest.raises(ValueError, match=r"sapien\+pybullet needs TrainConfig\.backends"):
        jobs.mix_overrides(spec, {"backend"})


def test_preset_refuses_an_unknown_variation_and_bad_train_sets() -> None:
    with pytest.raises(ValueError, match="unknown eval_variation 'x'; valid names: "):
        SweepPreset(name="x", train_preset="cpu-tiny", eval_variation="x")
    with pytest.raises(ValueError, match=r"train_sets\[0\] must be a backend name"):
        SweepPreset(name="x", train_preset="cpu-tiny", train_sets=("sapien,",))
    with pytest.raises(ValueError, match=r"train_set_methods \[.DRQ-LF.\] are not in methods"):
        SweepPreset(
            name="x", train_preset="cpu-tiny", methods=("DRQ-EF",), train_set_methods=("DRQ-LF",)
        )


def _gif_durations_ms(path: Path) -> list[int]:
    from PIL import Image, ImageSequence

    with Image.open(path) as gif:
        return [int(frame.info.get("duration", 0)) for frame in ImageSequence.Iterator(gif)]


class _TinyRenderEnv:
    """Just what record_gif uses: 16x16 observations, a 32x32 scene view, 5 steps."""

    class _Simulation:
        control_dt_s = 0.05

    def __init__(self) -> None:
        self.unwrapped = self
        self.simulation = self._Simulation()
        self.t = 0

    def _obs(self) -> dict:
        seg = np.zeros((1, 16, 16), np.uint8)
        seg[0, self.t : self.t + 4, 4:8] = 2  # the object moves: frames differ
        return {"segmentation": seg, "tactile": np.full((1, 16, 16), 0.5, np.float32)}

    def reset(self, seed: int) -> tuple[dict, dict]:
        self.t = 0
        return self._obs(), {}

    def step(self, action) -> tuple:  # type: ignore[no-untyped-def]
        self.t += 1
        info = {"success": self.t == 5}
        return self._obs(), 0.0, self.t == 5, False, info

    def render(self) -> np.ndarray:
        return np.full((32, 32, 3), 200, np.uint8)


def test_gifs_play_at_the_control_rate_with_titled_panels(tmp_path) -> None:
    from PIL import Image

    path = jobs.record_gif(_TinyRenderEnv(), lambda obs: 0, 0, tmp_path / "v.gif", title="x")
    durations = _gif_durations_ms(path)
    # One frame per 0.05 s step (reset + 5 steps); the last, with the outcome, held 1 s.
    assert durations == [50] * 5 + [1000]
    with Image.open(path) as gif:
        assert gif.size == (96, 32 + 2 * 16)  # three 32-px panels, a strip above and below
        first = np.asarray(gif.convert("RGB"))
    assert (first[:16] < 100).any() and (first[-16:] < 100).any()  # titles and step written
    assert jobs.frame_ms(0.001) == 20 and jobs.frame_ms(0.05) == 50


def test_every_committed_gif_has_frame_durations_of_at_least_20_ms() -> None:
    gifs = sorted((Path(__file__).parent.parent / "benchmarks" / "results").rglob("*.gif"))
    assert gifs
    for gif in gifs:
        assert min(_gif_durations_ms(gif)) >= 20, gif


def test_a_smoke_report_has_a_banner_exact_intervals_and_one_verdict_per_scenario(
    tmp_path,
) -> None:
    results = _fake_results()
    results["preset"] = {"name": "smoke", "seeds": [0], "scenarios": ["basic", "random_move"]}
    for ev in results["evaluations"]:
        ev["summary"] = {**ev["summary"], "success_rate": 0.0, "episodes": 2}
        ev["seed"] = 0
    results["evaluations"] += [
        {**ev, "id": ev["id"] + "-rm", "scenario": "random_move"} for ev in results["evaluations"]
    ]
    text = results_markdown(results)
    assert text.index("Plumbing check, not a result") < text.index("## Evaluated on")
    assert "[0, 0]" not in text
    assert "| DRQ-CMA | 0% [0, 60] | 0% [0, 60] | 0% [0, 37] |" in text  # 0 of 4, 0 of 8
    verdicts = [line for line in text.splitlines() if line.startswith("| ") and "order" in line]
    assert len(verdicts) == 3  # basic, random_move, all scenarios: one each
    assert all("cannot decide" in line for line in verdicts)


def test_identical_training_curves_are_named_on_the_plot() -> None:
    from benchmarks.grasp.report import coinciding_curves

    a = (np.array([1.0, 2.0]), np.array([0.1, 0.2]))
    b = (np.array([1.0, 2.0]), np.array([0.1, 0.3]))
    curves = {"DRQ-CMA": a, "DRQ-EF": b, "DRQ-LF": a, "DRQ-SO": a}
    assert coinciding_curves(curves) == [["DRQ-CMA", "DRQ-LF", "DRQ-SO"]]
    assert coinciding_curves({"DRQ-CMA": a, "DRQ-EF": b}) == []


def test_transfer_table_has_one_table_per_transfer_scenario(tmp_path, monkeypatch) -> None:
    """Known answers per scenario: trained policies succeed on `basic` everywhere and on
    `varied` only on the engine they were trained on; each scenario gets its own table."""
    _fake_transfer_sweep(
        tmp_path,
        monkeypatch,
        lambda spec: (
            spec["policy"] in BASELINES or spec["scenario"] == "basic" or _trained_here(spec)
        ),
        "broken",
        scenarios=("basic", "varied"),
        train_sets=("pybullet",),
        train_set_scenarios=("basic", "varied"),
    )
    write_report(tmp_path)
    text = (tmp_path / "transfer.md").read_text()
    basic, varied = text.split("## `basic`")[1].split("## `varied`")
    assert "| DRQ-EF | pybullet | 100% [74, 100] | 100% [74, 100] |" in basic
    assert "| DRQ-EF | pybullet | 0% [0, 26] | 100% [74, 100] |" in varied
    assert "| DRQ-EF | sapien | 100% [74, 100] | 0% [0, 26] |" in varied
    rows = json.loads((tmp_path / "transfer.json").read_text())
    assert sorted({r["scenario"] for r in rows}) == ["basic", "varied"]

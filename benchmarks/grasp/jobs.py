"""The two kinds of sweep job: train one policy; evaluate one policy on one (backend, scenario).

Jobs are plain functions of JSON-able dicts returning JSON-able dicts, so they run the same in a
local process pool and on a Ray cluster. Any exception is caught by the sweep and recorded.
"""

from __future__ import annotations

import csv
import time
from pathlib import Path
from typing import Any

import numpy as np

LABEL_COLOURS = np.array([[20, 20, 30], [120, 160, 230], [240, 120, 60]], dtype=np.uint8)


def train_job(spec: dict[str, Any]) -> dict[str, Any]:
    """Train ``spec["encoder"]`` with ``spec["seed"]``; resumes a checkpoint left in its folder."""
    import dataclasses

    import torch

    from agents.config import TrainConfig, get_preset
    from agents.malloc import tune_malloc
    from agents.training import CHECKPOINT_NAME, Trainer

    mix = mix_overrides(spec, {f.name for f in dataclasses.fields(TrainConfig)})

    tune_malloc()  # jobs run in their own worker processes (see agents.malloc)
    start = time.perf_counter()
    run_dir = Path(spec["run_dir"])
    if spec.get("threads"):
        torch.set_num_threads(int(spec["threads"]))
    config = get_preset(
        spec["train_preset"],
        **{
            **spec["train_overrides"],
            "encoder": spec["encoder"],
            "seed": int(spec["seed"]),
            "backend": spec["backend"],
            **mix,
            "scenario": "basic",
            "out": str(run_dir),
            "progress": False,
        },
    )
    checkpoint = run_dir / CHECKPOINT_NAME
    trainer = Trainer(config, resume=checkpoint if checkpoint.is_file() else None)
    try:
        trainer.train()
    finally:
        trainer.close()
    return {
        "checkpoint": str(checkpoint),
        "image_size": config.image_size,
        "total_steps": config.total_steps,
        "curve": read_curve(run_dir / "train.csv", "batch_reward"),
        "train_success": read_curve(run_dir / "episode.csv", "success_rate"),
        "seconds": time.perf_counter() - start,
    }


def mix_overrides(spec: dict[str, Any], config_fields: set[str]) -> dict[str, Any]:
    """``{"backends": (...)}`` for a mixed-engine job, else ``{}``. Mixed-engine training is
    ``TrainConfig.backends`` (issue #13 item 5): on a checkout without that field the job is
    refused clearly instead of silently training on one engine."""
    if not spec.get("backends"):
        return {}
    if "backends" not in config_fields:
        raise ValueError(
            f"train set {'+'.join(spec['backends'])} needs TrainConfig.backends "
            "(mixed-engine training), which this checkout's agents.config lacks"
        )
    return {"backends": tuple(spec["backends"])}


def read_curve(path: Path, column: str) -> dict[str, list[float]]:
    """``{"step": [...], "value": [...]}`` of one CSV column, skipping empty cells."""
    steps, values = [], []
    if path.is_file():
        with open(path, newline="") as fh:
            for row in csv.DictReader(fh):
                cell = row.get(column, "")
                if cell not in ("", "nan"):
                    steps.append(float(row["step"]))
                    values.append(float(cell))
    return {"step": steps, "value": values}


def _policy(spec: dict[str, Any], env: Any) -> Any:
    """The job's policy: ``scripted``, or the encoder trained into ``spec["checkpoint"]``."""
    from agents.policies import PolicySpec, load_policy

    if spec["policy"] == "scripted":
        return load_policy("scripted", env)
    if spec.get("threads"):
        import torch

        torch.set_num_threads(int(spec["threads"]))
    return load_policy(PolicySpec("checkpoint", str(spec["checkpoint"])), env, device="cpu")


def eval_job(spec: dict[str, Any]) -> dict[str, Any]:
    """Evaluate one policy on one backend and scenario for ``episodes`` seeded trials."""
    from tactile_core.env import TactileGraspEnv
    from tactile_core.evaluation import evaluate, summarise

    start = time.perf_counter()
    video = spec.get("video_path")
    env = TactileGraspEnv(
        backend=spec["backend"],
        scenario=spec["scenario"],
        image_size=int(spec["image_size"]),
        render_mode="rgb_array" if video else None,
        # Per-trial variation: with it, the seeded trials are different episodes.
        variation=spec.get("variation"),
        gel_model=spec.get("gel_model", "indentation"),  # jobs written before #15 lack it
    )
    try:
        policy = _policy(spec, env)
        records = evaluate(env, policy, int(spec["episodes"]), seed=int(spec["eval_seed"]))
        if video:
            record_gif(env, policy, int(spec["eval_seed"]), Path(video))
    finally:
        env.close()
    return {
        "records": [r.to_dict() for r in records],
        "summary": summarise(records),
        "video": video,
        "seconds": time.perf_counter() - start,
    }


def compose_frame(obs: dict[str, np.ndarray], scene: np.ndarray) -> np.ndarray:
    """Segmentation, tactile and scene view side by side, at the scene view's height."""
    height = scene.shape[0]
    seg = LABEL_COLOURS[np.clip(obs["segmentation"][0], 0, 2)]
    tactile = np.asarray(obs["tactile"][0], dtype=np.float32)
    tactile = tactile / 255.0 if obs["tactile"].dtype == np.uint8 else tactile
    tac = np.repeat((np.clip(tactile, 0, 1) * 255).astype(np.uint8)[..., None], 3, axis=-1)
    scale = max(1, height // seg.shape[0])
    panels = [np.kron(p, np.ones((scale, scale, 1), dtype=np.uint8)) for p in (seg, tac)]
    return np.concatenate([*panels, scene[: panels[0].shape[0]]], axis=1)


def record_gif(env: Any, policy: Any, seed: int, path: Path, fps: int = 10) -> Path:
    """Play one episode and save it as an animated GIF."""
    import imageio.v2 as imageio

    obs, _ = env.reset(seed=seed)
    frames = [compose_frame(obs, env.render())]
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        frames.append(compose_frame(obs, env.render()))
        done = terminated or truncated
    path.parent.mkdir(parents=True, exist_ok=True)
    imageio.mimsave(path, frames, duration=1.0 / fps, loop=0)
    return path

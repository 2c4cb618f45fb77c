"""The two kinds of sweep job: train one policy; evaluate one policy on one (backend, scenario).

Jobs are plain functions of JSON-able dicts returning JSON-able dicts, so they run the same in a
local worker process and on a Ray cluster. Any exception is caught by the sweep and recorded.
Each takes an optional ``progress(done, total)`` callback: training reports env steps,
evaluation episodes.
"""

from __future__ import annotations

import csv
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

LABEL_COLOURS = np.array([[20, 20, 30], [120, 160, 230], [240, 120, 60]], dtype=np.uint8)
PANEL_TITLES = ("segmentation", "tactile", "scene")
MIN_FRAME_MS = 20
"""Browsers and viewers play a shorter GIF frame delay as 100 ms (or not at all)."""

Progress = Callable[[int, int], None]


class _ProgressBar:
    """What the trainer asks of its tqdm bar, reported to ``progress`` instead: in a sweep
    the jobs' bars are drawn by the sweep process, one line per worker."""

    def __init__(self, progress: Progress, total: int, initial: int) -> None:
        self.progress, self.total, self.n = progress, total, initial
        progress(initial, total)

    def update(self, n: int = 1) -> None:
        self.n += n
        self.progress(self.n, self.total)

    def set_postfix(self, **_: Any) -> None:
        pass

    def write(self, text: str) -> None:
        print(text, file=sys.stderr)

    def close(self) -> None:
        self.progress(self.n, self.total)


def train_job(spec: dict[str, Any], progress: Progress | None = None) -> dict[str, Any]:
    """Train ``spec["encoder"]`` with ``spec["seed"]``; resumes a checkpoint left in its folder.
    ``progress(step, total_steps)`` follows the env steps."""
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
    trainer_class = Trainer
    # The trainer draws its progress with ``_progress_bar()``; a sweep's worker sends it on.
    if progress is not None and hasattr(Trainer, "_progress_bar"):
        report = progress

        class ReportingTrainer(Trainer):
            def _progress_bar(self) -> Any:
                return _ProgressBar(report, self.config.total_steps, self.step)

        trainer_class = ReportingTrainer
    trainer = trainer_class(config, resume=checkpoint if checkpoint.is_file() else None)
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
    """The job's policy: a baseline (``scripted``, ``blind``), or the encoder trained into
    ``spec["checkpoint"]``."""
    from agents.policies import PolicySpec, load_policy

    if spec["policy"] in ("scripted", "blind"):
        return load_policy(spec["policy"], env)
    if spec.get("threads"):
        import torch

        torch.set_num_threads(int(spec["threads"]))
    return load_policy(PolicySpec("checkpoint", str(spec["checkpoint"])), env, device="cpu")


def eval_job(spec: dict[str, Any], progress: Progress | None = None) -> dict[str, Any]:
    """Evaluate one policy on one backend and scenario for ``episodes`` seeded trials;
    ``progress(episodes_done, episodes)`` after each."""
    from tactile_core.envs.evaluation import evaluate, summarise
    from tactile_core.envs.grasp_env import TactileGraspEnv
    from tactile_core.sensors import default_sensors

    start = time.perf_counter()
    video = spec.get("video_path")
    env = TactileGraspEnv(
        backend=spec["backend"],
        scenario=spec["scenario"],
        image_size=int(spec["image_size"]),
        render_mode="rgb_array" if video else None,
        # Per-trial variation: with it, the seeded trials are different episodes.
        variation=spec.get("variation"),
        # Jobs written before #15 lack gel_model.
        sensors=default_sensors(gel_model=spec.get("gel_model", "indentation")),
    )
    try:
        policy = _policy(spec, env)
        episodes = int(spec["episodes"])
        done: list[Any] = []

        def report(record: Any) -> None:
            done.append(record)
            if progress is not None:
                progress(len(done), episodes)

        records = evaluate(env, policy, episodes, seed=int(spec["eval_seed"]), progress=report)
        if video:
            title = f"{spec['policy']} on {spec['backend']}, {spec['scenario']}"
            record_gif(env, policy, int(spec["eval_seed"]), Path(video), title=title)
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


def annotate_frame(
    frame: np.ndarray,
    titles: tuple[str, ...] = PANEL_TITLES,
    footer: str = "",
    header: str = "",
) -> np.ndarray:
    """``frame`` (panels of equal width side by side) with a strip above naming each panel
    (and ``header`` before the names, if any) and a strip below holding ``footer``."""
    from PIL import Image, ImageDraw

    width = frame.shape[1]
    strip = 16
    image = Image.new("RGB", (width, frame.shape[0] + 2 * strip), (255, 255, 255))
    image.paste(Image.fromarray(np.ascontiguousarray(frame[..., :3])), (0, strip))
    draw = ImageDraw.Draw(image)
    panel = width // max(1, len(titles))
    for k, name in enumerate(titles):
        draw.text((k * panel + 4, 2), name, fill=(0, 0, 0))
    if header:
        draw.text((width - 6 * len(header) - 4, 2), header, fill=(90, 90, 90))
    draw.text((4, frame.shape[0] + strip + 2), footer, fill=(0, 0, 0))
    return np.asarray(image)


def frame_ms(dt_s: float) -> int:
    """A GIF frame delay in whole milliseconds for ``dt_s`` of simulated time (>= 20 ms)."""
    return max(MIN_FRAME_MS, round(1000 * dt_s))


def save_gif(path: Path, frames: list[np.ndarray], duration_ms: int) -> Path:
    """An animated, looping GIF whose every frame lasts ``duration_ms`` (Pillow takes
    milliseconds; imageio's v2 ``mimsave`` took seconds here and wrote 0 ms delays)."""
    from PIL import Image

    images = [Image.fromarray(np.ascontiguousarray(f)) for f in frames]
    path.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(
        path,
        save_all=True,
        append_images=images[1:],
        duration=max(MIN_FRAME_MS, int(duration_ms)),
        loop=0,
    )
    return path


def retime_gif(path: Path, dt_s: float, title: str = "") -> Path:
    """Rewrite a GIF made before frame delays were set (one frame per control step of
    ``dt_s``): each frame lasts ``dt_s``, panels titled, the step written below. For GIFs that
    cannot be re-recorded cheaply; the outcome is not known here, so it is not written."""
    from PIL import Image, ImageSequence

    with Image.open(path) as gif:
        raw = [np.asarray(frame.convert("RGB")) for frame in ImageSequence.Iterator(gif)]
    steps = len(raw) - 1
    frames = [
        annotate_frame(f, header=title, footer=f"step {k}/{steps}, t = {k * dt_s:.2f} s")
        for k, f in enumerate(raw)
    ]
    return save_gif(path, frames, frame_ms(dt_s))


def record_gif(env: Any, policy: Any, seed: int, path: Path, title: str = "") -> Path:
    """Play one episode and save it as an animated GIF at the env's control rate (one frame
    per step), each panel titled, with the step and, on the last frames, the outcome."""
    from tactile_core.envs.evaluation import OUTCOMES

    dt_s = float(getattr(getattr(env.unwrapped, "simulation", None), "control_dt_s", 0.05))
    obs, info = env.reset(seed=seed)
    raw = [compose_frame(obs, env.render())]
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        raw.append(compose_frame(obs, env.render()))
        done = terminated or truncated
    outcome = next((k for k in OUTCOMES[:4] if info.get(k)), "truncated")
    steps = len(raw) - 1
    frames = [
        annotate_frame(
            f,
            header=title,
            footer=f"step {k}/{steps}, t = {k * dt_s:.2f} s"
            + (f"  outcome: {outcome}" if k == steps else ""),
        )
        for k, f in enumerate(raw)
    ]
    # The last frame held for a second: the outcome can be read before the loop restarts.
    frames += [frames[-1]] * max(0, round(1.0 / dt_s) - 1)
    return save_gif(path, frames, frame_ms(dt_s))

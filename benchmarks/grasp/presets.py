"""Sweep presets of the grasp benchmark: which methods, seeds, sizes and budgets.

- ``smoke``: every stage of the pipeline in minutes on a 2-core CPU (used by ``.ci/run``); the
  policies are barely trained and the numbers mean nothing beyond "it runs".
- ``cpu``: sized to finish within about two hours on a 2-core CPU, all methods, two seeds.
- ``paper``: the paper's settings (128x128, batch 216, 20k random steps): meant for a GPU.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from tactile_core.validation import require_int_range

METHODS: dict[str, str] = {"DRQ-CMA": "csca", "DRQ-EF": "ef", "DRQ-LF": "lf", "DRQ-SO": "so"}
"""Paper name -> encoder registry name."""
BASELINE = "scripted"


@dataclass(frozen=True)
class SweepPreset:
    name: str
    train_preset: str
    """Base :mod:`agents` preset of every training run."""
    backend: str = "pybullet"
    """Backend that training runs on (the command line's ``--backend`` overrides it)."""
    train_overrides: dict[str, Any] = field(default_factory=dict)
    """TrainConfig fields set on top of ``train_preset``."""
    methods: tuple[str, ...] = tuple(METHODS)
    seeds: tuple[int, ...] = (0, 1)
    scenarios: tuple[str, ...] = ("basic", "random_move", "more_objects")
    eval_episodes: int = 20
    """Trials per (policy, backend, scenario)."""
    cross_engine_episodes: int | None = None
    """Trials on the other engines (None: eval_episodes)."""
    workers: int = 2
    """Local worker processes (or concurrent Ray tasks)."""
    video: bool = True
    """Record one evaluation episode per method as a GIF."""

    def __post_init__(self) -> None:
        unknown = [m for m in self.methods if m not in METHODS]
        if unknown:
            raise ValueError(f"unknown methods {unknown}; valid names: {', '.join(METHODS)}")
        if not self.seeds:
            raise ValueError("seeds must name at least one seed")
        require_int_range("eval_episodes", self.eval_episodes, 1)
        require_int_range("workers", self.workers, 1)


PRESETS: dict[str, SweepPreset] = {
    "smoke": SweepPreset(
        name="smoke",
        train_preset="cpu-tiny",
        train_overrides={
            "total_steps": 160,
            "random_steps": 96,
            "batch_size": 16,
            "eval_every": 0,
            "log_every": 16,
            "checkpoint_every": 80,
            "save_replay": False,
        },
        seeds=(0,),
        eval_episodes=2,
        cross_engine_episodes=1,
    ),
    # SAPIEN steps the task ~6x faster than PyBullet on this CPU (55 vs 9 env steps/s); CSCA
    # updates dominate the budget (~0.7 s each at 64x64, batch 32), so 1,000 updates per run
    # keep 8 runs plus 675 evaluation episodes within about an hour on 2 cores.
    "cpu": SweepPreset(
        name="cpu",
        train_preset="cpu-small",
        backend="sapien",
        train_overrides={
            "total_steps": 1_500,
            "random_steps": 500,
            "batch_size": 32,
            "eval_every": 0,
            "log_every": 50,
            "checkpoint_every": 500,
        },
        seeds=(0, 1),
        eval_episodes=20,
        cross_engine_episodes=5,
    ),
    "paper": SweepPreset(
        name="paper",
        train_preset="paper",
        train_overrides={"eval_every": 0},
        seeds=(0, 1, 2),
        eval_episodes=20,
        workers=1,
    ),
}


def get_sweep_preset(name: str) -> SweepPreset:
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; valid names: {', '.join(sorted(PRESETS))}")
    return PRESETS[name]

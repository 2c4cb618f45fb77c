"""Run a policy for seeded episodes and summarise the outcomes (any env with this layout).

A policy is any callable ``obs -> action``. Each episode gives one :class:`EpisodeRecord`; a
simulation blow-up ends its episode with ``sim_error`` set and the run goes on.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

Policy = Callable[[Mapping[str, NDArray]], NDArray[np.float32]]
OUTCOMES: tuple[str, ...] = ("success", "dropped", "broken", "sim_error", "truncated")


@dataclass(frozen=True)
class EpisodeRecord:
    seed: int
    object: str
    outcome: str
    """One of ``OUTCOMES``."""
    episode_return: float
    steps: int
    peak_pad_force_n: float
    peak_compression: float
    seconds: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def run_episode(env: gym.Env, policy: Policy, seed: int) -> EpisodeRecord:
    """One episode; a policy with a ``reset()`` method (per-episode state) is reset first."""
    if hasattr(policy, "reset"):
        policy.reset()
    obs, info = env.reset(seed=seed)
    start = time.perf_counter()
    total, steps = 0.0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        total += float(reward)
        steps += 1
        if terminated or truncated:
            break
    outcome = next((k for k in OUTCOMES[:4] if info.get(k)), "truncated")
    return EpisodeRecord(
        seed=seed,
        object=str(info.get("object", "")),
        outcome=outcome,
        episode_return=total,
        steps=steps,
        peak_pad_force_n=float(info.get("peak_pad_force_n", float("nan"))),
        peak_compression=float(info.get("peak_compression", float("nan"))),
        seconds=time.perf_counter() - start,
    )


def evaluate(
    env: gym.Env,
    policy: Policy,
    episodes: int,
    seed: int = 0,
    progress: Callable[[EpisodeRecord], None] | None = None,
) -> list[EpisodeRecord]:
    """``episodes`` episodes with seeds ``seed, seed + 1, ...``."""
    records = []
    for k in range(episodes):
        record = run_episode(env, policy, seed + k)
        records.append(record)
        if progress is not None:
            progress(record)
    return records


def summarise(records: Sequence[EpisodeRecord]) -> dict[str, float]:
    """Outcome rates, mean return, mean peak pad force and env steps per second."""
    n = max(1, len(records))
    summary = {f"{k}_rate": sum(r.outcome == k for r in records) / n for k in OUTCOMES}
    summary["episodes"] = len(records)
    summary["mean_return"] = float(np.mean([r.episode_return for r in records])) if records else 0
    summary["mean_peak_pad_force_n"] = (
        float(np.mean([r.peak_pad_force_n for r in records])) if records else 0.0
    )
    seconds = sum(r.seconds for r in records)
    summary["env_steps_per_s"] = sum(r.steps for r in records) / seconds if seconds else 0.0
    return summary

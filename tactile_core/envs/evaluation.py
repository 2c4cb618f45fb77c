"""Run a policy for seeded episodes and summarise the outcomes (any env with this layout).

A policy is any callable ``obs -> action``. Each episode gives one :class:`EpisodeRecord`; a
simulation fault ends its episode with outcome ``sim_error`` (its reason in ``error``) and the
run goes on. That covers an env that reports the fault in ``info`` (``TactileGrasp-v0`` does,
for any exception out of its backend) and an env whose ``reset()`` or ``step()`` raises: the
exception is recorded, the env is reset for the next episode, and every other record is kept.
A ``ValueError`` from the env (a refused argument, action or object) is a mistake in the
inputs, repeated by every episode, so it is raised, not recorded.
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
    error: str = ""
    """Why a ``sim_error`` episode failed (the env's ``sim_error_reason`` or the exception
    raised, ``"Type: message"``); empty otherwise."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def run_episode(env: gym.Env, policy: Policy, seed: int) -> EpisodeRecord:
    """One episode; a policy with a ``reset()`` method (per-episode state) is reset first.

    An exception other than ``ValueError`` out of ``env.reset()`` or ``env.step()`` ends the
    episode as ``sim_error`` with the exception in ``error`` (see the module docstring); one
    raised by the policy is the caller's and propagates.
    """
    if hasattr(policy, "reset"):
        policy.reset()
    start = time.perf_counter()
    total, steps = 0.0, 0
    info: dict[str, Any] = {}
    try:
        obs, info = env.reset(seed=seed)
    except ValueError:
        raise
    except Exception as exc:
        return _failed(seed, info, total, steps, start, exc)
    while True:
        action = policy(obs)
        try:
            obs, reward, terminated, truncated, info = env.step(action)
        except ValueError:
            raise
        except Exception as exc:
            return _failed(seed, info, total, steps + 1, start, exc)
        total += float(reward)
        steps += 1
        if terminated or truncated:
            break
    outcome = next((k for k in OUTCOMES[:4] if info.get(k)), "truncated")
    error = str(info.get("sim_error_reason", "")) if outcome == "sim_error" else ""
    return EpisodeRecord(
        seed=seed,
        object=str(info.get("object", "")),
        outcome=outcome,
        episode_return=total,
        steps=steps,
        peak_pad_force_n=float(info.get("peak_pad_force_n", float("nan"))),
        peak_compression=float(info.get("peak_compression", float("nan"))),
        seconds=time.perf_counter() - start,
        error=error,
    )


def _failed(
    seed: int, info: Mapping[str, Any], total: float, steps: int, start: float, exc: Exception
) -> EpisodeRecord:
    """The record of an episode that an exception out of the env ended."""
    message = " ".join(str(exc).split())
    return EpisodeRecord(
        seed=seed,
        object=str(info.get("object", "")),
        outcome="sim_error",
        episode_return=total,
        steps=steps,
        peak_pad_force_n=float(info.get("peak_pad_force_n", float("nan"))),
        peak_compression=float(info.get("peak_compression", float("nan"))),
        seconds=time.perf_counter() - start,
        error=f"{type(exc).__name__}: {message}" if message else type(exc).__name__,
    )


def evaluate(
    env: gym.Env,
    policy: Policy,
    episodes: int,
    seed: int = 0,
    progress: Callable[[EpisodeRecord], None] | None = None,
) -> list[EpisodeRecord]:
    """``episodes`` episodes with seeds ``seed, seed + 1, ...``; an episode that a fault ends
    is recorded (outcome ``sim_error``) and the next one runs."""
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

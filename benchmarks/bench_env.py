"""Env steps per second with full observations, against the bare physics of the same backend.

Every env step is timed twice over: in total, and inside the backend (``step`` + ``state``),
through a timing proxy around the backend, in the same run. The difference is what the core adds:
rendering the segmentation and both tactile pads, judging the outcome, the reward. The ratio of
that overhead to the env step is the figure the README reports (target <= 25%).

    python -m benchmarks.bench_env --backends pybullet sapien --episodes 2 --image-size 128
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

import tactile_core as tc
from tactile_core.env import TactileGraspEnv

from .common import markdown_table, write_outputs


class TimedBackend:
    """Forwards to a backend, adding up the seconds spent in ``step`` and ``state``."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.seconds = 0.0
        self.steps = 0

    def step(self, command: tc.GripperCommand) -> None:
        t = time.perf_counter()
        self.inner.step(command)
        self.seconds += time.perf_counter() - t
        self.steps += 1

    def state(self) -> tc.BackendState:
        t = time.perf_counter()
        s = self.inner.state()
        self.seconds += time.perf_counter() - t
        return s

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def measure(backend: str, episodes: int, image_size: int, renderer: str) -> dict[str, Any]:
    env = TactileGraspEnv(backend=backend, image_size=image_size, renderer=renderer, seed=0)
    policy = tc.ScriptedGraspPolicy()
    env.reset(seed=0)
    timed = TimedBackend(env._backend)
    env._backend = timed  # type: ignore[assignment]
    env_seconds, env_steps = 0.0, 0
    backend_seconds, backend_steps = 0.0, 0
    for ep in range(episodes):
        obs, _ = env.reset(seed=ep)
        timed.seconds, timed.steps = 0.0, 0  # count agent steps only, not reset's descent
        done = False
        while not done:
            action = policy(obs)
            t = time.perf_counter()
            obs, _, terminated, truncated, _ = env.step(action)
            env_seconds += time.perf_counter() - t
            env_steps += 1
            done = terminated or truncated
        backend_seconds += timed.seconds
        backend_steps += timed.steps
    control_dt = env.simulation.control_dt_s
    env.close()
    per_step = env_seconds / env_steps
    per_backend = backend_seconds / max(1, backend_steps)
    overhead = max(0.0, per_step - per_backend)
    return {
        "backend": backend,
        "renderer": renderer,
        "image_size": image_size,
        "env_steps_per_s": 1.0 / per_step,
        "physics_real_time_factor": control_dt / per_backend,
        "env_real_time_factor": control_dt / per_step,
        "backend_ms_per_env_step": 1e3 * per_backend,
        "core_ms_per_env_step": 1e3 * overhead,
        "core_fraction_of_env_step": overhead / per_step,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backends", nargs="+", default=tc.backend_names())
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--image-size", type=int, default=128)
    parser.add_argument("--renderer", default="auto")
    parser.add_argument("--out", default="benchmarks/out")
    args = parser.parse_args(argv)
    rows = [measure(b, args.episodes, args.image_size, args.renderer) for b in args.backends]
    headers = [
        "backend",
        "env steps/s",
        "physics steps/s",
        "backend ms/step",
        "core ms/step",
        "core share of env step",
    ]
    table = markdown_table(
        headers,
        [
            [
                r["backend"],
                r["env_steps_per_s"],
                r["physics_steps_per_s"],
                r["backend_ms_per_env_step"],
                r["core_ms_per_env_step"],
                f"{100 * r['core_fraction_of_env_step']:.1f}%",
            ]
            for r in rows
        ],
    )
    print(table)
    write_outputs(args.out, "bench_env", rows, table)


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()

"""Soak: many episodes and make/close cycles; memory, file handles and threads over time.

Runs episodes with random, always-close and scripted actions in turn (one env per backend),
checks every observation (inside its space, no NaN) and reports the resident memory, open file
descriptors and threads after a warm-up and at the end, then as many make / reset / close
cycles. Growth is measured from the end of the warm-up, so one-off allocations (engine start,
first meshes, caches) are not counted as a leak.

    python -m benchmarks.soak --backend sapien --episodes 1000 --cycles 200
    python -m benchmarks.soak --backend pybullet --episodes 100 --cycles 20

``--max-growth-mb-per-1000 X`` also checks the row (:func:`check`) and exits 1 on a failure;
the nightly tier (``python -m benchmarks.nightly``) runs both with their memory bounds. The
CI test (``tests/test_soak.py``) runs a short soak with every check but the memory slope,
which only a long run measures.
"""

from __future__ import annotations

import argparse
import gc
import os
import threading
import time
from typing import Any

import gymnasium as gym
import numpy as np

import tactile_core as tc

from .common import markdown_table, write_outputs

POLICIES = ("random", "close", "scripted")

#: The long soaks of the nightly tier: backend -> (episodes, make/close cycles, bound on the
#: resident memory's growth in MB per 1,000 episodes after a 30-episode warm-up).
LONG_SOAKS: dict[str, tuple[int, int, float]] = {
    "sapien": (1000, 200, 20.0),
    "pybullet": (100, 20, 200.0),
}


def resources(collect: bool = True) -> dict[str, float]:
    """Resident memory (MB), open file descriptors and threads of this process, after a
    garbage collection unless ``collect`` is false (progress lines must not change the run)."""
    if collect:
        gc.collect()
    rss_kb = 0.0
    threads = float(threading.active_count())
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                rss_kb = float(line.split()[1])
            elif line.startswith("Threads:"):
                threads = float(line.split()[1])
    return {
        "rss_mb": rss_kb / 1024.0,
        "fds": float(len(os.listdir("/proc/self/fd"))),
        "threads": threads,
    }


def run_episode(env: gym.Env, policy: str, seed: int) -> dict[str, Any]:
    """One episode; every observation checked. Returns its outcome and length."""
    rng = np.random.default_rng(seed)
    scripted = tc.ScriptedGraspPolicy.for_env(env)
    obs, info = env.reset(seed=seed)
    space = env.observation_space
    steps, bad = 0, 0
    done = False
    while not done:
        if policy == "random":
            action = rng.uniform(-1.0, 1.0, (1,)).astype(np.float32)
        elif policy == "close":
            action = np.ones(1, np.float32)
        else:
            action = scripted(obs)
        obs, _, terminated, truncated, info = env.step(action)
        steps += 1
        finite = all(np.isfinite(v).all() for v in obs.values() if v.dtype.kind == "f")
        bad += int(not (finite and space.contains(obs)))
        done = terminated or truncated
    outcome = next((k for k in ("success", "broken", "dropped", "sim_error") if info[k]), "none")
    return {"steps": steps, "bad_observations": bad, "outcome": outcome}


def soak(
    backend: str,
    episodes: int,
    cycles: int,
    image_size: int,
    warmup: int,
    progress_every: int = 0,
    cycle_warmup: int = 0,
) -> dict[str, Any]:
    """Run the soak; ``progress_every`` > 0 prints a line (episodes, env steps, seconds,
    resident memory) every that many episodes, for logs of long runs. ``cycle_warmup``
    make/close cycles run before the measured ``cycles`` (a short soak's first few cycles
    still make one-off allocations, e.g. a PyBullet step of about 20 MB at the second)."""
    env = gym.make(tc.ENV_ID, backend=backend, image_size=image_size, scenario="more_objects")
    outcomes: dict[str, int] = {}
    bad, steps = 0, 0
    start = time.perf_counter()
    before: dict[str, float] = {}
    for ep in range(episodes):
        if ep == warmup:
            before = resources()
        result = run_episode(env, POLICIES[ep % len(POLICIES)], seed=ep)
        outcomes[result["outcome"]] = outcomes.get(result["outcome"], 0) + 1
        bad += result["bad_observations"]
        steps += result["steps"]
        if progress_every > 0 and (ep + 1) % progress_every == 0:
            print(
                f"{backend}: {ep + 1}/{episodes} episodes, {steps} env steps, "
                f"{time.perf_counter() - start:.0f} s, {resources(collect=False)['rss_mb']:.0f} MB",
                flush=True,
            )
    after = resources()
    env.close()
    episode_s = time.perf_counter() - start
    for k in range(cycle_warmup):
        e = gym.make(tc.ENV_ID, backend=backend, image_size=image_size)
        e.reset(seed=cycles + k)
        e.step(np.zeros(1, np.float32))
        e.close()
    cycle_before = resources()
    cycle_rss_mb = []  # after each cycle: a one-off jump and a steady leak look different
    for k in range(cycles):
        e = gym.make(tc.ENV_ID, backend=backend, image_size=image_size)
        e.reset(seed=k)
        e.step(np.zeros(1, np.float32))
        e.close()
        cycle_rss_mb.append(round(resources()["rss_mb"], 1))
    cycle_after = resources()
    measured = max(1, episodes - warmup)
    return {
        "backend": backend,
        "episodes": episodes,
        "warmup_episodes": warmup,
        "env_steps": steps,
        "bad_observations": bad,
        "outcomes": outcomes,
        "episode_seconds": episode_s,
        "rss_mb": [before.get("rss_mb", 0.0), after["rss_mb"]],
        "rss_growth_mb_per_1000_episodes": (after["rss_mb"] - before.get("rss_mb", after["rss_mb"]))
        * 1000.0
        / measured,
        "fds": [before.get("fds", 0.0), after["fds"]],
        "threads": [before.get("threads", 0.0), after["threads"]],
        "cycles": cycles,
        "cycle_warmup": cycle_warmup,
        "cycle_rss_growth_mb": cycle_after["rss_mb"] - cycle_before["rss_mb"],
        "cycle_rss_mb": [round(cycle_before["rss_mb"], 1), *cycle_rss_mb],
        "cycle_fd_growth": cycle_after["fds"] - cycle_before["fds"],
        "cycle_thread_growth": cycle_after["threads"] - cycle_before["threads"],
    }


def check(row: dict[str, Any], max_growth_mb_per_1000: float | None) -> list[str]:
    """What is wrong with a soak's row (empty when nothing): every observation valid, no
    simulator error, both a success and a broken object among the outcomes, no file handle or
    thread left behind (episodes or make/close cycles), at most 20 MB over the make/close
    cycles, and, when ``max_growth_mb_per_1000`` is given, the resident memory's growth per
    1,000 episodes after the warm-up below it (a slope only a long soak measures)."""
    failures = []
    if row["bad_observations"] != 0:
        failures.append(f"{row['bad_observations']} observations outside their space or NaN")
    outcomes = row["outcomes"]
    if outcomes.get("sim_error", 0) != 0:
        failures.append(f"{outcomes['sim_error']} episodes ended in a simulator error")
    if not (outcomes.get("success", 0) > 0 and outcomes.get("broken", 0) > 0):
        failures.append(f"outcomes {outcomes}: expected both a success and a broken object")
    growth = row["rss_growth_mb_per_1000_episodes"]
    if max_growth_mb_per_1000 is not None and not growth < max_growth_mb_per_1000:
        failures.append(
            f"resident memory grew {growth:.2f} MB per 1000 episodes "
            f"(limit {max_growth_mb_per_1000})"
        )
    if not (row["fds"][1] <= row["fds"][0] + 2 and row["cycle_fd_growth"] <= 2):
        failures.append(
            f"file descriptors {row['fds']}, {row['cycle_fd_growth']:+.0f} over the cycles"
        )
    if not (row["threads"][1] <= row["threads"][0] and row["cycle_thread_growth"] <= 0):
        failures.append(
            f"threads {row['threads']}, {row['cycle_thread_growth']:+.0f} over the cycles"
        )
    if not row["cycle_rss_growth_mb"] < 20.0:
        failures.append(f"make/close cycles grew {row['cycle_rss_growth_mb']:.1f} MB (limit 20)")
    return failures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", default="sapien")
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--cycles", type=int, default=200)
    parser.add_argument("--warmup", type=int, default=30, help="episodes before measuring")
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--progress-every", type=int, default=0, help="print every N episodes")
    parser.add_argument("--out", default="benchmarks/out")
    parser.add_argument(
        "--max-growth-mb-per-1000",
        type=float,
        default=None,
        help="check the row (exit 1 on a failure), with this bound on the memory slope",
    )
    args = parser.parse_args(argv)
    if args.backend not in tc.backend_names():
        parser.error(f"--backend {args.backend!r}: valid names: {', '.join(tc.backend_names())}")
    if args.episodes <= args.warmup or args.warmup < 0 or args.cycles < 0:
        parser.error("--episodes must exceed --warmup >= 0, and --cycles must be >= 0")
    if args.max_growth_mb_per_1000 is not None and not args.max_growth_mb_per_1000 > 0:
        parser.error(f"--max-growth-mb-per-1000 must be > 0, got {args.max_growth_mb_per_1000}")
    row = soak(
        args.backend, args.episodes, args.cycles, args.image_size, args.warmup, args.progress_every
    )
    table = markdown_table(
        [
            "backend",
            "episodes",
            "env steps",
            "bad obs",
            "RSS MB (start, end)",
            "growth MB / 1000 ep",
            "fds",
            "threads",
            "make/close cycles: RSS, fds, threads",
        ],
        [
            [
                row["backend"],
                row["episodes"],
                row["env_steps"],
                row["bad_observations"],
                f"{row['rss_mb'][0]:.0f}, {row['rss_mb'][1]:.0f}",
                row["rss_growth_mb_per_1000_episodes"],
                f"{row['fds'][0]:.0f} -> {row['fds'][1]:.0f}",
                f"{row['threads'][0]:.0f} -> {row['threads'][1]:.0f}",
                f"{row['cycle_rss_growth_mb']:+.1f} MB, {row['cycle_fd_growth']:+.0f}, "
                f"{row['cycle_thread_growth']:+.0f} ({row['cycles']})",
            ]
        ],
    )
    print(table)
    print("outcomes:", row["outcomes"])
    limit = args.max_growth_mb_per_1000
    failures = [] if limit is None else check(row, limit)
    row["checked"] = {"max_growth_mb_per_1000": limit, "failures": failures}
    write_outputs(args.out, f"soak_{args.backend}", row, table)
    for failure in failures:
        print(f"soak {args.backend}: {failure}")
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())

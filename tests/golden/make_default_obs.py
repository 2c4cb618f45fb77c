"""Record the golden hashes of the default observations (run deliberately, then commit).

Two records, each one scripted-baseline episode per backend with a SHA-256 of every observation
array at every step; ``tests/test_sensor_defaults.py`` replays them and compares:

- ``default_obs.json``: the default sensor tuple (its ``tactile`` the indentation gel since #15).
  Regenerate only when a change of the default observations is intended:
  ``python tests/golden/make_default_obs.py``.
- ``paper_obs.json``: the paper's observations (``default_sensors(gel_model="proximity")``),
  recorded before sensors became plug-ins and never regenerated: they must keep being
  reproduced bit for bit (``python tests/golden/make_default_obs.py --check-paper`` compares).
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import tactile_core as tc

GOLDEN = Path(__file__).with_name("default_obs.json")
PAPER_GOLDEN = Path(__file__).with_name("paper_obs.json")
EPISODE = {"image_size": 128, "seed": 7, "scenario": "basic"}
PAPER = {"sensors": tc.sensors.default_sensors(gel_model="proximity")}
"""Env kwargs of the paper's observations and reward, the library's defaults before #15."""


def digest(obs: dict[str, np.ndarray]) -> dict[str, str]:
    out = {}
    for key in sorted(obs):
        a = np.ascontiguousarray(obs[key])
        h = hashlib.sha256(f"{a.dtype}{a.shape}".encode())
        h.update(a.tobytes())
        out[key] = h.hexdigest()
    return out


def run_episode(backend: str, **env_kwargs: Any) -> list[dict[str, str]]:
    """Hashes of one scripted episode; the baseline tuned to the env's ``tactile`` model."""
    env = gym.make(tc.ENV_ID, backend=backend, **{**EPISODE, **env_kwargs})
    policy = tc.ScriptedGraspPolicy.for_env(env)
    obs, _ = env.reset(seed=EPISODE["seed"])
    hashes = [digest(obs)]
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        hashes.append(digest(obs))
        done = terminated or truncated
    env.close()
    return hashes


def record(**env_kwargs: Any) -> dict[str, Any]:
    return {
        "episode": EPISODE,
        "steps": {b: run_episode(b, **env_kwargs) for b in ("pybullet", "sapien")},
    }


if __name__ == "__main__":
    if sys.argv[1:] == ["--check-paper"]:
        same = record(**PAPER) == json.loads(PAPER_GOLDEN.read_text())
        print(f"paper tuple reproduces {PAPER_GOLDEN.name}: {same}")
        sys.exit(0 if same else 1)
    rec = record()
    GOLDEN.write_text(json.dumps(rec, indent=1) + "\n")
    print(f"wrote {GOLDEN}: " + ", ".join(f"{b} {len(s)} frames" for b, s in rec["steps"].items()))

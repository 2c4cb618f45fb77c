"""Record the golden hashes of the default observations (run deliberately, then commit).

The default sensor tuple must reproduce the observations of the library before sensors became
plug-ins, bit for bit. This script runs the scripted baseline for one episode per backend and
stores a SHA-256 of every observation array at every step; ``tests/test_sensor_defaults.py``
replays the same episode and compares. Regenerate only when a change of the default
observations is intended:  ``python tests/golden/make_default_obs.py``.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import gymnasium as gym
import numpy as np

import tactile_core as tc

GOLDEN = Path(__file__).with_name("default_obs.json")
EPISODE = {"image_size": 128, "seed": 7, "scenario": "basic"}


def digest(obs: dict[str, np.ndarray]) -> dict[str, str]:
    out = {}
    for key in sorted(obs):
        a = np.ascontiguousarray(obs[key])
        h = hashlib.sha256(f"{a.dtype}{a.shape}".encode())
        h.update(a.tobytes())
        out[key] = h.hexdigest()
    return out


def run_episode(backend: str, **env_kwargs: object) -> list[dict[str, str]]:
    env = gym.make(tc.ENV_ID, backend=backend, **{**EPISODE, **env_kwargs})
    policy = tc.ScriptedGraspPolicy()
    obs, _ = env.reset(seed=EPISODE["seed"])
    hashes = [digest(obs)]
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        hashes.append(digest(obs))
        done = terminated or truncated
    env.close()
    return hashes


if __name__ == "__main__":
    record = {"episode": EPISODE, "steps": {b: run_episode(b) for b in ("pybullet", "sapien")}}
    GOLDEN.write_text(json.dumps(record, indent=1) + "\n")
    print(
        f"wrote {GOLDEN}: " + ", ".join(f"{b} {len(s)} frames" for b, s in record["steps"].items())
    )

"""Record the golden hashes of the default observations (run deliberately, then commit).

Each record is one scripted-baseline episode per backend with a SHA-256 of every observation
array at every step; ``tests/test_sensor_defaults.py`` replays them and compares. Two episodes
cover the catalogue objects of ``basic``: :data:`EPISODE` (seed 7, which draws the box) and
:data:`CYLINDER` (seed 1, the cylinder), both at 128 px.

- ``default_obs.json``, ``default_obs_cylinder.json``: the default sensor tuple (its
  ``tactile`` the indentation gel). Regenerate both only when a change of the default
  observations is intended: ``python tests/golden/make_default_obs.py``.
- ``paper_obs.json``, ``paper_obs_cylinder.json``: the paper's observations
  (``default_sensors(gel_model="proximity")``) on the objects' sensing surfaces, as the
  library gives them today; never regenerated (``--check-paper`` compares). They are not the
  observations of the library before sensors became plug-ins: its touch images came from the
  tetrahedral meshes' boundaries, and from the first contact on they differ.
- ``pre_plugins_obs.json``, ``pre_plugins_obs_cylinder.json``: the library before sensors
  became plug-ins (commit f2688e0: the first its own record, the second recorded with that
  commit's code in a git worktree). ``gel_model="proximity"`` with the objects'
  ``sensing_resolution_m=None`` (:func:`pre_plugins_kwargs`) reproduces them bit for bit.
"""

from __future__ import annotations

import hashlib
import json
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import tactile_core as tc

GOLDEN = Path(__file__).with_name("default_obs.json")
PAPER_GOLDEN = Path(__file__).with_name("paper_obs.json")
EPISODE: dict[str, Any] = {"image_size": 128, "seed": 7, "scenario": "basic"}
"""The first golden episode (``basic`` draws the box with seed 7)."""
CYLINDER: dict[str, Any] = {"image_size": 128, "seed": 1, "scenario": "basic", "object": "cylinder"}
"""The second: the other catalogue object of ``basic``."""
PAPER = {"sensors": tc.sensors.default_sensors(gel_model="proximity")}
"""Env kwargs of the paper's observations and reward, the library's defaults before #15."""
DEFAULT_GOLDENS = {
    "box": (EPISODE, GOLDEN),
    "cylinder": (CYLINDER, Path(__file__).with_name("default_obs_cylinder.json")),
}
PAPER_GOLDENS = {
    "box": (EPISODE, PAPER_GOLDEN),
    "cylinder": (CYLINDER, Path(__file__).with_name("paper_obs_cylinder.json")),
}
PRE_PLUGIN_GOLDENS = {
    "box": (EPISODE, Path(__file__).with_name("pre_plugins_obs.json")),
    "cylinder": (CYLINDER, Path(__file__).with_name("pre_plugins_obs_cylinder.json")),
}


def pre_plugins_kwargs(obj: str) -> dict[str, Any]:
    """Env kwargs that reproduce the library before sensors became plug-ins on catalogue
    object ``obj``: the paper's gel and the object rendered from its tetrahedral mesh's
    boundary (``sensing_resolution_m=None``), as every sensor rendered it then."""
    spec = replace(tc.OBJECTS.get(obj), sensing_resolution_m=None)
    return {**PAPER, "object": spec}


def digest(obs: dict[str, np.ndarray]) -> dict[str, str]:
    out = {}
    for key in sorted(obs):
        a = np.ascontiguousarray(obs[key])
        h = hashlib.sha256(f"{a.dtype}{a.shape}".encode())
        h.update(a.tobytes())
        out[key] = h.hexdigest()
    return out


def run_episode(
    backend: str, episode: dict[str, Any] | None = None, **env_kwargs: Any
) -> list[dict[str, str]]:
    """Hashes of one scripted episode (default :data:`EPISODE`); the baseline tuned to the
    env's ``tactile`` model."""
    episode = EPISODE if episode is None else episode
    env = gym.make(tc.ENV_ID, backend=backend, **{**episode, **env_kwargs})
    policy = tc.ScriptedGraspPolicy.for_env(env)
    obs, _ = env.reset(seed=episode["seed"])
    hashes = [digest(obs)]
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        hashes.append(digest(obs))
        done = terminated or truncated
    env.close()
    return hashes


def record(episode: dict[str, Any] | None = None, **env_kwargs: Any) -> dict[str, Any]:
    episode = EPISODE if episode is None else episode
    return {
        "episode": dict(episode),
        "steps": {b: run_episode(b, episode, **env_kwargs) for b in ("pybullet", "sapien")},
    }


if __name__ == "__main__":
    if sys.argv[1:] == ["--check-paper"]:
        ok = True
        for episode, path in PAPER_GOLDENS.values():
            same = record(episode, **PAPER) == json.loads(path.read_text())
            print(f"paper tuple reproduces {path.name}: {same}")
            ok = ok and same
        sys.exit(0 if ok else 1)
    if sys.argv[1:] == ["--record-paper-cylinder"]:
        # Done once, when the cylinder joined the goldens; never to be regenerated after.
        episode, path = PAPER_GOLDENS["cylinder"]
        path.write_text(json.dumps(record(episode, **PAPER), indent=1) + "\n")
        print(f"wrote {path}")
        sys.exit(0)
    for episode, path in DEFAULT_GOLDENS.values():
        rec = record(episode)
        path.write_text(json.dumps(rec, indent=1) + "\n")
        frames = ", ".join(f"{b} {len(s)} frames" for b, s in rec["steps"].items())
        print(f"wrote {path}: {frames}")

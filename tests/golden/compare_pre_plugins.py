"""Side by side: the scripted episodes of the library before sensors became plug-ins against
today's ``gel_model="proximity"``, per catalogue object of ``basic`` and per engine.

``record`` runs in whichever tree is first on ``sys.path`` (the old one through a git worktree:
``git worktree add /tmp/old f2688e0`` then ``PYTHONPATH=/tmp/old python
tests/golden/compare_pre_plugins.py record old /tmp/repro/old.npz``) and saves, per episode,
the float tactile image, the proprio vector, the action and the pad forces of every step.
``--surface tet`` renders today's objects from their tetrahedral boundary
(``sensing_resolution_m=None``); ``--replay FILE`` plays the actions recorded in FILE instead
of the scripted policy (same physics if the engines are, so only the images can differ).
``compare A.npz B.npz`` prints the table of docs/results.md ("What is reproduced").
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from typing import Any

import numpy as np

OBJECTS = ("box", "cylinder")
BACKENDS = ("pybullet", "sapien")
SEEDS = (1, 7)


def _episode(
    backend: str, obj: str, seed: int, new: bool, tet: bool, actions: Any
) -> dict[str, Any]:
    import gymnasium as gym

    import tactile_core as tc

    kwargs: dict[str, Any] = {"backend": backend, "image_size": 128, "object": obj}
    if new:
        kwargs["sensors"] = tc.sensors.default_sensors(gel_model="proximity")
    env = gym.make(tc.ENV_ID, **kwargs)
    inner = env.unwrapped
    if tet:
        inner.fixed_object = replace(inner.fixed_object, sensing_resolution_m=None)
    policy = tc.ScriptedGraspPolicy.for_env(env) if new else tc.ScriptedGraspPolicy()
    obs, _ = env.reset(seed=seed)
    rec: dict[str, list[Any]] = {"tactile": [], "proprio": [], "action": [], "force": []}

    def keep(o: dict[str, Any], a: Any) -> None:
        rec["tactile"].append(np.asarray(o["tactile"], np.float32))
        rec["proprio"].append(np.asarray(o["proprio"], np.float64))
        rec["action"].append(np.asarray(a, np.float32).reshape(1))
        rec["force"].append(np.asarray(inner._last_state.pad_forces_n, np.float64))

    done, k, info = False, 0, {}
    while not done:
        action = policy(obs) if actions is None else actions[k]
        keep(obs, action)
        obs, _, terminated, truncated, info = env.step(action)
        k += 1
        done = terminated or truncated or (actions is not None and k >= len(actions))
    keep(obs, np.zeros(1))
    env.close()
    out = {key: np.stack(v) for key, v in rec.items()}
    out["peak_force_n"] = np.array(info["peak_pad_force_n"])
    out["success"] = np.array(bool(info["success"]))
    return out


def record(out: str, new: bool, tet: bool, replay: str | None) -> None:
    old = dict(np.load(replay)) if replay else {}
    arrays: dict[str, np.ndarray] = {}
    for backend in BACKENDS:
        for obj in OBJECTS:
            for seed in SEEDS:
                name = f"{backend}/{obj}/{seed}"
                actions = old[f"{name}/action"][:-1] if replay else None
                ep = _episode(backend, obj, seed, new, tet, actions)
                arrays |= {f"{name}/{k}": v for k, v in ep.items()}
                print(
                    name, len(ep["tactile"]), "steps, peak", float(ep["peak_force_n"]), flush=True
                )
    np.savez_compressed(out, **arrays)


def compare(a_path: str, b_path: str) -> None:
    a, b = np.load(a_path), np.load(b_path)
    print(
        "| engine | object | seed | steps | first step tactile differs | max abs tactile diff "
        "| first step proprio differs | peak pad force (N) | success |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---:|---|")
    for backend in BACKENDS:
        for obj in OBJECTS:
            for seed in SEEDS:
                n = f"{backend}/{obj}/{seed}"
                ta, tb = a[f"{n}/tactile"], b[f"{n}/tactile"]
                pa, pb = a[f"{n}/proprio"], b[f"{n}/proprio"]
                m = min(len(ta), len(tb))
                dt = [i for i in range(m) if not np.array_equal(ta[i], tb[i])]
                dp = [i for i in range(m) if not np.array_equal(pa[i], pb[i])]
                diff = float(np.abs(ta[:m] - tb[:m]).max())
                print(
                    f"| {backend} | {obj} | {seed} | {len(ta)} / {len(tb)} "
                    f"| {dt[0] if dt else '-'} | {diff:.3f} | {dp[0] if dp else '-'} "
                    f"| {float(a[f'{n}/peak_force_n']):.2f} / {float(b[f'{n}/peak_force_n']):.2f} "
                    f"| {bool(a[f'{n}/success'])} / {bool(b[f'{n}/success'])} |"
                )


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    rec = sub.add_parser("record")
    rec.add_argument("tree", choices=("old", "new"))
    rec.add_argument("out")
    rec.add_argument("--surface", choices=("sensing", "tet"), default="sensing")
    rec.add_argument("--replay", default=None)
    cmp = sub.add_parser("compare")
    cmp.add_argument("a")
    cmp.add_argument("b")
    args = parser.parse_args(argv)
    if args.cmd == "record":
        record(args.out, args.tree == "new", args.surface == "tet", args.replay)
    else:
        compare(args.a, args.b)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

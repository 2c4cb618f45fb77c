"""Benchmark the SAPIEN backend: bare PhysX step rate and time per env step.

For each object the gripper is loaded open around it at mid-height. Measured, in one run:
- ``scene.step()`` alone (the bare PhysX substep, sleeping disabled) with the object resting
  and the jaws open, and again with the object squeezed and held;
- ``backend.step()`` + ``backend.state()`` through a scripted grasp: close at 2 cm/s to a
  5 N squeeze, hold, then lift; the ratio to ``substeps x bare squeezed step`` is the cost of
  the Python side (drive targets, contact forces, state).
Writes ``bench_physics_sapien.json`` and ``.md`` under ``--out``.

Usage (from the repository root)::

    python benchmarks/bench_physics_sapien.py --steps 100 --out benchmarks/out
"""

from __future__ import annotations

import argparse
import importlib.metadata
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parents[1]
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

import numpy as np  # noqa: E402

from benchmarks.common import markdown_table, write_outputs  # noqa: E402
from tactile_core import GripperCommand, SceneSpec, get_object, get_robot, make_backend  # noqa: E402


def _keep_awake(scene: Any) -> None:
    """Stop PhysX from putting the resting object to sleep: a sleeping island costs nothing
    and would hide the cost of the springs and contacts."""
    system = scene.physx_system
    for body in system.rigid_dynamic_components:
        body.set_sleep_threshold(0.0)
        body.wake_up()
    for link in system.articulation_link_components:
        if link.is_root:
            link.articulation.set_sleep_threshold(0.0)
        link.wake_up()


def _time_bare(scene: Any, n: int) -> float:
    """Seconds per ``scene.step()`` over ``n`` calls, every body kept awake."""
    _keep_awake(scene)
    t0 = time.perf_counter()
    for _ in range(n):
        scene.step()
    return (time.perf_counter() - t0) / n


def bench_object(name: str, steps: int, bare_steps: int) -> dict[str, Any]:
    """Time one object; see the module doc."""
    obj = get_object(name)
    scene = SceneSpec(
        robot=get_robot("floating_2f85"),
        object=obj,
        gripper_start_pose=(0.0, 0.0, obj.size_m[2] / 2.0, 0.0, 0.0, 0.0),
    )
    backend = make_backend("sapien")
    t0 = time.perf_counter()
    backend.load(scene)
    load_s = time.perf_counter() - t0
    world = backend.sapien_scene  # type: ignore[attr-defined]
    substeps = round(scene.simulation.control_dt_s / backend.physics_dt_s)  # type: ignore[attr-defined]
    n_particles = len(backend.particle_model.masses)  # type: ignore[attr-defined]
    n_springs = len(backend.particle_model.edges)  # type: ignore[attr-defined]
    bare_rest = _time_bare(world, bare_steps)

    # Timed env steps: close slowly to 5 N, hold, then lift 1 cm per step.
    backend.load(scene)
    tcp = backend.state().tcp_pose.copy()
    per_step = []
    holding = False
    for k in range(steps):
        target = tcp.copy()
        if holding and k > steps // 2:
            target[2, 3] += 0.005 * (k - steps // 2)
        t0 = time.perf_counter()
        backend.step(GripperCommand(target, 0.0 if holding else 0.02))
        s = backend.state()
        per_step.append(time.perf_counter() - t0)
        holding = holding or float(np.mean(s.pad_forces_n)) >= 5.0
    # Bare steps in the squeezed state (the gripper holds; springs and contacts active).
    world = backend.sapien_scene  # type: ignore[attr-defined]
    bare_squeezed = _time_bare(world, bare_steps) if holding else float("nan")
    backend.close()
    env_ms = 1e3 * statistics.mean(per_step)
    return {
        "object": name,
        "particles": n_particles,
        "springs": n_springs,
        "physics_dt_s": scene.simulation.control_dt_s / substeps,
        "substeps": substeps,
        "load_s": load_s,
        "bare_rest_ms": 1e3 * bare_rest,
        "bare_squeezed_ms": 1e3 * bare_squeezed,
        "bare_squeezed_steps_per_s": 1.0 / bare_squeezed if holding else float("nan"),
        "env_step_ms": env_ms,
        "env_step_median_ms": 1e3 * statistics.median(per_step),
        "overhead_ratio": env_ms / (substeps * 1e3 * bare_squeezed) if holding else float("nan"),
        "real_time_factor": scene.simulation.control_dt_s / (env_ms / 1e3),
        "grasped": holding,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=100, help="env steps timed per object")
    parser.add_argument("--bare-steps", type=int, default=500, help="bare scene.step() calls")
    parser.add_argument("--objects", nargs="+", default=["cylinder", "box"])
    parser.add_argument("--out", default=str(REPO_ROOT / "benchmarks" / "out"))
    args = parser.parse_args(argv)
    if args.steps < 30:
        parser.error("--steps must be >= 30 (the squeeze alone takes ~20 steps)")

    rows, results = [], []
    for name in args.objects:
        print(f"[bench_physics_sapien] {name} ...", flush=True)
        r = bench_object(name, args.steps, args.bare_steps)
        results.append(r)
        rows.append(
            [
                r["object"],
                r["particles"],
                r["springs"],
                r["substeps"],
                r["bare_rest_ms"],
                r["bare_squeezed_ms"],
                r["bare_squeezed_steps_per_s"],
                r["env_step_ms"],
                r["overhead_ratio"],
                r["real_time_factor"],
            ]
        )
    headers = [
        "object",
        "particles",
        "springs",
        "substeps / env step",
        "scene.step rest (ms)",
        "scene.step squeezed (ms)",
        "squeezed steps / s",
        "env step + state (ms)",
        "env / (substeps x bare)",
        "real-time factor",
    ]
    table = markdown_table(headers, rows)
    print(table)
    data = {
        "results": results,
        "steps": args.steps,
        "sapien": importlib.metadata.version("sapien"),
        "python": platform.python_version(),
        "machine": platform.processor() or platform.machine(),
    }
    out = write_outputs(args.out, "bench_physics_sapien", data, table)
    print(f"[bench_physics_sapien] wrote {out / 'bench_physics_sapien.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

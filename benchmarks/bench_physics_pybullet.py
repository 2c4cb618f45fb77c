"""Benchmark the PyBullet backend: bare FEM step rate and time per env step.

For each object the gripper is loaded open around it at mid-height. Measured, in one run:
- ``p.stepSimulation()`` alone in a loop (one FEM physics step, no rendering) with the object
  resting and the jaws open;
- ``backend.step()`` and ``backend.state()`` through a scripted grasp: close at 2 cm/s to an
  8 N squeeze, hold, then lift 5 mm per step. The time spent inside ``stepSimulation`` during
  these steps (contacts, squeeze, lift) is measured too; the rest of ``backend.step()`` is the
  Python side (jaw servo, TCP drive).
Wall-clock (perf_counter) and this process's CPU time are both reported: on a shared machine
the CPU time is the steadier figure. Writes ``bench_physics_pybullet.json`` and ``.md`` under
``--out``.

Usage (from the repository root)::

    python benchmarks/bench_physics_pybullet.py --steps 60 --out benchmarks/out
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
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
import pybullet as p  # noqa: E402

import backends.pybullet  # noqa: E402, F401  (registers the backend and the arm robot)
from benchmarks.common import markdown_table, write_outputs  # noqa: E402
from tactile_core import (  # noqa: E402
    GripperCommand,
    SceneSpec,
    SimulationSpec,
    get_object,
    get_robot,
    make_backend,
    tetrahedralize,
)


class _PhysicsTimer:
    """Wraps ``pybullet.stepSimulation`` to add up the time spent inside it, so that the
    physics part of ``backend.step()`` can be told apart from the Python part."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self.calls = 0
        self._orig = p.stepSimulation

    def __enter__(self) -> _PhysicsTimer:
        orig = self._orig

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return orig(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - t0
                self.calls += 1

        p.stepSimulation = timed
        return self

    def __exit__(self, *exc: object) -> None:
        p.stepSimulation = self._orig


def _time_bare(client: int, n: int) -> tuple[float, float]:
    """(wall, cpu) seconds per ``p.stepSimulation`` over ``n`` calls."""
    w0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n):
        p.stepSimulation(physicsClientId=client)
    return (time.perf_counter() - w0) / n, (time.process_time() - c0) / n


def bench_object(
    name: str, robot: str, steps: int, bare_steps: int, physics_dt_s: float
) -> dict[str, Any]:
    """Time one object; see the module doc."""
    obj = get_object(name)
    sim = SimulationSpec(physics_dt_s={"pybullet": physics_dt_s})
    scene = SceneSpec(
        robot=get_robot(robot),
        object=obj,
        simulation=sim,
        gripper_start_pose=(0.0, 0.0, obj.size_m[2] / 2.0, 0.0, 0.0, 0.0),
    )
    mesh = tetrahedralize(obj)
    backend = make_backend("pybullet")
    t0 = time.perf_counter()
    backend.load(scene)
    load_s = time.perf_counter() - t0
    bare_rest = _time_bare(backend.client_id, bare_steps)  # type: ignore[attr-defined]

    # The bare steps above moved the world on: rebuild, then time a scripted grasp.
    backend.load(scene)
    tcp = backend.state().tcp_pose.copy()
    step_wall, step_cpu, state_wall = [], [], []
    holding, lift_from, peak = False, None, 0.0
    timer = _PhysicsTimer()
    for k in range(steps):
        target = tcp.copy()
        if lift_from is not None:
            target[2, 3] += 0.005 * max(0, k - lift_from)
        w0, c0 = time.perf_counter(), time.process_time()
        with timer:
            backend.step(GripperCommand(target, 0.0 if holding else 0.02))
        step_wall.append(time.perf_counter() - w0)
        step_cpu.append(time.process_time() - c0)
        w0 = time.perf_counter()
        s = backend.state()
        state_wall.append(time.perf_counter() - w0)
        peak = max(peak, float(s.pad_forces_n.max()))
        if not holding and float(np.mean(s.pad_forces_n)) >= 8.0:
            holding, lift_from = True, k + 5
    rise = float(s.object_com[2] - obj.size_m[2] / 2.0)
    backend.close()
    substeps = sim.substeps_for("pybullet")
    env_ms = 1e3 * statistics.mean(step_wall)
    state_ms = 1e3 * statistics.mean(state_wall)
    in_step_ms = 1e3 * timer.seconds / max(1, timer.calls)
    return {
        "object": name,
        "robot": robot,
        "nodes": len(mesh.vertices),
        "tets": len(mesh.tets),
        "physics_dt_s": physics_dt_s,
        "substeps": substeps,
        "load_s": load_s,
        "bare_rest_ms": 1e3 * bare_rest[0],
        "bare_rest_cpu_ms": 1e3 * bare_rest[1],
        "bare_rest_steps_per_s": 1.0 / bare_rest[0],
        "physics_step_in_grasp_ms": in_step_ms,
        "physics_steps_per_s_in_grasp": 1e3 / in_step_ms,
        "env_step_ms": env_ms,
        "env_step_cpu_ms": 1e3 * statistics.mean(step_cpu),
        "env_step_median_ms": 1e3 * statistics.median(step_wall),
        "state_ms": state_ms,
        "python_share": 1.0 - substeps * in_step_ms / env_ms,
        "real_time_factor": sim.control_dt_s / ((env_ms + state_ms) / 1e3),
        "grasped": holding,
        "peak_pad_force_n": peak,
        "object_rise_m": rise,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=60, help="env steps timed per object")
    parser.add_argument("--bare-steps", type=int, default=300, help="bare stepSimulation calls")
    parser.add_argument("--objects", nargs="+", default=["cylinder", "box"])
    parser.add_argument("--robot", default="floating_2f85", help="floating_2f85 or arm6_2f85")
    default_dt_s = SimulationSpec().physics_dt_for("pybullet")
    parser.add_argument("--physics-dt", type=float, default=default_dt_s)
    parser.add_argument("--out", default=str(REPO_ROOT / "benchmarks" / "out"))
    args = parser.parse_args(argv)
    if args.steps < 30:
        parser.error("--steps must be >= 30 (the squeeze alone takes ~20 steps)")

    rows, results = [], []
    load_before = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    for name in args.objects:
        print(f"[bench_physics_pybullet] {name} ...", flush=True)
        r = bench_object(name, args.robot, args.steps, args.bare_steps, args.physics_dt)
        results.append(r)
        rows.append(
            [
                r["object"],
                r["nodes"],
                r["substeps"],
                r["bare_rest_ms"],
                r["bare_rest_cpu_ms"],
                r["physics_step_in_grasp_ms"],
                r["physics_steps_per_s_in_grasp"],
                r["env_step_ms"],
                r["env_step_cpu_ms"],
                r["state_ms"],
                r["python_share"],
                r["real_time_factor"],
            ]
        )
    headers = [
        "object",
        "nodes",
        "substeps / env step",
        "stepSimulation at rest (ms)",
        "at rest, CPU (ms)",
        "stepSimulation in grasp (ms)",
        "physics steps / s in grasp",
        "backend.step (ms)",
        "backend.step, CPU (ms)",
        "backend.state (ms)",
        "Python share of step",
        "real-time factor",
    ]
    table = markdown_table(headers, rows)
    print(table)
    data = {
        "results": results,
        "steps": args.steps,
        "robot": args.robot,
        "pybullet": importlib.metadata.version("pybullet"),
        "python": platform.python_version(),
        "machine": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "load_average_1min": [load_before, os.getloadavg()[0]]
        if hasattr(os, "getloadavg")
        else None,
    }
    out = write_outputs(args.out, "bench_physics_pybullet", data, table)
    print(f"[bench_physics_pybullet] wrote {out / 'bench_physics_pybullet.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

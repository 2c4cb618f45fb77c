"""Choose the MuJoCo backend's physics step and contact softness by measurement.

Two tables, one run:

- **physics step**: for each step (s) and object, the floating 2F-85 closes at 2 cm/s per jaw
  on the object until the mean pad force passes 10 N. Measured: the squeeze depth (the pad
  gap at first contact, 0.2 N on both pads, minus the gap at F) at 2, 5 and 10 N, its error
  against the smallest step of the run, the wall time per env step, and whether any fault
  (MuJoCo's reset after a bad acceleration, inverted tetrahedra) was reported.
- **contact**: at the backend's default step, for each contact time constant (``solref``)
  and friction impedance ratio (``impratio``):
  the gap at first contact against the object's width (how far the pads sink in before they
  push), the squeeze depth at 5 N, and the rise of the object in a 6 cm lift after an 8 N
  squeeze with the object's friction set to 0 (it must stay behind: a frictionless object
  drops on every engine) and at the catalogue's friction (it must follow the lift).

Writes ``bench_physics_mujoco.json`` and ``.md`` under ``--out``.

Usage (from the repository root)::

    python benchmarks/bench_physics_mujoco.py --out benchmarks/out
    python benchmarks/bench_physics_mujoco.py --steps 0.0005 0.002 --objects cylinder
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parents[1]
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

import numpy as np  # noqa: E402

from backends.mujoco.backend import MujocoBackend  # noqa: E402
from backends.mujoco.model import ContactParams  # noqa: E402
from benchmarks.common import markdown_table, write_outputs  # noqa: E402
from benchmarks.compliance import gap_at_force  # noqa: E402
from tactile_core import GripperCommand, SceneSpec, get_object, get_robot  # noqa: E402
from tactile_core.base.geometry import pose_from_rpy  # noqa: E402
from tactile_core.specs import ObjectSpec, SimulationSpec  # noqa: E402
from tactile_core.testing.common import object_height_m  # noqa: E402

CLOSE_SPEED_MPS = 0.02
CONTACT_N = 0.2
FORCES_N = (2.0, 5.0, 10.0)
LIFT_M = 0.06


def _scene(obj: ObjectSpec, dt_s: float) -> SceneSpec:
    return SceneSpec(
        robot=get_robot("floating_2f85"),
        object=obj,
        simulation=SimulationSpec(physics_dt_s={"mujoco": dt_s}),
        gripper_start_pose=(0.0, 0.0, object_height_m(obj) / 2.0, 0.0, 0.0, 0.0),
    )


def _squeeze(
    backend: MujocoBackend, scene: SceneSpec, max_force_n: float, max_steps: int = 80
) -> tuple[list[float], list[float], float, bool]:
    """Close on the object; (gaps, mean forces, ms per env step, fault seen)."""
    backend.load(scene)
    target = pose_from_rpy(scene.gripper_start_pose[:3], (0.0, 0.0, 0.0))
    gaps, forces, touching = [], [], []
    t0 = time.perf_counter()
    steps = 0
    for _ in range(max_steps):
        backend.step(GripperCommand(target, CLOSE_SPEED_MPS))
        s = backend.state()
        steps += 1
        if backend.fault is not None:
            break
        gaps.append(s.pad_gap_m)
        forces.append(float(np.mean(s.pad_forces_n)))
        touching.append(float(np.min(s.pad_forces_n)))
        if forces[-1] >= max_force_n:
            break
    ms = 1e3 * (time.perf_counter() - t0) / max(1, steps)
    # First contact: both pads at CONTACT_N (one jaw pushing the object is no contact).
    contact = gap_at_force(gaps, touching, CONTACT_N)
    depth = [contact - gap_at_force(gaps, forces, f) for f in FORCES_N]
    return depth, [contact], ms, backend.fault is not None


def step_table(dts: list[float], objects: list[str]) -> list[dict[str, Any]]:
    rows = []
    for name in objects:
        obj = get_object(name)
        per_dt = {}
        for dt in dts:
            backend = MujocoBackend()
            depth, _, ms, fault = _squeeze(backend, _scene(obj, dt), max(FORCES_N))
            per_dt[dt] = (depth, ms, fault)
            print(f"[bench_physics_mujoco] {name} dt {dt:g}: depth {depth} {ms:.1f} ms", flush=True)
        ref = per_dt[min(dts)][0]
        for dt in dts:
            depth, ms, fault = per_dt[dt]
            errors = [
                abs(d - r) / r if r > 0 else math.nan for d, r in zip(depth, ref, strict=True)
            ]
            rows.append(
                {
                    "object": name,
                    "physics_dt_s": dt,
                    "steps_per_env_step": round(0.05 / dt),
                    **{f"depth_mm_{f:g}N": 1e3 * d for f, d in zip(FORCES_N, depth, strict=True)},
                    **{f"error_{f:g}N": e for f, e in zip(FORCES_N, errors, strict=True)},
                    "ms_per_env_step": ms,
                    "fault": fault,
                }
            )
    return rows


def _lift_rise(backend: MujocoBackend, scene: SceneSpec) -> float:
    """Object COM rise (m) in a 6 cm lift after an 8 N squeeze at full speed."""
    backend.load(scene)
    x, y, z = scene.gripper_start_pose[:3]
    speed = scene.robot.gripper.max_closing_speed_mps
    s = backend.state()
    for _ in range(60):
        if float(np.mean(s.pad_forces_n)) >= 8.0:
            break
        backend.step(GripperCommand(pose_from_rpy((x, y, z), (0, 0, 0)), speed))
        s = backend.state()
    backend.step(GripperCommand(pose_from_rpy((x, y, z), (0, 0, 0)), 0.0))
    before = backend.state().object_com[2]
    for k in range(1, 13):
        target = pose_from_rpy((x, y, z + LIFT_M * k / 12), (0, 0, 0))
        backend.step(GripperCommand(target, 0.0))
    for _ in range(3):
        backend.step(GripperCommand(target, 0.0))
    return float(backend.state().object_com[2] - before)


def contact_table(
    solrefs: list[float], impratios: list[float], objects: list[str]
) -> list[dict[str, Any]]:
    rows = []
    dt = MujocoBackend.default_physics_dt_s
    for tc, impratio in [(t, i) for i in impratios for t in solrefs]:
        contact = replace(ContactParams(), solref=(tc, 1.0), impratio=impratio)
        variant = type("Variant", (MujocoBackend,), {"contact": contact})
        for name in objects:
            obj = get_object(name)
            depth, (contact_gap,), ms, fault = _squeeze(variant(), _scene(obj, dt), 5.0)
            slick = replace(obj, material=replace(obj.material, friction=0.0))
            rows.append(
                {
                    "object": name,
                    "solref_s": tc,
                    "impratio": impratio,
                    "sink_at_contact_mm": 1e3 * (obj.rest_width_m - contact_gap),
                    "depth_mm_5N": 1e3 * depth[1],
                    "rise_frictionless_mm": 1e3 * _lift_rise(variant(), _scene(slick, dt)),
                    "rise_mm": 1e3 * _lift_rise(variant(), _scene(obj, dt)),
                    "ms_per_env_step": ms,
                    "fault": fault,
                }
            )
            print(f"[bench_physics_mujoco] solref {tc:g} {name}: {rows[-1]}", flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--steps", nargs="+", type=float, default=[0.0005, 0.001, 0.002, 0.0025, 0.005]
    )
    parser.add_argument("--solrefs", nargs="+", type=float, default=[0.002, 0.004, 0.01, 0.02])
    parser.add_argument("--impratios", nargs="+", type=float, default=[1.0, 10.0])
    parser.add_argument("--objects", nargs="+", default=["cylinder", "box"])
    parser.add_argument("--out", default=str(REPO_ROOT / "benchmarks" / "out"))
    args = parser.parse_args(argv)
    steps = step_table(sorted(args.steps), args.objects)
    contacts = contact_table(args.solrefs, args.impratios, args.objects)
    step_rows = [
        [
            r["object"],
            r["physics_dt_s"] * 1e3,
            r["steps_per_env_step"],
            *(r[f"depth_mm_{f:g}N"] for f in FORCES_N),
            *(100 * r[f"error_{f:g}N"] for f in FORCES_N),
            r["ms_per_env_step"],
            "yes" if r["fault"] else "no",
        ]
        for r in steps
    ]
    step_headers = [
        "object",
        "physics step (ms)",
        "steps / env step",
        *(f"depth at {f:g} N (mm)" for f in FORCES_N),
        *(f"error at {f:g} N (%)" for f in FORCES_N),
        "ms / env step",
        "fault",
    ]
    contact_rows = [
        [
            r["object"],
            r["solref_s"] * 1e3,
            r["impratio"],
            r["sink_at_contact_mm"],
            r["depth_mm_5N"],
            r["rise_frictionless_mm"],
            r["rise_mm"],
            r["ms_per_env_step"],
            "yes" if r["fault"] else "no",
        ]
        for r in contacts
    ]
    contact_headers = [
        "object",
        "solref time constant (ms)",
        "impratio",
        "sink at first contact (mm)",
        "depth at 5 N (mm)",
        "lift rise, friction 0 (mm)",
        f"lift rise, catalogue friction (mm of {1e3 * LIFT_M:g})",
        "ms / env step",
        "fault",
    ]
    md = (
        "# MuJoCo physics step and contact\n\n"
        "Squeeze depth from first contact, closing at 2 cm/s per jaw; error against the "
        "smallest step of the run.\n\n"
        + markdown_table(step_headers, step_rows)
        + f"\n\nContact time constant at the default {1e3 * MujocoBackend.default_physics_dt_s:g}"
        " ms step.\n\n" + markdown_table(contact_headers, contact_rows) + "\n"
    )
    write_outputs(Path(args.out), "bench_physics_mujoco", {"steps": steps, "contact": contacts}, md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

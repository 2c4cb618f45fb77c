"""Cross-engine compliance: the finger gap at which a slow squeeze reaches a fixed pad force.

For each backend and object, the gripper is loaded open around the object at mid-height, then
closes slowly (quasi-static, ``--speed``) with the arm still; every control step records the pad
gap and the mean pad force. The gap at force F is read off the first crossing of F by linear
interpolation between steps. With two or more backends, the relative gap difference against
the first one is reported (acceptance for the training objects: <= 25 %).

Usage (from the repository root)::

    python benchmarks/compliance.py --backends sapien pybullet --objects cylinder box \
        --forces 5 10 --out benchmarks/out
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parents[1]
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

import numpy as np  # noqa: E402

from tactile_core import GripperCommand, SceneSpec, get_object, get_robot, make_backend  # noqa: E402
from tactile_core.backend import backend_names  # noqa: E402

try:  # the shared helpers, when the benchmarks package has them
    from benchmarks.common import markdown_table, write_outputs
except ImportError:  # pragma: no cover - fallback for a bare checkout
    markdown_table = None  # type: ignore[assignment]
    write_outputs = None  # type: ignore[assignment]


def available_backends() -> list[str]:
    """Backends whose package is present in this checkout (engines may still be missing)."""
    return [n for n in backend_names() if (REPO_ROOT / "backends" / n / "__init__.py").is_file()]


def squeeze_curve(
    backend_name: str,
    object_name: str,
    speed_mps: float,
    max_force_n: float,
    settle_steps: int = 5,
    max_time_s: float = 12.0,
) -> dict[str, Any]:
    """Close at ``speed_mps`` until the mean pad force passes ``max_force_n``; return the
    per-step gap and force samples and the wall time per step."""
    obj = get_object(object_name)
    scene = SceneSpec(
        robot=get_robot("floating_2f85"),
        object=obj,
        gripper_start_pose=(0.0, 0.0, obj.size_m[2] / 2.0, 0.0, 0.0, 0.0),
    )
    backend = make_backend(backend_name)
    t0 = time.perf_counter()
    backend.load(scene)
    load_s = time.perf_counter() - t0
    tcp = backend.state().tcp_pose
    for _ in range(settle_steps):
        backend.step(GripperCommand(tcp, 0.0))
    gaps, forces, pads = [], [], []
    steps = 0
    t0 = time.perf_counter()
    dt = scene.simulation.control_dt_s
    while steps * dt < max_time_s:
        backend.step(GripperCommand(tcp, speed_mps))
        s = backend.state()
        steps += 1
        gaps.append(float(s.pad_gap_m))
        pads.append([float(f) for f in s.pad_forces_n])
        forces.append(float(np.mean(s.pad_forces_n)))
        if forces[-1] >= max_force_n or not np.isfinite(forces[-1]):
            break
    wall = (time.perf_counter() - t0) / max(steps, 1)
    backend.close()
    return {
        "gaps": gaps,
        "forces": forces,
        "pad_forces": pads,
        "load_s": load_s,
        "step_ms": 1e3 * wall,
        "rest_width_m": obj.rest_width_m,
    }


def gap_at_force(gaps: list[float], forces: list[float], force: float) -> float:
    """Gap (m) where the force curve first reaches ``force``, interpolated; NaN if never."""
    for i, f in enumerate(forces):
        if f >= force:
            if i == 0:
                return gaps[0]
            f0, f1 = forces[i - 1], f
            w = (force - f0) / (f1 - f0) if f1 > f0 else 1.0
            return gaps[i - 1] + w * (gaps[i] - gaps[i - 1])
    return float("nan")


def contact_gap(gaps: list[float], forces: list[float], threshold: float = 0.2) -> float:
    """Gap (m) at first contact (mean force above ``threshold``)."""
    return gap_at_force(gaps, forces, threshold)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--backends",
        nargs="+",
        default=None,
        help="backend names (default: every backend package in backends/)",
    )
    parser.add_argument("--objects", nargs="+", default=["cylinder", "box"])
    parser.add_argument("--forces", nargs="+", type=float, default=[5.0, 10.0])
    parser.add_argument("--speed", type=float, default=0.005, help="closing speed (m/s)")
    parser.add_argument("--out", default=str(REPO_ROOT / "benchmarks" / "out"))
    args = parser.parse_args(argv)
    names = args.backends or available_backends()

    results: dict[str, dict[str, Any]] = {}
    for name in names:
        for obj in args.objects:
            print(f"[compliance] {name} / {obj} ...", flush=True)
            try:
                curve = squeeze_curve(name, obj, args.speed, max(args.forces))
            except (ValueError, RuntimeError) as err:
                print(f"[compliance] {name} / {obj} failed: {err}", flush=True)
                continue
            curve["gap_at_force_m"] = {
                str(f): gap_at_force(curve["gaps"], curve["forces"], f) for f in args.forces
            }
            curve["contact_gap_m"] = contact_gap(curve["gaps"], curve["forces"])
            results.setdefault(name, {})[obj] = curve

    headers = ["backend", "object", "contact gap (mm)"]
    headers += [f"gap @ {f:g} N (mm)" for f in args.forces]
    headers += [f"compression @ {f:g} N" for f in args.forces]
    headers += ["ms / step"]
    rows = []
    for name, per_obj in results.items():
        for obj, c in per_obj.items():
            gaps = [c["gap_at_force_m"][str(f)] for f in args.forces]
            rows.append(
                [
                    name,
                    obj,
                    1e3 * c["contact_gap_m"],
                    *[1e3 * g for g in gaps],
                    *[1.0 - g / c["rest_width_m"] for g in gaps],
                    c["step_ms"],
                ]
            )
    comparison = []
    if len(results) >= 2:
        ref = names[0]
        for name in names[1:]:
            for obj in args.objects:
                if obj not in results.get(ref, {}) or obj not in results.get(name, {}):
                    continue
                for f in args.forces:
                    g_ref = results[ref][obj]["gap_at_force_m"][str(f)]
                    g = results[name][obj]["gap_at_force_m"][str(f)]
                    comparison.append(
                        {
                            "reference": ref,
                            "backend": name,
                            "object": obj,
                            "force_n": f,
                            "gap_ref_m": g_ref,
                            "gap_m": g,
                            "relative_difference": abs(g - g_ref) / g_ref,
                        }
                    )
    table = _table(headers, rows)
    if comparison:
        table += "\n\n" + _table(
            [
                "reference",
                "backend",
                "object",
                "force (N)",
                "gap ref (mm)",
                "gap (mm)",
                "rel. difference",
            ],
            [
                [
                    c["reference"],
                    c["backend"],
                    c["object"],
                    c["force_n"],
                    1e3 * c["gap_ref_m"],
                    1e3 * c["gap_m"],
                    c["relative_difference"],
                ]
                for c in comparison
            ],
        )
    print(table)
    data = {
        "speed_mps": args.speed,
        "forces_n": args.forces,
        "results": results,
        "comparison": comparison,
    }
    out = Path(args.out)
    if write_outputs is not None:
        write_outputs(out, "compliance", data, table)
    else:  # pragma: no cover
        import json

        out.mkdir(parents=True, exist_ok=True)
        (out / "compliance.json").write_text(json.dumps(data, indent=2))
    print(f"[compliance] wrote {out / 'compliance.json'}")
    return 0


def _table(headers: list[str], rows: list[list[Any]]) -> str:
    if markdown_table is not None:
        return markdown_table(headers, rows)
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]  # pragma: no cover
    lines += [
        "| " + " | ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in r) + " |"
        for r in rows
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())

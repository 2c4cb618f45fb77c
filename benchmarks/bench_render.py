"""Benchmark the observation renderers: tactile and segmentation frames per second.

For each renderer (numpy, and pyrender when a GL context can be made) it times:

- ``tactile``: one 128x128 pair image (two 128x64 pads) of the catalogue cylinder's tetrahedral
  surface mesh squeezed between the two pads (a flattened contact patch on each);
- ``segmentation``: one 128x128 label image of that object and a 2F-85-like gripper (boxes
  from the gripper URDF) from the default scene camera;
- ``env step``: both, as the environment renders them every step.

Each frame transforms and uploads the geometry afresh, as the environment does. The ratio
column is numpy time / pyrender time measured in the same run (> 1: numpy is slower). The
agreement of the two renderers on these scenes is reported too. Writes ``render.json`` and
``render.md`` under ``--out``.

Usage (from the repository root)::

    python benchmarks/bench_render.py --frames 300
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[1]
# Let the script run from a checkout without installing the package.
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

from benchmarks.common import markdown_table, write_outputs  # noqa: E402
from tactile_core import CameraSpec, TactileSensorSpec, get_object, tetrahedralize  # noqa: E402
from tactile_core.base.geometry import invert, transform_points  # noqa: E402
from tactile_core.sensing.render import RendererUnavailableError  # noqa: E402
from tactile_core.sensors import (  # noqa: E402
    OBJECT_LABEL,
    ROBOT_LABEL,
    SegmentationCamera,
    TactileSensor,
)

PAD_SPEC = TactileSensorSpec(resolution_px=(128, 64))
CAMERA_SPEC = CameraSpec(image_size_px=128)


def pad_poses(half_gap_m: float, height_m: float) -> list[np.ndarray]:
    """World poses of the left (-x) and right (+x) pads, normals facing each other."""
    left = np.eye(4)
    left[:3, :3] = np.column_stack([[0, 1, 0], [0, 0, 1], [1, 0, 0]])  # x_pad, y_pad, z_pad
    left[:3, 3] = [-half_gap_m, 0.0, height_m]
    right = np.eye(4)
    right[:3, :3] = np.column_stack([[0, -1, 0], [0, 0, 1], [-1, 0, 0]])
    right[:3, 3] = [half_gap_m, 0.0, height_m]
    return [left, right]


def box_mesh(extents: tuple[float, float, float], centre: tuple[float, float, float]):
    """(vertices, faces) of an axis-aligned box."""
    import trimesh

    m = trimesh.creation.box(extents)
    return np.asarray(m.vertices) + centre, np.asarray(m.faces)


def make_scene() -> dict[str, Any]:
    """The squeezed cylinder (world), the pad poses and the gripper boxes (world)."""
    spec = get_object("cylinder")
    tet = tetrahedralize(spec)
    radius, height = spec.size_m[0] / 2, spec.size_m[2]
    centre_z = height / 2
    vertices = tet.vertices.copy()
    # A squeezed soft object: flatten its sides where the pads press (|x| <= 0.2 mm past them).
    half_gap = radius - 0.0015
    vertices[:, 0] = np.clip(vertices[:, 0], -half_gap - 0.0002, half_gap + 0.0002)
    faces = tet.surface_faces
    boxes = [
        ((0.13, 0.03, 0.03), (0.0, 0.0, centre_z + 0.06 + 0.03)),  # palm
        ((0.04, 0.04, 0.03), (0.0, 0.0, centre_z + 0.09 + 0.03)),  # wrist block
        ((0.01, 0.022, 0.07), (-half_gap - 0.008, 0.0, centre_z + 0.01)),  # left finger
        ((0.01, 0.022, 0.07), (half_gap + 0.008, 0.0, centre_z + 0.01)),  # right finger
        ((0.003, 0.02, 0.04), (-half_gap - 0.0015, 0.0, centre_z)),  # left pad
        ((0.003, 0.02, 0.04), (half_gap + 0.0015, 0.0, centre_z)),  # right pad
    ]
    parts = [box_mesh(e, c) for e, c in boxes]
    offsets = np.cumsum([0] + [len(v) for v, _ in parts[:-1]])
    robot_v = np.vstack([v for v, _ in parts])
    robot_f = np.vstack([f + o for (_, f), o in zip(parts, offsets, strict=True)])
    return {
        "object_vertices": vertices,
        "object_faces": faces,
        "pads": pad_poses(half_gap, centre_z),
        "robot_vertices": robot_v,
        "robot_faces": robot_f,
    }


def time_calls(fn: Any, frames: int) -> float:
    """Median-of-3 mean seconds per call over ``frames`` calls, after a warm-up."""
    for _ in range(5):
        fn()
    runs = []
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(frames):
            fn()
        runs.append((time.perf_counter() - t0) / frames)
    return sorted(runs)[1]


def bench_renderer(name: str, scene: dict[str, Any], frames: int) -> dict[str, Any]:
    sensor = TactileSensor(PAD_SPEC, name)
    camera = SegmentationCamera(CAMERA_SPEC, name)
    inv = [invert(p) for p in scene["pads"]]
    obj_v, obj_f = scene["object_vertices"], scene["object_faces"]

    def tactile() -> np.ndarray:
        # Transform into each pad frame every frame, as the environment does.
        return sensor.render_pair(
            transform_points(inv[0], obj_v), transform_points(inv[1], obj_v), obj_f
        )

    def segmentation() -> np.ndarray:
        return camera.render(
            [
                (ROBOT_LABEL, scene["robot_vertices"], scene["robot_faces"]),
                (OBJECT_LABEL, obj_v, obj_f),
            ]
        )

    def step() -> None:
        tactile()
        segmentation()

    result = {
        "renderer": sensor.renderer_name,
        "tactile_pair_s": time_calls(tactile, frames),
        "segmentation_s": time_calls(segmentation, frames),
        "env_step_s": time_calls(step, max(1, frames // 2)),
        "tactile_image": tactile(),
        "segmentation_image": segmentation(),
    }
    sensor.close()
    camera.close()
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=300, help="frames per timing run (>= 1)")
    parser.add_argument(
        "--out",
        default=str(REPO_ROOT / "benchmarks" / "out"),
        help="output folder for render.json / render.md",
    )
    args = parser.parse_args(argv)
    if args.frames < 1:
        parser.error("--frames must be >= 1")

    scene = make_scene()
    results: dict[str, dict[str, Any]] = {}
    for name in ("numpy", "pyrender"):
        try:
            results[name] = bench_renderer(name, scene, args.frames)
        except RendererUnavailableError as exc:
            print(f"[skip] {name}: {exc}", file=sys.stderr)

    rows, data = [], {}
    ref = results.get("pyrender")
    for name, r in results.items():
        entry = {k: v for k, v in r.items() if not k.endswith("_image")}
        for key in ("tactile_pair_s", "segmentation_s", "env_step_s"):
            entry[key.replace("_s", "_fps")] = 1.0 / r[key]
        data[name] = entry
    metrics = (
        ("tactile pair 128x128", "tactile_pair_s"),
        ("segmentation 128x128", "segmentation_s"),
        ("env step (pair + seg)", "env_step_s"),
    )
    for label, key in metrics:
        row: list[Any] = [label]
        for name in ("numpy", "pyrender"):
            if name in results:
                row += [results[name][key] * 1e3, 1.0 / results[name][key]]
            else:
                row += ["n/a", "n/a"]
        row.append(results["numpy"][key] / ref[key] if ref else "n/a")
        rows.append(row)
    table = markdown_table(
        ["image", "numpy ms", "numpy fps", "pyrender ms", "pyrender fps", "numpy/pyrender time"],
        rows,
    )
    agreement: dict[str, float] = {}
    if ref is not None:
        diff = np.abs(results["numpy"]["tactile_image"] - ref["tactile_image"])
        agreement = {
            "tactile_mean_abs_diff": float(diff.mean()),
            "tactile_within_0.02": float((diff <= 0.02).mean()),
            "segmentation_identical": float(
                (results["numpy"]["segmentation_image"] == ref["segmentation_image"]).mean()
            ),
        }
        table += "\n\nAgreement: " + ", ".join(f"{k} = {v:.4g}" for k, v in agreement.items())
    touched = float((results["numpy"]["tactile_image"] > 0).mean())
    info = {
        "frames": args.frames,
        "object_triangles": len(scene["object_faces"]),
        "robot_triangles": len(scene["robot_faces"]),
        "tactile_pixels_touched": touched,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "processor": platform.processor(),
    }
    table += (
        f"\n\nScene: {info['object_triangles']} object + {info['robot_triangles']} robot triangles;"
        f" {100 * touched:.0f}% of tactile pixels in contact; {args.frames} frames per run."
    )
    out = write_outputs(
        args.out, "render", {"results": data, "agreement": agreement, "info": info}, table
    )
    print(table)
    print(f"\nwrote {out / 'render.json'} and {out / 'render.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Env step CPU time with the pads' depth rendered with and without the culls of
``tactile_core.sensing.render.raster.ortho_depth_frames`` (every face in the depth range
scanned, one pad at a time, against today's one-pass render), alternating episode by episode
on the same seeds in one process (SAPIEN, default sensors, 64 px, numpy renderer,
bench_env's timers).

    .venv/bin/python benchmarks/results/bench_env/culling_ab.py 4
"""

import sys

import numpy as np

import tactile_core.sensing.render.raster as R
from benchmarks.bench_env import Run
from tactile_core.envs.observation import DEFAULT_SENSORS


def unculled(view, vertices, faces):
    zbuf = np.full(view.rows * view.cols, np.inf)
    if len(faces):
        fz = vertices[:, 2][faces]
        keep = R.cull_depth_range(fz, view.z_near_m, view.z_far_m)
        if keep.any():
            faces = faces[keep]
            col, row = view.to_pixels(vertices[:, :2])
            flat, z, _ = R.scan_triangles(col[faces], row[faces], fz[keep], view.rows, view.cols)
            ok = z >= view.z_near_m
            np.minimum.at(zbuf, flat[ok], z[ok])
    return zbuf.reshape(view.rows, view.cols)


def unculled_frames(view, vertices, faces, to_view):
    # The pads' path renders both pads through ortho_depth_frames: each pad unculled here.
    return [unculled(view, vertices @ m[:3, :3].T + m[:3, 3], faces) for m in to_view]


culled = R.ortho_depth_frames
episodes = int(sys.argv[1]) if len(sys.argv) > 1 else 4
runs = {
    "unculled (before)": Run("sapien", DEFAULT_SENSORS, 64, "numpy"),
    "culled (after)": Run("sapien", DEFAULT_SENSORS, 64, "numpy"),
}
for ep in range(episodes):
    for name, run in runs.items():
        R.ortho_depth_frames = unculled_frames if name.startswith("unculled") else culled
        run.episode(ep, None)
for name, run in runs.items():
    s = run.summary()
    print(
        f"{name}: env {s['env_ms_per_step']:.2f} ms CPU/step, "
        f"backend {s['backend_ms_per_env_step']:.2f}, "
        f"core {s['core_ms_per_env_step']:.2f} ({100 * s['core_fraction_of_env_step']:.1f}%), "
        + ", ".join(f"{k} {v:.2f}" for k, v in s["sensor_ms_per_env_step"].items())
    )

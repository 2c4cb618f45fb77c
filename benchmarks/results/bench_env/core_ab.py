"""Env step CPU time with the core's renderers of a git revision against the working tree's,
alternating episode by episode on the same seeds in one process (SAPIEN, default sensors,
64 px, numpy renderer, bench_env's timers), so both see the same machine load.

"Before" swaps in, from ``REV``, ``tactile_core/sensing/render/raster.py`` (the pads' depth,
one pad at a time, and the segmentation camera's labels) and the pad path of
``tactile_core/sensors/gel_depth.py`` as it was there (every vertex moved into each pad's
frame, then one depth render per pad); everything else is the working tree's. It also checks
that both give the same observations, bit for bit, at every step.

    .venv/bin/python benchmarks/results/bench_env/core_ab.py 1724b7f 4
"""

import hashlib
import importlib.util
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

import tactile_core.sensing.render.raster as raster
import tactile_core.sensors.gel_depth as gel_depth
from benchmarks.bench_env import Run
from tactile_core.envs.observation import DEFAULT_SENSORS


def module_at(rev: str, path: str, name: str):
    source = subprocess.run(
        ["git", "show", f"{rev}:{path}"], check=True, capture_output=True, text=True
    ).stdout
    file = Path(tempfile.mkdtemp()) / f"{name}.py"
    file.write_text(source)
    spec = importlib.util.spec_from_file_location(name, file)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


rev = sys.argv[1] if len(sys.argv) > 1 else "HEAD"
episodes = int(sys.argv[2]) if len(sys.argv) > 2 else 4
old = module_at(rev, "tactile_core/sensing/render/raster.py", "raster_before")


def pad_depths_before(scene, state, pads, sensor):
    # The pad path of gel_depth.pad_depths_m before the one-pass render.
    def render(i, vertices):
        key = ("pad_depth", i, sensor.view, sensor.renderer_name)
        view = old.OrthoView(**sensor.view.__dict__)
        return scene.cache.get(
            state, key, lambda: old.ortho_depth(view, vertices, scene.object_faces)
        )

    vertices = scene.cache.get(
        state,
        ("pad_vertices", pads),
        lambda: gel_depth.object_in_pad_frames(scene, state, pads),
    )
    return [render(i, v) for i, v in zip(pads, vertices, strict=True)]


def labels_before(view, vertices, faces, face_labels):
    return old.perspective_labels(old.PinholeView(**view.__dict__), vertices, faces, face_labels)


after = {"pad": gel_depth.pad_depths_m, "labels": raster.perspective_labels}
before = {"pad": pad_depths_before, "labels": labels_before}
runs = {
    "before": Run("sapien", DEFAULT_SENSORS, 64, "numpy"),
    "after": Run("sapien", DEFAULT_SENSORS, 64, "numpy"),
}
digests = {name: [] for name in runs}
for name, run in runs.items():  # every observation of every step, hashed
    env = run.env
    step = env.step

    def hashed(action, step=step, out=digests[name]):
        result = step(action)
        h = hashlib.sha256()
        for key in sorted(result[0]):
            h.update(np.ascontiguousarray(result[0][key]).tobytes())
        out.append(h.hexdigest())
        return result

    env.step = hashed
for ep in range(episodes):
    for name, run in runs.items():
        chosen = before if name == "before" else after
        gel_depth.pad_depths_m = chosen["pad"]
        raster.perspective_labels = chosen["labels"]
        run.episode(ep, None)
gel_depth.pad_depths_m, raster.perspective_labels = after["pad"], after["labels"]
for name, run in runs.items():
    s = run.summary()
    print(
        f"{name}: env {s['env_ms_per_step']:.2f} ms CPU/step, "
        f"backend {s['backend_ms_per_env_step']:.2f}, "
        f"core {s['core_ms_per_env_step']:.2f} ({100 * s['core_fraction_of_env_step']:.1f}%), "
        + ", ".join(f"{k} {v:.2f}" for k, v in s["sensor_ms_per_env_step"].items())
    )
same = digests["before"] == digests["after"]
print(f"observations identical at all {len(digests['after'])} steps: {same}")

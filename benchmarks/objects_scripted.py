"""Your own objects as a benchmark: the scripted baseline on a folder of mesh files, every engine.

Each closed mesh file in the given folders (any format trimesh reads: .stl, .obj, .ply, .off,
.glb) is registered as ``ObjectSpec(shape="mesh", mesh_file=...)`` with the library's defaults
(its own size, read as metres; the catalogue's soft material; ``--mass-kg``), beside the
everyday shapes the project ships (the ``novel_shapes`` scenario's ``"everyday"`` group;
``--no-shipped`` leaves them out). For every (backend, object) the env is made with that object
and the scripted baseline runs ``--episodes`` seeded episodes (straight lift). An object the
env refuses (a ``ValueError`` at construction: the gripper cannot take it, or it cannot be
meshed) is a refusal with its reason; an error raised after the env was made (by ``reset``)
is reported too, as ``failed``: both stay in the table, never silently dropped.

    python -m benchmarks.objects_scripted ~/my_meshes --backends pybullet sapien --episodes 2
    python -m benchmarks.objects_scripted --backends sapien          # the shipped shapes only
    python -m benchmarks.objects_scripted ~/my_meshes --youngs-modulus-pa 3e4 --mass-kg 0.4

Writes ``NAME.md`` (the table and a summary per backend: success among the accepted episodes)
and ``NAME.json`` (every episode) into ``--out``.
"""

from __future__ import annotations

import argparse
import re
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import tactile_core as tc
from tactile_core.base.validation import require_positive
from tactile_core.envs.evaluation import evaluate, summarise
from tactile_core.envs.grasp_env import TactileGraspEnv
from tactile_core.scene.catalogue import SOFT_SHELL
from tactile_core.scene.shapes import NOVEL_SHAPES

from .common import markdown_table, write_outputs

MESH_SUFFIXES: tuple[str, ...] = (".stl", ".obj", ".ply", ".off", ".glb", ".gltf")
"""File name endings read as meshes from a folder."""


def mesh_files(folders: Sequence[str | Path]) -> list[Path]:
    """The mesh files directly in each folder (sorted); a missing folder is a ValueError."""
    files: list[Path] = []
    for folder in folders:
        path = Path(folder)
        if not path.is_dir():
            raise ValueError(f"folder must be an existing directory, got {str(folder)!r}")
        files += sorted(p for p in path.iterdir() if p.suffix.lower() in MESH_SUFFIXES)
    return files


def object_name(path: Path) -> str:
    """A registry name for a mesh file: ``user_`` and its stem, lower case, in [a-z0-9_]."""
    return "user_" + re.sub(r"[^a-z0-9_]+", "_", path.stem.lower()).strip("_")


def register_files(
    files: Sequence[Path], mass_kg: float, youngs_modulus_pa: float | None = None
) -> tuple[list[str], dict[str, str]]:
    """Register each file as a default mesh object (the catalogue's soft material, or that
    material at ``youngs_modulus_pa``); returns the names registered and, for a file whose
    spec itself is refused, its reason (keyed by the name it would have had)."""
    require_positive("mass_kg", mass_kg)
    material = SOFT_SHELL
    if youngs_modulus_pa is not None:
        require_positive("youngs_modulus_pa", youngs_modulus_pa)
        material = replace(SOFT_SHELL, youngs_modulus_pa=youngs_modulus_pa)
    names, refused = [], {}
    for path in files:
        name = object_name(path)
        try:
            spec = tc.ObjectSpec(
                name=name,
                shape="mesh",
                size_m=None,
                mass_kg=mass_kg,
                material=material,
                mesh_file=str(path),
            )
            tc.register_object(spec, overwrite=True)  # checks the file as gym.make would
        except ValueError as err:
            refused[name] = f"register_object: {err}"
            continue
        names.append(name)
    return names, refused


def run_object(
    backend: str, name: str, episodes: int, seed: int, image_size: int
) -> dict[str, Any]:
    """One row: the object's episodes on ``backend``, or why none ran."""
    row: dict[str, Any] = {"backend": backend, "object": name, "reason": ""}
    try:
        env = TactileGraspEnv(backend=backend, object=name, image_size=image_size)
    except ValueError as err:
        return {**row, "status": "refused", "reason": str(err), "episodes": 0}
    try:
        policy = tc.ScriptedGraspPolicy.for_env(env)
        records = evaluate(env, policy, episodes, seed=seed)
    except (ValueError, RuntimeError) as err:  # SimulationError is a RuntimeError
        return {**row, "status": "failed", "reason": f"{type(err).__name__}: {err}", "episodes": 0}
    finally:
        env.close()
    return {
        **row,
        "status": "accepted",
        **summarise(records),
        "peak_pad_force_n": max(r.peak_pad_force_n for r in records),
        "peak_compression": max(r.peak_compression for r in records),
        "records": [r.to_dict() for r in records],
    }


def summary_rows(rows: Sequence[dict[str, Any]]) -> list[list[Any]]:
    """Per backend: objects accepted / refused / failed, and success among accepted episodes."""
    out = []
    for backend in dict.fromkeys(r["backend"] for r in rows):
        mine = [r for r in rows if r["backend"] == backend]
        accepted = [r for r in mine if r["status"] == "accepted"]
        episodes = sum(r["episodes"] for r in accepted)
        successes = sum(round(r["success_rate"] * r["episodes"]) for r in accepted)
        out.append(
            [
                backend,
                len(accepted),
                sum(r["status"] == "refused" for r in mine),
                sum(r["status"] == "failed" for r in mine),
                episodes,
                successes,
                f"{successes / episodes:.0%}" if episodes else "-",
            ]
        )
    return out


def tables(rows: Sequence[dict[str, Any]]) -> str:
    """The Markdown report: the summary, then one row per (backend, object)."""
    summary = markdown_table(
        [
            "backend",
            "objects accepted",
            "refused at make",
            "failed after make",
            "accepted episodes",
            "successes",
            "success rate",
        ],
        summary_rows(rows),
    )

    def rate(r: dict[str, Any], key: str) -> Any:
        return r[f"{key}_rate"] if r["status"] == "accepted" else "-"

    detail = markdown_table(
        [
            "backend",
            "object",
            "status",
            "episodes",
            "success",
            "dropped",
            "broken",
            "sim error",
            "peak pad force N",
            "peak compression",
            "reason",
        ],
        [
            [
                r["backend"],
                r["object"],
                r["status"],
                r["episodes"],
                rate(r, "success"),
                rate(r, "dropped"),
                rate(r, "broken"),
                rate(r, "sim_error"),
                r.get("peak_pad_force_n", "-"),
                r.get("peak_compression", "-"),
                r["reason"].replace("|", "/").replace("\n", " "),
            ]
            for r in rows
        ],
    )
    return summary + "\n\n" + detail


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="*", help="folders of mesh files (metres)")
    parser.add_argument("--backends", nargs="+", default=tc.backend_names())
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--seed", type=int, default=10000)
    parser.add_argument("--mass-kg", type=float, default=0.2, help="mass of every file's object")
    parser.add_argument(
        "--youngs-modulus-pa",
        type=float,
        default=None,
        help="stiffness of every file's object (default: the catalogue's soft shell, 78 kPa)",
    )
    parser.add_argument(
        "--no-shipped", action="store_true", help="leave out the shipped everyday shapes"
    )
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--out", default="benchmarks/out")
    parser.add_argument("--name", default="objects_scripted")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    try:
        names, spec_refused = register_files(
            mesh_files(args.folders), args.mass_kg, args.youngs_modulus_pa
        )
    except ValueError as err:
        parser.error(str(err))
    objects = ([] if args.no_shipped else list(NOVEL_SHAPES)) + names
    rows: list[dict[str, Any]] = []
    for backend in args.backends:
        rows += [
            {"backend": backend, "object": n, "status": "refused", "reason": r, "episodes": 0}
            for n, r in spec_refused.items()
        ]
        for name in objects:
            rows.append(run_object(backend, name, args.episodes, args.seed, args.image_size))
            print(f"{backend} {name}: {rows[-1]['status']}", flush=True)
            write_outputs(args.out, args.name, rows, tables(rows))  # kept if interrupted
    table = tables(rows)
    print(table)
    write_outputs(args.out, args.name, rows, table)


if __name__ == "__main__":
    main()

"""Quality of the tetrahedral meshes: every shipped shape, the catalogue's cylinder and box,
and four user-file probes.

For each object: FEM nodes (and the node budget), boundary nodes, tetrahedra, volume and
boundary-area error against the input surface, surface deviation (two-sided distance between
the boundary and the input, an estimate of the Hausdorff distance), smallest and largest
dihedral angle, and the time to mesh.

- Shipped shapes (``tactile_core.scene.shapes``): the mesh is the one :func:`tetrahedralize` returns
  (pinned in ``tactile_core/assets/tetmesh``); the time is that of one fresh, uncached run of
  the pipeline on one thread.
- ``cylinder`` and ``box``: the structured extrusion mesher, against the exact cylinder (a
  256-gon) and box, uniform and graded under the pads (``ObjectSpec.contact_resolution_m``);
  the time is that of one call.
- Probes (``probe_*``): surfaces written as OBJ files and loaded as a user's file would be
  (``mesh_file``, ``size_m=None``): a 12-vertex L-shaped prism, a torus, a non-convex bottle and
  a 2,562-vertex sphere, each meshed fresh (the time includes reading the file).

``--pin`` re-meshes the shipped shapes and writes them into ``tactile_core/assets/tetmesh``
(fTetWild is not reproducible, so the pinned files are what makes the shipped meshes the same
on every machine). Writes ``mesh_quality.json`` and ``mesh_quality.md`` under ``--out``.

Usage (from the repository root)::

    python benchmarks/mesh_quality.py
    python benchmarks/mesh_quality.py --pin   # after changing a shape or the pipeline
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import platform
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

REPO_ROOT = Path(__file__).resolve().parents[1]
# Let the script run from a checkout without installing the package.
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

from benchmarks.common import markdown_table, write_outputs  # noqa: E402
from tactile_core import ObjectSpec, get_object, tetrahedralize  # noqa: E402
from tactile_core.meshing import (  # noqa: E402
    PINNED_MESH_DIR,
    clear_mesh_cache,
    mesh_quality,
    object_surface,
    pinned_mesh_path,
    save_tet_mesh,
    timed_tetrahedralize_surface,
)
from tactile_core.scene.catalogue import SOFT_SHELL  # noqa: E402
from tactile_core.scene.shapes import NOVEL_SHAPES, SURFACES, prism  # noqa: E402

HEADERS = [
    "object",
    "input vertices",
    "nodes (budget)",
    "boundary nodes",
    "tets",
    "volume error %",
    "area error %",
    "surface deviation mm",
    "min dihedral deg",
    "max dihedral deg",
    "time to mesh s",
]


def probe_surfaces() -> dict[str, trimesh.Trimesh]:
    """The four user-file probes of issue #11, in metres."""
    l_outline = np.array(
        [[0.0, 0.0], [0.06, 0.0], [0.06, 0.03], [0.025, 0.03], [0.025, 0.08], [0.0, 0.08]]
    )
    bottle = np.array(
        [
            [0.0, 0.0],
            [0.03, 0.0],
            [0.032, 0.005],
            [0.032, 0.06],
            [0.02, 0.075],
            [0.012, 0.085],
            [0.012, 0.1],
            [0.0, 0.1],
        ]
    )
    return {
        "probe_l_shape": prism(l_outline, [(0, 1, 2), (0, 2, 3), (0, 3, 5), (3, 4, 5)], 0.04),
        "probe_torus": trimesh.creation.torus(major_radius=0.025, minor_radius=0.01),
        "probe_bottle": trimesh.creation.revolve(bottle, sections=48),
        "probe_sphere_2562": trimesh.creation.icosphere(subdivisions=4, radius=0.03),
    }


def row(name: str, input_vertices: int, budget: Any, mesh, reference, seconds: float) -> dict:
    q = mesh_quality(mesh, reference)
    return {
        "object": name,
        "input_vertices": input_vertices,
        "node_budget": budget,
        "time_s": seconds,
        **q.as_dict(),
    }


def table_row(r: dict) -> list[Any]:
    budget = "-" if r["node_budget"] is None else r["node_budget"]
    return [
        r["object"],
        r["input_vertices"],
        f"{r['nodes']} ({budget})",
        r["surface_nodes"],
        r["tets"],
        f"{100 * r['volume_error']:+.2f}",
        f"{100 * r['area_error']:+.2f}",
        f"{1000 * r['surface_deviation_m']:.2f}",
        f"{r['min_dihedral_deg']:.1f}",
        f"{r['max_dihedral_deg']:.1f}",
        f"{r['time_s']:.2f}",
    ]


def shipped_rows(pin: bool) -> list[dict]:
    rows = []
    if pin:
        PINNED_MESH_DIR.mkdir(parents=True, exist_ok=True)
        for old in PINNED_MESH_DIR.glob("*.npz"):
            old.unlink()
    for name in NOVEL_SHAPES:
        spec = get_object(name)
        surface = object_surface(spec)
        fresh, seconds = timed_tetrahedralize_surface(surface, spec.node_budget, where=name)
        if pin:
            save_tet_mesh(pinned_mesh_path(spec), fresh)
            clear_mesh_cache()
        used = tetrahedralize(spec)
        rows.append(row(name, len(surface.vertices), spec.node_budget, used, surface, seconds))
        print(f"{name}: {len(used.vertices)} nodes, fresh run {seconds:.2f} s", flush=True)
    return rows


GRADED_CONTACT_RESOLUTIONS_M = (0.008, 0.006)
"""``contact_resolution_m`` of the graded catalogue meshes reported beside the uniform ones."""


def catalogue_rows() -> list[dict]:
    rows = []
    variants = [(name, get_object(name)) for name in ("cylinder", "box")]
    variants += [
        (f"{name} graded {1e3 * h:g} mm", replace(get_object(name), contact_resolution_m=h))
        for name in ("cylinder", "box")
        for h in GRADED_CONTACT_RESOLUTIONS_M
    ]
    for name, spec in variants:
        start = time.perf_counter()
        mesh = tetrahedralize(spec)
        seconds = time.perf_counter() - start
        sx, sy, sz = spec.size_m
        if spec.shape == "cylinder":
            exact = trimesh.creation.cylinder(radius=sx / 2, height=sz, sections=256)
        else:
            exact = trimesh.creation.box(extents=(sx, sy, sz))
        exact.apply_translation((0.0, 0.0, sz / 2))
        rows.append(row(name, 0, None, mesh, exact, seconds))
    return rows


def probe_rows(folder: Path, node_budget: int) -> list[dict]:
    rows = []
    for name, surface in probe_surfaces().items():
        path = folder / f"{name}.obj"
        surface.export(path)
        start = time.perf_counter()
        spec = ObjectSpec(
            name=name,
            shape="mesh",
            size_m=None,
            mass_kg=0.2,
            material=SOFT_SHELL,
            mesh_file=str(path),
            rest_pose="as_given",
            node_budget=node_budget,
        )
        mesh = tetrahedralize(spec)
        seconds = time.perf_counter() - start
        rows.append(
            row(name, len(surface.vertices), node_budget, mesh, object_surface(spec), seconds)
        )
        print(f"{name}: {len(mesh.vertices)} nodes in {seconds:.2f} s", flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default=str(REPO_ROOT / "benchmarks" / "results" / "mesh_quality"))
    parser.add_argument(
        "--pin", action="store_true", help="re-mesh the shipped shapes and pin them"
    )
    parser.add_argument("--probe-budget", type=int, default=100, help="node budget of probes")
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory() as tmp:
        # The probes are meshed fresh: a private cache folder, not the user's.
        os.environ["TACTILE_GRASP_CACHE_DIR"] = str(Path(tmp) / "cache")
        shipped = shipped_rows(args.pin)
        catalogue = catalogue_rows()
        probes = probe_rows(Path(tmp), args.probe_budget)

    versions = {}
    for package in ("pytetwild", "fast-simplification", "trimesh", "numpy"):
        try:
            versions[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            versions[package] = None
    data = {
        "machine": {"platform": platform.platform(), "python": platform.python_version()},
        "versions": versions,
        "surfaces": sorted(SURFACES.names()),
        "shipped": shipped,
        "catalogue": catalogue,
        "probes": probes,
    }
    table = "\n\n".join(
        [
            "# Tetrahedral mesh quality",
            "Shipped shapes (pinned meshes; time: one fresh uncached run, one thread):",
            markdown_table(HEADERS, [table_row(r) for r in shipped]),
            "Catalogue (structured extrusion mesher, against the exact cylinder and box):",
            markdown_table(HEADERS, [table_row(r) for r in catalogue]),
            "User-file probes (OBJ files, `size_m=None`, meshed fresh; time includes loading):",
            markdown_table(HEADERS, [table_row(r) for r in probes]),
            f"Machine: {platform.platform()}, Python {platform.python_version()}; "
            + ", ".join(f"{k} {v}" for k, v in versions.items())
            + ". Times are wall-clock on a shared 2-core machine.",
        ]
    )
    out = write_outputs(args.out, "mesh_quality", data, table)
    print(table)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

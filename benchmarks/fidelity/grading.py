"""The simulation mesh's trade-off: nodes, error against the FEM reference, cost per env step.

For each object, the catalogue's uniform mesh, uniformly refined ones (``--uniform``,
``ObjectSpec.mesh_resolution_m``) and meshes graded under the pads (``--graded``,
``ObjectSpec.contact_resolution_m`` with the catalogue's far-field size) are set beside the
converged FEM reference (``fidelity.json``), each as:

- nodes of the tetrahedral mesh;
- the linear FEM of that very mesh (linear tetrahedra stuck to two rigid pads over the pad
  patch, :func:`backends.sapien.particles.plate_contact`): what the mesh alone allows, with no
  engine's contact or solver in the way;
- each engine's squeeze at its own stiffness (``SimulationSpec.stiffness="engine"``: the fitted
  factors belong to one mesh each), the object's compression from first contact;
- the backend's cost of one env step (one 50 ms control step, ``step`` + ``state``) while it
  squeezes, and its ratio to the catalogue mesh's in the same run.

Ratios are engine (or linear FEM) / reference, from first contact (0.2 N on each pad): the
worst over 1 N to the reference's 5 % strain force, and at the largest force.

    python -m benchmarks.fidelity.grading --backends pybullet sapien --objects box cylinder
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from backends.sapien.particles import fem_stiffness_matrix, plate_contact
from benchmarks.compliance import available_backends
from tactile_core import get_object
from tactile_core.meshing import object_mesh
from tactile_core.specs import ObjectSpec

from ..common import markdown_table, write_outputs
from .engine_curves import CONTACT_FORCE_N, compare, load_reference, measure, worst_ratio
from .engines import REPO_ROOT
from .reference import squeeze_setup

FORCES_N = (1.0, 2.0, 3.0, 5.0, 8.0, 10.0)
"""Forces the ratios are read at (N): the acceptance range and above it."""


def mesh_variants(
    obj: str, uniform_m: Sequence[float], graded_m: Sequence[float]
) -> list[tuple[str, ObjectSpec]]:
    """(label, spec) of the catalogue mesh, each uniform resolution and each graded one."""
    base = get_object(obj)
    out = [(f"catalogue ({1e3 * base.mesh_resolution_m:g} mm)", base)]
    out += [(f"uniform {1e3 * h:g} mm", replace(base, mesh_resolution_m=h)) for h in uniform_m]
    out += [(f"graded {1e3 * h:g} mm", replace(base, contact_resolution_m=h)) for h in graded_m]
    return out


def linear_fem_from_contact_mm(spec: ObjectSpec, forces_n: Sequence[float]) -> list[float]:
    """The linear FEM of ``spec``'s simulation mesh, stuck to rigid pads: the squeeze from
    first contact (0.2 N) at each force (mm)."""
    mesh = object_mesh(spec)
    material = spec.material
    k = fem_stiffness_matrix(mesh, material.youngs_modulus_pa, material.poisson_ratio)
    half = squeeze_setup(spec).pad_half_size_m
    pad = (2 * half[0], 2 * half[1])

    def squeeze_m(force_n: float) -> float:
        return 2 * plate_contact(k, mesh.vertices, pad, 0.0, force_n).indentation_m

    first = squeeze_m(CONTACT_FORCE_N)
    return [1e3 * (squeeze_m(f) - first) for f in forces_n]


def _ratios(values: Sequence[float], ref: Sequence[float]) -> list[float]:
    return [
        v / r if r > 0 and math.isfinite(v) else math.nan for v, r in zip(values, ref, strict=True)
    ]


def run(
    backends: Sequence[str],
    objects: Sequence[str],
    uniform_m: Sequence[float],
    graded_m: Sequence[float],
    reference_path: Path,
    speed_mps: float = 0.002,
) -> dict[str, Any]:
    forces = list(FORCES_N)
    reference = load_reference(reference_path, objects, forces)
    rows: list[dict[str, Any]] = []
    for obj in objects:
        ref = reference[obj]
        strain_range = (1.0, ref["force_at_5pct_strain_n"])
        baseline_ms: dict[str, float] = {}
        for label, spec in mesh_variants(obj, uniform_m, graded_m):
            row: dict[str, Any] = {
                "object": obj,
                "mesh": label,
                "mesh_resolution_m": spec.mesh_resolution_m,
                "contact_resolution_m": spec.contact_resolution_m,
                "nodes": len(object_mesh(spec).vertices),
            }
            linear = _ratios(linear_fem_from_contact_mm(spec, forces), ref["from_contact_mm"])
            row["linear_fem"] = {
                "ratio": linear,
                "worst": worst_ratio(forces, linear, strain_range),
                "at_max_force": linear[-1],
            }
            for b in backends:
                print(f"[grading] {obj} / {label} / {b} ...", flush=True)
                eng = measure(b, spec, forces, speed_mps, stiffness="engine")
                cmp = compare(ref, eng, forces)
                baseline_ms.setdefault(b, eng["step_ms"])
                row[b] = {
                    "ratio": cmp["object_ratio"],
                    "worst": cmp["object_worst_ratio"],
                    "at_max_force": cmp["object_ratio"][-1],
                    "step_ms": eng["step_ms"],
                    "cost_ratio": eng["step_ms"] / baseline_ms[b],
                }
            rows.append(row)
    return {
        "backends": list(backends),
        "objects": list(objects),
        "forces_n": forces,
        "speed_mps": speed_mps,
        "reference_file": str(reference_path),
        "force_at_5pct_strain_n": {o: reference[o]["force_at_5pct_strain_n"] for o in objects},
        "rows": rows,
    }


def _r(v: float) -> str:
    return "not reached" if not math.isfinite(v) else f"{v:.2f}"


def report(data: dict[str, Any]) -> str:
    head = ["object", "mesh", "nodes", "linear FEM: worst", f"at {data['forces_n'][-1]:g} N"]
    for b in data["backends"]:
        head += [f"{b}: worst", f"at {data['forces_n'][-1]:g} N", "ms / env step", "x cost"]
    body = []
    for row in data["rows"]:
        line = [row["object"], row["mesh"], row["nodes"]]
        line += [_r(row["linear_fem"]["worst"]), _r(row["linear_fem"]["at_max_force"])]
        for b in data["backends"]:
            e = row[b]
            line += [_r(e["worst"]), _r(e["at_max_force"])]
            line += [f"{e['step_ms']:.0f}", f"{e['cost_ratio']:.1f}"]
        body.append(line)
    strain = ", ".join(f"{o} {f:.1f} N" for o, f in data["force_at_5pct_strain_n"].items())
    note = (
        "Compression from first contact (0.2 N on each pad), engine or linear FEM / the "
        "converged FEM reference: 'worst' is the ratio furthest from 1 over 1 N to the 5 % "
        f"strain force ({strain}). Linear FEM: linear tetrahedra of the simulation mesh stuck "
        "to rigid pads (the mesh's own discretisation error). Engines: the object's thickness "
        "along the pads' centre line, at the engine's own stiffness (no fitted factor), "
        f"squeezed at {1e3 * data['speed_mps']:g} mm/s per jaw. ms / env step: one 50 ms "
        "control step of the backend (step + state) during the squeeze; x cost: over the "
        "catalogue mesh in the same run."
    )
    return markdown_table(head, body) + "\n\n" + note + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.fidelity.grading", description=__doc__.split("\n\n")[0]
    )
    valid = available_backends()
    parser.add_argument("--backends", nargs="+", default=valid, help=f"of {', '.join(valid)}")
    parser.add_argument("--objects", nargs="+", default=["box", "cylinder"])
    parser.add_argument(
        "--uniform",
        nargs="*",
        type=float,
        default=[0.015, 0.01],
        help="uniform mesh resolutions (m) besides the catalogue's",
    )
    parser.add_argument(
        "--graded",
        nargs="*",
        type=float,
        default=[0.012, 0.008, 0.006],
        help="contact resolutions (m) of graded meshes (far field: the catalogue's)",
    )
    parser.add_argument("--speed", type=float, default=0.002, help="closing speed per jaw (m/s)")
    parser.add_argument("--out", default=str(REPO_ROOT / "benchmarks" / "results" / "fidelity"))
    parser.add_argument("--reference", default=None, help="default: <out>/fidelity.json")
    args = parser.parse_args(argv)
    for b in args.backends:
        if b not in valid:
            parser.error(f"--backends: unknown backend {b!r}; valid: {', '.join(valid)}")
    path = Path(args.reference or Path(args.out) / "fidelity.json")
    try:
        load_reference(path, args.objects, FORCES_N)
    except ValueError as err:
        parser.error(str(err))
    try:
        for obj in args.objects:
            mesh_variants(obj, args.uniform, args.graded)
    except ValueError as err:
        parser.error(f"--objects / --uniform / --graded: {err}")
    if not (math.isfinite(args.speed) and args.speed > 0):
        parser.error(f"--speed must be finite and > 0 m/s, got {args.speed}")
    t0 = time.perf_counter()
    data = run(args.backends, args.objects, args.uniform, args.graded, path, args.speed)
    data["wall_s"] = time.perf_counter() - t0
    table = report(data)
    print(table)
    out = write_outputs(args.out, "grading", data, table)
    print(f"[grading] wrote {out / 'grading'}.json, grading.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

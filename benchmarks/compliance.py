"""Cross-engine compliance: the finger gap at which a slow squeeze reaches a fixed pad force.

For each backend and object, the gripper is loaded open around the object at the env's grasp
height (mid-height, raised so that the fingertips clear the floor), follows the object's middle
in x and y until both pads touch it (a ball rolls on after the load on either engine), and
closes slowly (quasi-static, ``--speed``); every control step records the pad gap and the pad
forces. The gap at force F is read off the first crossing of F by the mean pad force, by linear
interpolation between steps; the contact gap is where both pads first carry 0.2 N. With two or
more backends, the relative gap difference against the first one is reported (acceptance for
the training objects: <= 25 %; for the mesh shapes up to 10 N: <= 10 %), and the relative
difference of the squeeze (contact gap minus the gap at F: the part of the gap that the
stiffness sets), which is the stricter figure.

Objects are catalogue names or the non-catalogue mesh shapes of :data:`MESH_SHAPES` (a ball,
an ellipsoid, a capsule lying along y, an L-block), built with trimesh, written as STL files
into a temporary folder and meshed by :func:`tactile_core.tetrahedralize` from an
``ObjectSpec(shape="mesh")`` (the training cylinder's material and density, the default node
budget). ``--shapes`` adds all of those.

Usage (from the repository root)::

    python benchmarks/compliance.py --backends sapien pybullet mujoco --objects cylinder box \
        --forces 5 10 --out benchmarks/out
    python benchmarks/compliance.py --backends pybullet sapien --objects cylinder box \
        --shapes --forces 2 5 10 --out benchmarks/results/compliance_mesh
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parents[1]
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from tactile_core import GripperCommand, SceneSpec, get_object, get_robot, make_backend  # noqa: E402
from tactile_core.physics.backend import BackendState, PhysicsBackend, backend_names  # noqa: E402
from tactile_core.specs import ObjectSpec, ObjectStiffness, RobotSpec, SimulationSpec  # noqa: E402

try:  # the shared helpers, when the benchmarks package has them
    from benchmarks.common import markdown_table, write_outputs
except ImportError:  # pragma: no cover - fallback for a bare checkout
    markdown_table = None  # type: ignore[assignment]
    write_outputs = None  # type: ignore[assignment]


# -- non-catalogue mesh shapes ---------------------------------------------------------------


def _ball() -> trimesh.Trimesh:
    return trimesh.creation.icosphere(subdivisions=3, radius=0.03)


def _ellipsoid() -> trimesh.Trimesh:
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    mesh.apply_scale([0.035, 0.0275, 0.025])
    return mesh


def _capsule() -> trimesh.Trimesh:
    """Radius 25 mm, a 50 mm straight part: the issue's object, lying across the jaws (y)."""
    mesh = trimesh.creation.capsule(height=0.05, radius=0.025)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [1, 0, 0]))
    return mesh


def _l_block() -> trimesh.Trimesh:
    """An L-shaped profile in the y-z plane (a 30 mm high foot on +y), 55 mm deep along x:
    the jaws close on the upright's flat faces, the foot sticks out sideways."""
    profile = np.array([[-30, 0], [30, 0], [30, 30], [15, 30], [15, 80], [-30, 80]]) * 1e-3
    n, half = len(profile), 0.0275
    vertices = np.vstack([np.column_stack([np.full(n, x), profile]) for x in (-half, half)])
    caps = [(0, 1, 2), (0, 2, 3), (0, 3, 5), (3, 4, 5)]
    faces = [(a, c, b) for a, b, c in caps] + [(a + n, b + n, c + n) for a, b, c in caps]
    for i in range(n):
        j = (i + 1) % n
        faces += [(i, j, j + n), (i, j + n, i + n)]
    mesh = trimesh.Trimesh(vertices, np.asarray(faces), process=True)
    mesh.fix_normals()
    return mesh


_SPEC_FIELDS = {f.name for f in fields(ObjectSpec)}

MESH_SHAPES: dict[str, Callable[[], trimesh.Trimesh]] = {
    "ball": _ball,
    "ellipsoid": _ellipsoid,
    "capsule": _capsule,
    "l_block": _l_block,
}
"""Non-catalogue shapes (object-frame metres): ball 60 mm, ellipsoid 70 x 55 x 50 mm, capsule
50 mm thick and 100 mm long lying along y, L-block 55 x 60 x 80 mm."""


def mesh_shape_spec(name: str, directory: str | Path) -> ObjectSpec:
    """An ``ObjectSpec(shape="mesh")`` of one of :data:`MESH_SHAPES`, its STL written into
    ``directory``: the training cylinder's material and density."""
    if name not in MESH_SHAPES:
        raise ValueError(f"unknown mesh shape {name!r}; known: {sorted(MESH_SHAPES)}")
    surface = MESH_SHAPES[name]()
    if not surface.is_watertight:
        raise ValueError(f"mesh shape {name!r} is not watertight")
    path = Path(directory) / f"{name}.stl"
    surface.export(str(path))
    base = get_object("cylinder")
    sx, sy, sz = base.size_m
    density = base.mass_kg / (math.pi * sx * sy / 4.0 * sz)
    # Kept as built (where the core can turn meshes onto their most stable face): the capsule
    # lies across the jaws, the ellipsoid's long axis is the closing axis.
    as_given = {"rest_pose": "as_given"} if "rest_pose" in _SPEC_FIELDS else {}
    return ObjectSpec(
        name=f"mesh_{name}",
        shape="mesh",
        size_m=tuple(float(e) for e in surface.extents),  # type: ignore[arg-type]
        mass_kg=round(density * float(surface.volume), 4),
        material=replace(base.material),
        color_rgba=(0.6, 0.6, 0.6, 1.0),
        mesh_file=str(path),
        **as_given,  # type: ignore[arg-type]
    )


def resolve_object(name: str, directory: str | Path) -> ObjectSpec:
    """A catalogue object by name, or a mesh shape of :data:`MESH_SHAPES` (STL in
    ``directory``)."""
    if name in MESH_SHAPES:
        return mesh_shape_spec(name, directory)
    return get_object(name)


def available_backends() -> list[str]:
    """Backends whose package is present in this checkout (engines may still be missing)."""
    return [n for n in backend_names() if (REPO_ROOT / "backends" / n / "__init__.py").is_file()]


def squeeze_curve(
    backend_name: str,
    obj: ObjectSpec | str,
    speed_mps: float,
    max_force_n: float,
    settle_steps: int = 5,
    max_time_s: float = 12.0,
    centre: bool = True,
    contact_force_n: float = 0.2,
    observer: Callable[[PhysicsBackend], Callable[[BackendState], Any]] | None = None,
    stiffness: ObjectStiffness = "engine",
) -> dict[str, Any]:
    """Close at ``speed_mps`` until the mean pad force passes ``max_force_n``; return the
    per-step gap and force samples and the wall time per step. ``obj`` is a spec or a
    catalogue name. With ``centre``, the jaws follow the object's middle (x, y) until both
    pads touch it (``contact_force_n`` each): a ball rolls on after the load on either engine,
    and the jaws would otherwise push it along the floor, or pinch it off-centre and squeeze
    it out sideways, instead of squeezing it.

    ``observer``, if given, is called once with the loaded backend and returns a function
    called with the state after every closing step; its results are returned as
    ``"observations"`` (one per step) and its time is left out of ``step_ms``
    (``observe_ms``). ``stiffness``: ``SimulationSpec.stiffness``."""
    if isinstance(obj, str):
        obj = get_object(obj)
    robot = get_robot("floating_2f85")
    scene = SceneSpec(
        robot=robot,
        object=obj,
        gripper_start_pose=(0.0, 0.0, grasp_height_m(robot, obj), 0.0, 0.0, 0.0),
        simulation=SimulationSpec(stiffness=stiffness),
    )
    backend = make_backend(backend_name)
    t0 = time.perf_counter()
    backend.load(scene)
    load_s = time.perf_counter() - t0
    tcp = backend.state().tcp_pose
    nodes = len(backend.state().object_vertices)
    # SAPIEN's particle model (a private attribute, read for the record only).
    calibration = getattr(getattr(backend, "_model", None), "calibration", None)
    observe = None if observer is None else observer(backend)
    observations: list[Any] = []
    observe_s = 0.0
    for _ in range(settle_steps):
        if centre:
            tcp = _centred(tcp, backend.state().object_vertices)
        backend.step(GripperCommand(tcp, 0.0))
    gaps, forces, pads = [], [], []
    steps = 0
    t0 = time.perf_counter()
    dt = scene.simulation.control_dt_s
    held = False
    while steps * dt < max_time_s:
        if centre and not held:
            tcp = _centred(tcp, backend.state().object_vertices)
        backend.step(GripperCommand(tcp, speed_mps))
        s = backend.state()
        held = held or bool(np.min(s.pad_forces_n) >= contact_force_n)
        steps += 1
        gaps.append(float(s.pad_gap_m))
        pads.append([float(f) for f in s.pad_forces_n])
        forces.append(float(np.mean(s.pad_forces_n)))
        if observe is not None:
            t1 = time.perf_counter()
            observations.append(observe(s))
            observe_s += time.perf_counter() - t1
        if forces[-1] >= max_force_n or not np.isfinite(forces[-1]):
            break
    wall = (time.perf_counter() - t0 - observe_s) / max(steps, 1)
    backend.close()
    out: dict[str, Any] = {
        "gaps": gaps,
        "forces": forces,
        "pad_forces": pads,
        "load_s": load_s,
        "step_ms": 1e3 * wall,
        "rest_width_m": obj.rest_width_m,
        "nodes": nodes,
        "calibration": None if calibration is None else float(calibration),
        # The engine's modulus factor against the FEM reference (tactile_core.physics.calibration).
        "modulus_factor": float(getattr(backend, "modulus_factor", 1.0)),
    }
    if observe is not None:
        out.update(observations=observations, observe_ms=1e3 * observe_s / max(steps, 1))
    return out


def grasp_height_m(robot: RobotSpec, obj: ObjectSpec) -> float:
    """The env's grasp height: mid-height, raised so that the fingertips clear the floor
    (objects under ~56 mm tall); mid-height where the placement rules are not there."""
    try:
        from tactile_core.scene.placement import GraspLimits
    except ImportError:  # pragma: no cover - an older core
        return obj.size_m[2] / 2.0
    return GraspLimits.for_robot(robot).grasp_height_m(obj)


def _centred(tcp: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """``tcp`` moved in x and y to the middle of the object's bounding box."""
    out = np.array(tcp, dtype=np.float64)
    out[:2, 3] = 0.5 * (vertices[:, :2].min(axis=0) + vertices[:, :2].max(axis=0))
    return out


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


def contact_gap(
    gaps: list[float],
    forces: list[float],
    threshold: float = 0.2,
    pad_forces: list[list[float]] | None = None,
) -> float:
    """Gap (m) at first contact: the mean force above ``threshold``, or with ``pad_forces``
    the smaller pad force (both jaws touch; one jaw pushing the object along is no contact)."""
    if pad_forces is not None:
        forces = [min(f) for f in pad_forces]
    return gap_at_force(gaps, forces, threshold)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--backends",
        nargs="+",
        default=None,
        help="backend names (default: every backend package in backends/)",
    )
    parser.add_argument(
        "--objects",
        nargs="*",
        default=None,
        help=f"catalogue names or mesh shapes ({', '.join(MESH_SHAPES)}); "
        "default: cylinder box (none with --shapes)",
    )
    parser.add_argument("--shapes", action="store_true", help="add every mesh shape of MESH_SHAPES")
    parser.add_argument("--forces", nargs="+", type=float, default=[5.0, 10.0])
    parser.add_argument("--speed", type=float, default=0.005, help="closing speed (m/s)")
    parser.add_argument(
        "--tolerance",
        type=float,
        default=0.10,
        help="relative gap difference counted as agreement in the summary",
    )
    parser.add_argument("--out", default=str(REPO_ROOT / "benchmarks" / "out"))
    args = parser.parse_args(argv)
    names = args.backends or available_backends()
    objects = list(args.objects) if args.objects is not None else []
    if args.objects is None and not args.shapes:
        objects = ["cylinder", "box"]
    if args.shapes:
        objects += [s for s in MESH_SHAPES if s not in objects]

    results: dict[str, dict[str, Any]] = {}
    with tempfile.TemporaryDirectory(prefix="compliance_meshes_") as mesh_dir:
        specs = {obj: resolve_object(obj, mesh_dir) for obj in objects}
        for name in names:
            for obj in objects:
                print(f"[compliance] {name} / {obj} ...", flush=True)
                try:
                    curve = squeeze_curve(name, specs[obj], args.speed, max(args.forces))
                except (ValueError, RuntimeError) as err:
                    print(f"[compliance] {name} / {obj} failed: {err}", flush=True)
                    continue
                curve["gap_at_force_m"] = {
                    str(f): gap_at_force(curve["gaps"], curve["forces"], f) for f in args.forces
                }
                curve["contact_gap_m"] = contact_gap(
                    curve["gaps"], curve["forces"], pad_forces=curve["pad_forces"]
                )
                curve["size_m"] = list(specs[obj].size_m)
                curve["mass_kg"] = specs[obj].mass_kg
                results.setdefault(name, {})[obj] = curve

    headers = ["backend", "object", "contact gap (mm)"]
    headers += [f"gap @ {f:g} N (mm)" for f in args.forces]
    headers += [f"compression @ {f:g} N" for f in args.forces]
    headers += ["nodes", "ms / step"]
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
                    c["nodes"],
                    c["step_ms"],
                ]
            )
    comparison = compare(results, names, objects, args.forces)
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
                "gap rel. diff.",
                "squeeze ref (mm)",
                "squeeze (mm)",
                "squeeze rel. diff.",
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
                    1e3 * c["squeeze_ref_m"],
                    1e3 * c["squeeze_m"],
                    c["squeeze_relative_difference"],
                ]
                for c in comparison
            ],
        )
        table += "\n\n" + summary(comparison, args.tolerance)
    print(table)
    data = {
        "speed_mps": args.speed,
        "forces_n": args.forces,
        "objects": objects,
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


def compare(
    results: dict[str, dict[str, Any]], names: list[str], objects: list[str], forces: list[float]
) -> list[dict[str, Any]]:
    """Every backend against the first one, per object and force: gaps, squeezes (contact
    gap minus the gap at the force) and their relative differences."""
    comparison: list[dict[str, Any]] = []
    if len(names) < 2:
        return comparison
    ref = names[0]
    for name in names[1:]:
        for obj in objects:
            if obj not in results.get(ref, {}) or obj not in results.get(name, {}):
                continue
            r, c = results[ref][obj], results[name][obj]
            for f in forces:
                g_ref, g = r["gap_at_force_m"][str(f)], c["gap_at_force_m"][str(f)]
                s_ref, s = r["contact_gap_m"] - g_ref, c["contact_gap_m"] - g
                comparison.append(
                    {
                        "reference": ref,
                        "backend": name,
                        "object": obj,
                        "force_n": f,
                        "gap_ref_m": g_ref,
                        "gap_m": g,
                        "relative_difference": abs(g - g_ref) / g_ref,
                        "squeeze_ref_m": s_ref,
                        "squeeze_m": s,
                        "squeeze_relative_difference": abs(s - s_ref) / s_ref
                        if s_ref > 0
                        else float("nan"),
                    }
                )
    return comparison


def summary(comparison: list[dict[str, Any]], tolerance: float) -> str:
    """One line per backend pair and object: the largest gap and squeeze differences over
    the forces, and whether the gap stays within ``tolerance``."""
    per_object: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for c in comparison:
        per_object.setdefault((c["reference"], c["backend"], c["object"]), []).append(c)

    def worst(values: list[float]) -> float:  # NaN (a force never reached) wins
        return max(values) if all(math.isfinite(v) for v in values) else float("nan")

    rows = []
    for (ref, name, obj), cs in per_object.items():
        gap = worst([c["relative_difference"] for c in cs])
        squeeze = worst([c["squeeze_relative_difference"] for c in cs])
        rows.append([ref, name, obj, gap, squeeze, "yes" if gap <= tolerance else "no"])
    return _table(
        [
            "reference",
            "backend",
            "object",
            "max gap rel. diff.",
            "max squeeze rel. diff.",
            f"gap within {tolerance:.0%}",
        ],
        rows,
    )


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

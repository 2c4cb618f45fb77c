"""The engines against the FEM reference: ``python -m benchmarks.fidelity.engines``.

Each engine squeezes each object quasi-statically (:func:`benchmarks.compliance.squeeze_curve`:
the floating 2F-85 at the env's grasp height, closing at ``--speed`` per jaw) while the
paper's gel-depth sensor renders both pads after every control step. Per requested pad force
(the mean of the two pads, read at its first crossing, linear between steps):

- compression from first contact, gap(F_c) - gap(F), against the reference's c(F) - c(F_c),
  with F_c = 0.2 N on each pad: both engines hold the object ~1 mm off each pad (a collision
  margin, a contact radius), a standoff that this difference cancels; rest width - gap(F) is
  recorded too;
- contact width across the pad on its centre line (:func:`.reference.tactile_profile`, mean
  of the two pads), read two ways: ``image`` within the touch tolerance of the line's own
  smallest gap (the patch the image shows, standoff removed) and ``raw`` within it of the pad
  plane (the reference's definition: 0 while the standoff exceeds the tolerance);
- the log-log slope of the widths against force over 1-8 N, and the width at first contact.

Usage (from the repository root; the reference comes from ``python -m benchmarks.fidelity``)::

    python -m benchmarks.fidelity.engines --backends pybullet sapien mujoco \
        --objects box cylinder --forces 0.5 1 2 3 5 8 10 --out benchmarks/results/fidelity
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import markdown_table, write_outputs
from benchmarks.compliance import available_backends
from tactile_core import get_object, get_robot
from tactile_core.sensors.gel_depth import GEL_MODELS, GelDepthSpec
from tactile_core.specs import OBJECT_STIFFNESS, ObjectSpec

from .engine_curves import (
    CONTACT_FORCE_N,
    IMAGE_SIZE_PX,
    compare,
    load_reference,
    measure,
    reference_at,
)
from .reference import ROBOT, default_touch_tolerance_m

DEFAULT_FORCES_N = (0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 10.0)
REPO_ROOT = Path(__file__).resolve().parents[2]


def _mm(v: float | None, digits: int = 3, missing: str = "not reached") -> str:
    if v is None or not math.isfinite(v):
        return missing
    return f"{round(v, digits) + 0.0:.{digits}f}"  # + 0.0: no "-0.00"


def _force_tables(obj: str, ref: dict, runs: dict[str, dict], forces: list[float]) -> str:
    """Compression from contact and the widths of one object, one row per force."""
    head = ["force (N)", "reference (mm)"]
    for b in runs:
        head += [f"{b} object (mm)", f"{b} / ref"]
    rows = []
    for i, f in enumerate(forces):
        row = [f"{f:g}", _mm(ref["from_contact_mm"][i])]
        for r in runs.values():
            row += [_mm(r["object_from_contact_mm"][i]), _mm(r["object_ratio"][i], 2)]
        rows.append(row)
    text = (
        f"### {obj}: the object's compression from first contact, its thickness along the "
        "pads' centre line at 0.2 N minus at F\n\n"
    )
    text += markdown_table(head, rows)
    head = ["force (N)", "reference (mm)"]
    for b in runs:
        head += [f"{b} (mm)", f"{b} / ref", f"{b}: rest - gap (mm)"]
    rows = []
    for i, f in enumerate(forces):
        row = [f"{f:g}", _mm(ref["from_contact_mm"][i])]
        for r in runs.values():
            row += [_mm(r["from_contact_mm"][i]), _mm(r["ratio"][i], 2)]
            row.append(_mm(r["compression_mm"][i]))
        rows.append(row)
    text += f"\n\n### {obj}: the pad gap's closure from first contact, gap(0.2 N) - gap(F)\n\n"
    text += markdown_table(head, rows)
    head = ["force (N)", "ref contact width (mm)", "ref active-set width (mm)"]
    for b in runs:
        head += [f"{b} image width (mm)", f"{b} raw width (mm)"]
    rows = []
    for i, f in enumerate(forces):
        row = [f"{f:g}", _mm(ref["touch_width_mm"][i], 2), _mm(ref["active_width_mm"][i], 2)]
        for r in runs.values():
            row += [_mm(r["image_width_mm"][i], 2), _mm(r["raw_width_mm"][i], 2)]
        rows.append(row)
    text += f"\n\n### {obj}: contact width across the pad on its centre line\n\n"
    text += markdown_table(head, rows)
    head = ["force (N)"]
    for b in runs:
        head += [f"{b} mean value", f"{b} spread (std / mean)"]
    rows = [
        [f"{f:g}"]
        + [v for r in runs.values() for v in (_mm(r["mean_value"][i]), _mm(r["spread"][i]))]
        for i, f in enumerate(forces)
    ]
    text += f"\n\n### {obj}: the pad image, mean over the pad and its spread\n\n"
    return text + markdown_table(head, rows)


def report(data: dict[str, Any]) -> str:
    """The Markdown tables: per object compression and widths per force, then summaries."""
    parts, ref_rows, rows = [], [], []
    for obj in data["objects"]:
        ref = data["reference"][obj]
        runs = {b: data["engines"][b][obj] for b in data["backends"]}
        parts.append(_force_tables(obj, ref, runs, data["forces_n"]))
        f5 = ref["force_at_5pct_strain_n"]
        at_c = ref["at_contact"]
        ref_rows.append(
            [obj, f"{f5:.2f}"]
            + [_mm(ref[f"{k}_width_slope"], 2, "n/a") for k in ("touch", "active")]
            + [_mm(at_c[f"{k}_width_mm"], 2) for k in ("touch", "active")]
        )
        for b, r in runs.items():
            fc = r["first_contact"]
            where = "" if fc["force_n"] is None else f" ({fc['force_n']:.2f} N)"
            rows.append(
                [obj, b, f"{r.get('modulus_factor', 1.0):.3f}", _mm(r["object_worst_ratio"], 2)]
                + [_mm(r["worst_ratio"], 2), _mm(r["image_width_slope"], 2, "n/a")]
                + [_mm(fc["image_width_mm"], 2) + where, _mm(fc["standoff_mm"], 2)]
                + [f"{r['max_force_n']:.1f}", f"{r['step_ms']:.1f}", r["nodes"]]
            )
    head = ["object", "5 % strain force (N)", "contact width slope 1-8 N"]
    head += ["active-set width slope 1-8 N", "contact width @ 0.2 N (mm)"]
    head += ["active-set width @ 0.2 N (mm)"]
    parts.append("### Summary: FEM reference\n\n" + markdown_table(head, ref_rows))
    head = ["object", "engine", "modulus factor", "worst object compression ratio, 1 N .. "]
    head[-1] += "5 % strain force"
    head += ["worst pad-gap closure ratio, same range"]
    head += ["image width slope 1-8 N", "image width at first contact (mm)"]
    head += ["standoff at first contact (mm)", "max force (N)", "ms / step", "nodes"]
    parts.append("### Summary: engines\n\n" + markdown_table(head, rows))
    tol = data["touch_tolerance_mm"]
    widths = (
        f"Image width: within {tol:.2f} mm of the line's smallest gap (the standoff removed); "
        f"raw width: within {tol:.2f} mm of the pad plane (the reference's definition: 0 while "
        "the engine's standoff exceeds the tolerance)."
    )
    if data.get("gel_model") == "indentation":
        widths = (
            "Gel model 'indentation' (a Winkler layer carrying the pad force): image and raw "
            "width are the indented patch on the centre line (pixels reading > 0); no standoff "
            "or tolerance enters it."
        )
    parts.append(
        f"Engines squeezed at {1e3 * data['speed_mps']:g} mm/s per jaw; widths from the "
        f"gel-depth image of the object's {data.get('rendered_surface', 'sensing surface')} "
        f"at {data['image_size_px']} px ({data['image_size_px'] // 2} columns "
        f"over the pad width, {data['pixel_mm']:.2f} mm/px), mean of the two pads, at the "
        f"first crossing of each force. {widths} "
        f"Reference contact width: its surface within {1e3 * default_touch_tolerance_m():.2f} "
        "mm of the pad plane; "
        "active-set width: where it truly touches. Log-log slopes: least squares over the "
        "listed forces in 1-8 N. First contact: the first step with >= 0.2 N on each pad (its "
        "force in brackets); the reference's at 0.2 N. Worst ratio: the engine / reference "
        "ratio furthest from 1 over the listed forces in that range, for the object's own "
        "compression (what the reference's is: its pads are stuck to the surface) and for the "
        "pad gap (which adds any change of the engine's contact standoff). Modulus factor: "
        "the engine's fitted E_engine / E (tactile_core.physics.calibration). ms / step: "
        "one control step of the backend (step + state), without the tactile rendering. "
        f"Run time {data['wall_s']:.0f} s wall."
    )
    return "\n\n".join(parts)


def plot(data: dict[str, Any], curves: dict[str, Any], path: Path) -> None:
    """Compression from contact and image width against pad force: the reference's solved
    points (``curves``: fidelity.json's per object) and every engine step after contact."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    objects = data["objects"]
    fig, axes = plt.subplots(len(objects), 2, figsize=(10, 3.6 * len(objects)), squeeze=False)
    for (left, right), obj in zip(axes, objects, strict=True):
        # The reference was solved past 20 N: only the range of the engines' forces is drawn.
        top = 1.2 * max(data["forces_n"])
        pts = [p for p in curves[obj]["points"] if p["force_n"] <= top]
        f_ref = np.array([p["force_n"] for p in pts])
        f_on = f_ref[f_ref >= CONTACT_FORCE_N].tolist()
        left.plot(f_on, reference_at(curves[obj], f_on)["from_contact_mm"], "k-", label="FEM")
        for key, style, what in (
            ("touch_width_m", "k-", "contact"),
            ("active_width_m", "k--", "active"),
        ):
            right.loglog(f_ref, [1e3 * p[key] for p in pts], style, label=f"FEM: {what}")
        for b in data["backends"]:
            r = data["engines"][b].get(obj)
            if r is None:
                continue
            f = np.array(r["forces"])
            on = np.array([min(p) >= CONTACT_FORCE_N for p in r["pad_forces"]])
            g_c = r["contact_gap_mm"]
            (line,) = left.plot(f[on], g_c - 1e3 * np.array(r["gaps"])[on], "o-", ms=2, label=b)
            w = np.array(r["per_step_mm"]["image"])
            right.loglog(f[on], w[on], "o-", ms=2, color=line.get_color(), label=f"{b}: image")
        left.set_title(f"{obj}: compression from first contact", fontsize=9)
        right.set_title(f"{obj}: contact width on the pad's centre line", fontsize=9)
        left.set_ylabel("gap(0.2 N) - gap(F) (mm)")
        right.set_ylabel("width (mm)")
        for ax in (left, right):
            ax.set_xlabel("pad force (N)")
            ax.grid(alpha=0.3, which="both")
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.fidelity.engines", description=__doc__.split("\n\n")[0]
    )
    valid = available_backends()
    parser.add_argument("--backends", nargs="+", default=valid, help=f"of {', '.join(valid)}")
    parser.add_argument("--objects", nargs="+", default=["box", "cylinder"])
    parser.add_argument("--forces", nargs="+", type=float, default=list(DEFAULT_FORCES_N))
    parser.add_argument("--speed", type=float, default=0.002, help="closing speed per jaw (m/s)")
    parser.add_argument("--image-size", type=int, default=IMAGE_SIZE_PX, help="tactile rows S")
    parser.add_argument("--max-time", type=float, default=30.0, help="squeeze time limit (s)")
    parser.add_argument("--out", default=str(REPO_ROOT / "benchmarks" / "results" / "fidelity"))
    parser.add_argument("--reference", default=None, help="default: <out>/fidelity.json")
    parser.add_argument(
        "--tet-surface",
        action="store_true",
        help="pads render the tetrahedral mesh's boundary (sensing_resolution_m=None) instead "
        "of the object's sensing surface; writes engines_tet.*",
    )
    parser.add_argument(
        "--mesh-resolution",
        type=float,
        default=None,
        help="simulate every object at this ObjectSpec.mesh_resolution_m (m) instead of its "
        "catalogue one (a finer mesh: the accuracy/cost trade-off); writes engines[_tet]_h<mm>.*",
    )
    parser.add_argument(
        "--contact-resolution",
        type=float,
        default=None,
        help="grade every object's mesh: ObjectSpec.contact_resolution_m (m) under the pads, "
        "growing to its mesh resolution away from them; writes engines[...]_graded<mm>.*",
    )
    parser.add_argument(
        "--touch-tolerance",
        type=float,
        default=None,
        help="widths: within this distance (m) of the line's nearest point / the pad plane; "
        "default the FEM's 0.3 mm (its contact width is computed at that one); a small one "
        "(2e-5) reads the engine's true contact, to set beside the FEM's active-set width; "
        "writes engines[...]_tol<mm>.*",
    )
    parser.add_argument(
        "--gel-model",
        choices=GEL_MODELS,
        default="proximity",
        help="the gel_depth sensor's model (default proximity, the geometric image this "
        "benchmark's tolerance widths are defined on, not the library's default); "
        "'indentation' (the env's default tactile image) widths are the indented patch (no "
        "tolerance) and write engines[...]_indentation.*",
    )
    parser.add_argument(
        "--stiffness",
        choices=OBJECT_STIFFNESS,
        default="reference",
        help="SimulationSpec.stiffness: the engines' modulus factors fitted against the FEM "
        "('reference'), or their own mapping ('engine', what the benchmark's results used; "
        "writes engines[...]_engine_stiffness.*)",
    )
    args = parser.parse_args(argv)
    if args.touch_tolerance is not None and not (
        math.isfinite(args.touch_tolerance) and 0 < args.touch_tolerance < 0.003
    ):
        parser.error(
            f"--touch-tolerance must be in (0, 0.003) m (the gel depth), got {args.touch_tolerance}"
        )
    for b in args.backends:
        if b not in valid:
            parser.error(f"--backends: unknown backend {b!r}; valid: {', '.join(valid)}")
    if not all(math.isfinite(f) and f > 0 for f in args.forces):
        parser.error(f"--forces must be finite and > 0 N, got {args.forces}")
    for name, value in (("--speed", args.speed), ("--max-time", args.max_time)):
        if not (math.isfinite(value) and value > 0):
            parser.error(f"{name} must be finite and > 0, got {value}")
    forces = sorted(set(args.forces))
    specs: dict[str, ObjectSpec] = {}
    for obj in args.objects:
        try:
            spec = get_object(obj)
            if args.mesh_resolution is not None:
                spec = replace(spec, mesh_resolution_m=args.mesh_resolution)
            if args.contact_resolution is not None:
                spec = replace(spec, contact_resolution_m=args.contact_resolution)
        except ValueError as err:
            parser.error(f"--objects / --mesh-resolution / --contact-resolution: {err}")
        specs[obj] = spec
    try:
        GelDepthSpec(image_size_px=args.image_size)
    except ValueError as err:
        parser.error(f"--image-size: {err}")
    try:
        path = Path(args.reference or Path(args.out) / "fidelity.json")
        reference = load_reference(path, args.objects, forces)
    except ValueError as err:
        parser.error(str(err))

    t0 = time.perf_counter()
    engines: dict[str, dict[str, Any]] = {}
    for b in args.backends:
        for obj in args.objects:
            print(f"[engines] {b} / {obj} ...", flush=True)
            spec = specs[obj]
            run = measure(
                b,
                spec,
                forces,
                args.speed,
                args.image_size,
                args.max_time,
                args.tet_surface,
                args.touch_tolerance,
                args.gel_model,
                args.stiffness,
            )
            run["mesh_resolution_m"] = spec.mesh_resolution_m
            run["contact_resolution_m"] = spec.contact_resolution_m
            engines.setdefault(b, {})[obj] = run | compare(reference[obj], run, forces)
    tol_m = default_touch_tolerance_m() if args.touch_tolerance is None else args.touch_tolerance
    tol_mm = 1e3 * tol_m
    data = {
        "backends": args.backends,
        "objects": args.objects,
        "forces_n": forces,
        "speed_mps": args.speed,
        "image_size_px": args.image_size,
        "rendered_surface": "tetrahedral boundary" if args.tet_surface else "sensing surface",
        "mesh_resolution_m": args.mesh_resolution,
        "contact_resolution_m": args.contact_resolution,
        "gel_model": args.gel_model,
        "stiffness": args.stiffness,
        "pixel_mm": 1e3 * get_robot(ROBOT).gripper.pad_size_m[0] / (args.image_size // 2),
        "touch_tolerance_mm": tol_mm,
        "contact_force_n": CONTACT_FORCE_N,
        "reference_file": str(path),
        "reference": reference,
        "engines": engines,
        "wall_s": time.perf_counter() - t0,
    }
    table = report(data)
    print(table)
    name = "engines_tet" if args.tet_surface else "engines"
    if args.mesh_resolution is not None:
        name += f"_h{1e3 * args.mesh_resolution:g}mm"
    if args.contact_resolution is not None:
        name += f"_graded{1e3 * args.contact_resolution:g}mm"
    if args.touch_tolerance is not None:
        name += f"_tol{1e3 * args.touch_tolerance:g}mm"
    if args.gel_model != "proximity":
        name += f"_{args.gel_model}"
    if args.stiffness != "reference":
        name += f"_{args.stiffness}_stiffness"
    out = write_outputs(args.out, name, data, table)
    curves = {o: json.loads(path.read_text())["results"][o]["curve"] for o in args.objects}
    plot(data, curves, out / f"{name}.png")
    print(f"[engines] wrote {out / name}.json, {name}.md, {name}.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

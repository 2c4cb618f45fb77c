"""Reference squeeze curves and their mesh convergence: ``python -m benchmarks.fidelity``.

For each object (catalogue box and cylinder by default) under the gripper's two pads: pad
force against compression (rest width minus pad gap) and against contact width, at the given
forces, from the FEM reference at ``--level``; the convergence table over
``--convergence-levels`` (compression at ``--convergence-forces``, change to the next level,
and a first-order extrapolation from the two finest levels, as each level halves the smallest
elements and the error there is about proportional to them); and the force at which the
nominal strain (compression / rest width) reaches 5 %. Writes fidelity.json, fidelity.md and
fidelity.png into ``--out``.

Usage (from the repository root)::

    python -m benchmarks.fidelity --out benchmarks/results/fidelity
    python -m benchmarks.fidelity --objects box --level 2 --convergence-levels 0 1 2
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

from benchmarks.common import markdown_table, write_outputs

from .contact import TANGENTIAL_MODES
from .reference import (
    default_touch_tolerance_m,
    interpolate_curve,
    sink_force_n,
    squeeze_curve,
    strain_force_n,
)

DEFAULT_FORCES_N = (0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 10.0, 15.0, 20.0)
REPO_ROOT = Path(__file__).resolve().parents[2]


def convergence_rows(
    curves: dict[int, dict[str, Any]], forces_n: list[float]
) -> tuple[list[list[Any]], dict[str, Any]]:
    """Table rows (level, nodes, DOFs, compression at each force, largest relative change to
    the next level) and the first-order extrapolation from the two finest levels."""
    levels = sorted(curves)
    comp = {lv: interpolate_curve(curves[lv], forces_n)["compression_mm"] for lv in levels}
    rows = []
    changes = {}
    for i, lv in enumerate(levels):
        change = math.nan
        if i + 1 < len(levels):
            nxt = comp[levels[i + 1]]
            change = max(abs(b - a) / b for a, b in zip(comp[lv], nxt, strict=True))
            changes[lv] = change
        c = curves[lv]
        cells = [f"{v:.4f}" for v in comp[lv]]
        pct = f"{100 * change:.2f}" if math.isfinite(change) else ""
        rows.append([lv, c["nodes"], c["dofs"], *cells, pct, f"{c['seconds']:.1f}"])
    extrapolated = None
    if len(levels) >= 2:
        fine, coarse = comp[levels[-1]], comp[levels[-2]]
        extrapolated = [2 * f - c for f, c in zip(fine, coarse, strict=True)]
        rows.append(["extrapolated", "", "", *(f"{v:.4f}" for v in extrapolated), "", ""])
    return rows, {
        "levels": levels,
        "compression_mm": {str(lv): comp[lv] for lv in levels},
        "max_change_to_next_level": {str(k): v for k, v in changes.items()},
        "extrapolated_compression_mm": extrapolated,
    }


def _plot(results: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for name, res in results.items():
        pts = res["curve"]["points"]
        f = [0.0] + [p["force_n"] for p in pts]
        (line,) = left.plot(
            [0.0] + [1e3 * p["compression_m"] for p in pts], f, "o-", ms=3, label=name
        )
        for key, style, what in (
            ("touch_width_m", "o-", "within tolerance"),
            ("active_width_m", "s--", "active set"),
        ):
            widths_mm = [1e3 * p[key] for p in pts]
            right.plot(
                widths_mm, f[1:], style, ms=3, color=line.get_color(), label=f"{name}: {what}"
            )
    left.set_xlabel("compression: rest width - pad gap (mm)")
    left.set_ylabel("pad force (N)")
    right.set_xlabel("contact width across the pad at its centre line (mm)")
    for ax in (left, right):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("FEM reference: linear elastic, rigid pads", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--objects", nargs="+", default=["box", "cylinder"])
    parser.add_argument("--forces", nargs="+", type=float, default=list(DEFAULT_FORCES_N))
    parser.add_argument(
        "--level", type=int, default=2, help="mesh level of the reference curves (the finest)"
    )
    parser.add_argument(
        "--level-for",
        nargs="*",
        default=[],
        metavar="OBJECT=LEVEL",
        help="another --level for some objects, e.g. box=3 (a box's squeeze is linear: cheap)",
    )
    parser.add_argument(
        "--convergence-levels", nargs="*", type=int, default=None, help="default: 0 .. --level"
    )
    parser.add_argument(
        "--convergence-forces", nargs="+", type=float, default=[2.0, 5.0, 10.0, 20.0]
    )
    parser.add_argument("--tangential", choices=TANGENTIAL_MODES, default="stick")
    parser.add_argument(
        "--frictionless-too", action="store_true", help="add the frictionless curves at --level"
    )
    parser.add_argument(
        "--touch-tolerance-mm", type=float, default=None, help="default: 0.1 x gel depth"
    )
    parser.add_argument("--out", default=str(REPO_ROOT / "benchmarks" / "results" / "fidelity"))
    args = parser.parse_args(argv)
    finest = {name: args.level for name in args.objects}
    for item in args.level_for:
        name, _, value = item.partition("=")
        if name not in finest or not value.isdigit():
            parser.error(f"--level-for takes OBJECT=LEVEL for one of {args.objects}, got {item!r}")
        finest[name] = int(value)
    tol = None if args.touch_tolerance_mm is None else 1e-3 * args.touch_tolerance_mm
    needed = sorted({*args.forces, *args.convergence_forces})
    t_wall, t_cpu = time.perf_counter(), time.process_time()

    results: dict[str, Any] = {}
    convergence: dict[str, Any] = {}
    tables = []
    for name in args.objects:
        curves: dict[int, dict[str, Any]] = {}
        levels = args.convergence_levels
        levels = sorted({*(range(finest[name] + 1) if levels is None else levels), finest[name]})
        path = None
        for lv in levels:
            print(f"[fidelity] {name}: level {lv} ...", flush=True)
            # Every level walks the coarsest one's approach steps ("stick" depends on them).
            curves[lv] = squeeze_curve(name, lv, needed, args.tangential, tol, compressions_m=path)
            path = path or [p["compression_m"] for p in curves[lv]["points"]]
            done = curves[lv]
            print(f"[fidelity] {name}: {done['dofs']} DOFs, {done['seconds']:.1f} s", flush=True)
        ref = curves[finest[name]]
        res = interpolate_curve(ref, args.forces)
        res.update(
            level=finest[name],
            tangential=args.tangential,
            force_at_5pct_strain_n=strain_force_n(ref),
            force_at_pad_sunk_n=sink_force_n(ref),
            rest_width_mm=1e3 * ref["rest_width_m"],
            curve=ref,
        )
        if args.frictionless_too and args.tangential != "frictionless":
            slip = squeeze_curve(
                name, finest[name], needed, "frictionless", tol, compressions_m=path
            )
            res["frictionless"] = interpolate_curve(slip, args.forces) | {
                "force_at_5pct_strain_n": strain_force_n(slip),
                "curve": slip,
            }
        results[name] = res
        rows, conv = convergence_rows(curves, args.convergence_forces)
        convergence[name] = conv | {"curves": {str(k): v for k, v in curves.items()}}
        headers = ["level", "nodes", "DOFs"] + [
            f"compr. @ {f:g} N (mm)" for f in args.convergence_forces
        ]
        headers += ["max change to next (%)", "seconds"]
        tables.append(
            f"### Mesh convergence: {name} ({ref['symmetry']} symmetric), {args.tangential}\n\n"
            + markdown_table(headers, rows)
        )
        keys = ["force_n", "compression_mm", "touch_width_mm", "active_width_mm"]
        keys.append("beside_pad_past_plane_mm")
        curve_rows = [
            [f"{f:g}", f"{c:.3f}", f"{w:.2f}", f"{a:.2f}", f"{b:.2f}"]
            for f, c, w, a, b in zip(*(res[k] for k in keys), strict=True)
        ]
        headers = ["force (N)", "compression (mm)", "contact width (mm)"]
        headers += ["active-set width (mm)", "face beside pad past pad plane (mm)"]
        text = markdown_table(headers, curve_rows)
        strain_mm = 0.05 * res["rest_width_mm"]
        thickness_mm = 1e3 * ref["pad_thickness_m"]
        extra = (
            f"\n\nNominal strain 5 % ({strain_mm:.2f} mm) at {res['force_at_5pct_strain_n']:.2f} N."
            f" The pads sink their thickness ({thickness_mm:.1f} mm) into the object at "
            f"{res['force_at_pad_sunk_n']:.1f} N: above that the fingers behind them would "
            "touch too (not modelled)."
        )
        if "frictionless" in res:
            fr = res["frictionless"]
            extra += (
                f" Frictionless: compression at {args.forces[-1]:g} N "
                f"{fr['compression_mm'][-1]:.3f} mm, 5 % strain at "
                f"{fr['force_at_5pct_strain_n']:.2f} N."
            )
        tables.append(
            f"### Reference curve: {name}, level {finest[name]}, {args.tangential}\n\n{text}{extra}"
        )
    wall, cpu = time.perf_counter() - t_wall, time.process_time() - t_cpu
    tol_mm = 1e3 * (tol if tol is not None else default_touch_tolerance_m())
    note = (
        "Linear elastic small strain, rigid flat pads, gravity and floor left out; contact "
        f"width: surface within {tol_mm:.2f} mm of the pad plane along the pad's centre line. "
        f"Run time {wall:.0f} s wall, {cpu:.0f} s CPU."
    )
    table = "\n\n".join(tables) + "\n\n" + note
    print(table)
    data = {
        "objects": args.objects,
        "forces_n": args.forces,
        "tangential": args.tangential,
        "levels": finest,
        "results": results,
        "convergence": convergence,
        "wall_s": wall,
        "cpu_s": cpu,
    }
    out = write_outputs(args.out, "fidelity", data, table)
    _plot(results, out / "fidelity.png")
    print(f"[fidelity] wrote {out / 'fidelity.json'}, fidelity.md, fidelity.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Reference squeeze curves of an object between the gripper's two pads, from the FEM solve.

Set-up (read from the catalogue and the robot's URDF): the object at rest, its centre line on
the TCP's, the two rigid pads (the URDF's pad boxes: 20 mm across, 40 mm long, long side
vertical) centred at the env's grasp height (:func:`benchmarks.compliance.grasp_height_m`), both
closing along x by the same amount. Gravity, the floor and the fingers behind the pads are left
out: the object floats between the pads (the floor is 40 mm below the pads for the base
objects, and the load is self-balanced). Material: the object's Young's modulus and Poisson
ratio, small strain. Tangential: ``"stick"`` (the catalogue friction is 1.0 against the pads)
or ``"frictionless"``.

Outputs per approach: compression (rest width minus pad gap, m), pad force (N, one pad), the
contact width of :func:`contact_width_m` on the deformed surface along the pad's centre line,
and the width of the active contact set along that line (its edge taken midway between the
outermost touching node and the next, with that spacing as its resolution). Also how far the
contact face beside the pad bulges past the pad plane (the model has nothing there; the real
pad is 3 mm thick, with the finger behind it).
:func:`reference_curves` interpolates these at given forces (monotone cubic in force).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import PchipInterpolator

from tactile_core import get_object, get_robot
from tactile_core.scene.placement import GraspLimits
from tactile_core.scene.urdf import pad_geometry
from tactile_core.specs import ObjectSpec, RobotSpec, TactileSensorSpec

from .contact import (
    SLIDING,
    ContactModel,
    RigidPad,
    Tangential,
    build_contact_model,
    solve_contact,
)
from .meshes import ReferenceMesh, box_mesh, cylinder_mesh

TOUCH_TOLERANCE_FRACTION = 0.1
"""Contact width counts surface within this fraction of the gel depth of the pad plane."""
ROBOT = "floating_2f85"
STRAIN_REPORTED = 0.05
"""Nominal strain (compression / rest width) whose force the reference reports."""


def default_touch_tolerance_m() -> float:
    """0.1 x the default tactile sensor's gel depth (m): 0.3 mm."""
    return TOUCH_TOLERANCE_FRACTION * TactileSensorSpec().gel_depth_m


def contact_width_m(
    positions_m: ArrayLike,
    gaps_m: ArrayLike,
    touch_tolerance_m: float | None = None,
    limits_m: tuple[float, float] | None = None,
) -> float:
    """Contact width (m): the extent of where a surface lies within ``touch_tolerance_m`` of
    the pad plane, along one line across the pad.

    ``positions_m`` (sorted or not) are points on that line and ``gaps_m`` the distance from
    the pad plane to the surface there (m, <= 0 pressed onto or into the pad). The profile is
    linear between samples, and constant beyond the outer samples up to ``limits_m`` (the pad
    edges; default: the outer samples). Width = last minus first point within tolerance, so a
    gap in the middle still counts; 0 if no point is within tolerance. The same function
    serves the FEM's deformed surface and an engine's tactile image (see
    :func:`tactile_profile`). Default tolerance: :func:`default_touch_tolerance_m`.
    """
    s = np.asarray(positions_m, dtype=np.float64).reshape(-1)
    g = np.asarray(gaps_m, dtype=np.float64).reshape(-1)
    if s.shape != g.shape or len(s) == 0:
        raise ValueError(
            f"positions_m and gaps_m must be equal-length, non-empty: {s.shape}, {g.shape}"
        )
    if not (np.isfinite(s).all() and np.isfinite(g).all()):
        raise ValueError("positions_m and gaps_m must be finite")
    tol = default_touch_tolerance_m() if touch_tolerance_m is None else float(touch_tolerance_m)
    if not tol >= 0:
        raise ValueError(f"touch_tolerance_m must be >= 0, got {touch_tolerance_m!r}")
    order = np.argsort(s, kind="stable")
    s, g = s[order], g[order]
    lo, hi = (s[0], s[-1]) if limits_m is None else (float(limits_m[0]), float(limits_m[1]))
    if not lo <= hi:
        raise ValueError(f"limits_m must be (low, high) with low <= high, got {limits_m!r}")
    inside = (s >= lo) & (s <= hi)
    # Profile on [lo, hi]: the samples inside plus the interpolated values at the limits.
    s_all = np.concatenate([[lo], s[inside], [hi]])
    g_all = np.concatenate([[np.interp(lo, s, g)], g[inside], [np.interp(hi, s, g)]])
    touching = g_all <= tol
    if not touching.any():
        return 0.0
    first, last = np.flatnonzero(touching)[[0, -1]]

    def crossing(i: int, j: int) -> float:  # where the segment i-j meets the tolerance
        if g_all[i] == g_all[j]:
            return float(s_all[j])
        w = (tol - g_all[i]) / (g_all[j] - g_all[i])
        return float(s_all[i] + w * (s_all[j] - s_all[i]))

    start = s_all[first] if first == 0 else crossing(first - 1, first)
    end = s_all[last] if last == len(s_all) - 1 else crossing(last + 1, last)
    return max(0.0, float(end - start))


def tactile_profile(
    image: ArrayLike, spec: TactileSensorSpec | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(positions_m, gaps_m) across the pad width at the pad's centre line, from one pad's
    normalised tactile image (rows along the pad length, columns across its width, as
    :class:`~tactile_core.specs.TactileSensorSpec` lays it out). The gap is
    ``gel_depth_m * (1 - value)``; with an even row count the two middle rows are averaged.
    Pixels reading 0 give the gel depth (the object is at least that far)."""
    spec = TactileSensorSpec() if spec is None else spec
    img = np.asarray(image, dtype=np.float64)
    if img.ndim != 2 or not np.isfinite(img).all():
        raise ValueError(f"image must be a finite 2-D array (rows, cols), got shape {img.shape}")
    rows, cols = img.shape
    centre = img[rows // 2] if rows % 2 else 0.5 * (img[rows // 2 - 1] + img[rows // 2])
    width = spec.pad_size_m[0]
    positions = -width / 2 + (np.arange(cols) + 0.5) * width / cols
    return positions, spec.gel_depth_m * (1.0 - np.clip(centre, 0.0, 1.0))


@dataclass(frozen=True)
class SqueezeSetup:
    """Where the pads meet the object (m): pad half width (along y) and half length (along
    z), and the pad centre's height above the object's bottom."""

    obj: ObjectSpec
    pad_half_size_m: tuple[float, float]
    pad_centre_height_m: float
    pad_thickness_m: float
    """Thickness of the pad box (m): how deep a pad can sink into the object before the
    finger behind it would touch as well (not modelled)."""


def squeeze_setup(obj: ObjectSpec | str, robot: RobotSpec | str = ROBOT) -> SqueezeSetup:
    """The pads' footprint and height on ``obj`` (a spec or catalogue name) for ``robot``."""
    spec = get_object(obj) if isinstance(obj, str) else obj
    rob = get_robot(robot) if isinstance(robot, str) else robot
    pads = pad_geometry(rob)
    heights = []
    for pad in pads:
        pose = pad.pose_in_tcp
        # The reference needs the pad plane normal to x, its width along y, length along z.
        if abs(abs(pose[0, 2]) - 1) > 1e-6 or abs(abs(pose[1, 0]) - 1) > 1e-6:
            raise ValueError(
                f"robot {rob.name!r}: pad {pad.link!r} is not normal to x with its width along y"
            )
        centre = pose @ np.array([pad.centre_m[0], pad.centre_m[1], pad.surface_z_m, 1.0])
        heights.append(float(centre[2]))
    width, length = pads[0].size_m
    height = GraspLimits.for_robot(rob).grasp_height_m(spec) + heights[0]
    return SqueezeSetup(spec, (width / 2, length / 2), height, pads[0].thickness_m)


def build_reference(
    setup: SqueezeSetup,
    level: int,
    tangential: Tangential = "stick",
    order: int = 2,
    sizes_m: tuple[float, float] | None = None,
) -> tuple[ReferenceMesh, ContactModel, float]:
    """The symmetry-reduced mesh, the contact model with one pad on +x, and the factor from
    the modelled part's pad force to the whole pad's (2 or 4). ``sizes_m`` (smallest,
    largest element size, m) overrides the level's."""
    obj = setup.obj
    sx, sy, sz = obj.resolved_size_m
    z_bottom = -setup.pad_centre_height_m
    if obj.shape == "box":
        ref = box_mesh((sx, sy, sz), z_bottom, setup.pad_half_size_m, level, order, sizes_m)
    elif obj.shape == "cylinder":
        if abs(sx - sy) > 1e-9:
            raise ValueError(f"object {obj.name!r}: the reference meshes round cylinders only")
        ref = cylinder_mesh(sx / 2, sz, z_bottom, setup.pad_half_size_m, level, order, sizes_m)
    else:
        raise ValueError(
            f"object {obj.name!r}: shape {obj.shape!r}; the reference has box and cylinder"
        )
    x = ref.mesh.nodes_m
    on = lambda axis: np.flatnonzero(np.abs(x[:, axis]) < 1e-12)  # noqa: E731
    fixed = [3 * on(0), 3 * on(1) + 1]
    if ref.symmetry_z:
        fixed.append(3 * on(2) + 2)
    elif tangential == "frictionless":
        # Nothing else holds the body vertically: pin one axis node (its reaction is zero,
        # as frictionless pads push only along x).
        axis = np.flatnonzero((np.abs(x[:, :2]) < 1e-12).all(axis=1))
        fixed.append(np.array([3 * axis[np.argmin(np.abs(x[axis, 2]))] + 2]))
    pad = RigidPad(1, ref.surface_x_m, (0.0, 0.0), setup.pad_half_size_m)
    material = obj.material
    model = build_contact_model(
        ref.mesh,
        material.youngs_modulus_pa,
        material.poisson_ratio,
        [pad],
        ref.contact_nodes,
        np.concatenate(fixed),
    )
    return ref, model, 4.0 if ref.symmetry_z else 2.0


def _centre_line(ref: ReferenceMesh) -> NDArray[np.int64]:
    """Contact-face nodes on the pad's centre line (z = 0), sorted by y."""
    x = ref.mesh.nodes_m
    line = ref.contact_nodes[np.abs(x[ref.contact_nodes, 2]) < 1e-12]
    return line[np.argsort(x[line, 1])]


def _active_width(
    y_m: NDArray[np.float64], touching: NDArray[np.bool_], half_width_m: float
) -> tuple[float, float]:
    """Width of the active set along the centre line (m; nodes at y >= 0, sorted): twice the
    midpoint between the outermost touching node and the next one out (the edge lies between
    them), or twice the pad's half width when the contact reaches the pad edge; and the node
    spacing there (the width's resolution, m)."""
    if not touching.any():
        return 0.0, float(y_m[1] - y_m[0]) if len(y_m) > 1 else 0.0
    last = int(np.flatnonzero(touching)[-1])
    if last + 1 >= len(y_m) or y_m[last] >= half_width_m - 1e-12:
        return 2.0 * min(float(y_m[last]), half_width_m), 0.0
    return float(y_m[last] + y_m[last + 1]), float(y_m[last + 1] - y_m[last])


def squeeze_curve(
    obj: ObjectSpec | str,
    level: int,
    forces_n: ArrayLike,
    tangential: Tangential = "stick",
    touch_tolerance_m: float | None = None,
    robot: RobotSpec | str = ROBOT,
    sizes_m: tuple[float, float] | None = None,
    compressions_m: ArrayLike | None = None,
) -> dict[str, Any]:
    """Solve at approaches chosen to land near each of ``forces_n`` (N) and a little beyond
    the largest; return per approach: compression_m, force_n, touch_width_m, active_width_m,
    and the mesh size and timing (``sizes_m``: see :func:`build_reference`).

    ``compressions_m`` (increasing, m) are solved first, then more approaches as needed:
    giving every mesh level the same path makes the ``"stick"`` results (which depend a
    little on the steps) differ by the mesh only."""
    targets = np.sort(np.asarray(forces_n, dtype=np.float64))
    if len(targets) == 0 or not (targets > 0).all() or not np.isfinite(targets).all():
        raise ValueError(f"forces_n must be finite and > 0, got {forces_n!r}")
    t0 = time.perf_counter()
    setup = squeeze_setup(obj, robot)
    ref, model, factor = build_reference(setup, level, tangential, sizes_m=sizes_m)
    line = _centre_line(ref)
    x = ref.mesh.nodes_m
    a = setup.pad_half_size_m[0]
    cand = model.candidates[0]
    # The contact face beside the pad (beyond its edges): nothing there stops it in the
    # model, so how far it bulges past the pad plane is reported (the pad is 3 mm thick).
    beside = np.setdiff1d(ref.contact_nodes, cand)
    points: list[dict[str, float]] = []
    state = None

    def solve(d: float) -> None:
        nonlocal state
        sol = solve_contact(model, d, tangential, state)
        state = sol.state
        u = sol.displacement_m
        touching = np.isin(line, cand[sol.active[0]])
        width, resolution = _active_width(x[line, 1], touching, a)
        pos = x[line, 1] + u[line, 1]
        gap = (ref.surface_x_m - d) - (x[line, 0] + u[line, 0])
        touch = contact_width_m(
            np.concatenate([-pos, pos]), np.concatenate([gap, gap]), touch_tolerance_m, (-a, a)
        )
        points.append(
            {
                "compression_m": 2.0 * d,
                "force_n": factor * sol.pad_forces_n[0],
                "touch_width_m": touch,
                "active_width_m": width,
                "active_width_resolution_m": resolution,
                "iterations": sol.iterations,
                "sliding_nodes": int((sol.state.modes[0] == SLIDING).sum()),
                "beside_pad_past_plane_m": float(
                    (x[beside, 0] + u[beside, 0] - (ref.surface_x_m - d)).max()
                )
                if len(beside)
                else math.nan,
            }
        )

    # First approach: a small fraction of the width; then each step aims at the next target
    # force with the local power law F ~ d^m of the last two points (m = 1.5 before there
    # are two; at least linear: the contact only spreads), at most tripling the approach.
    given = [] if compressions_m is None else np.asarray(compressions_m, dtype=np.float64).tolist()
    if given and (min(given) <= 0 or (np.diff(given) <= 0).any()):
        raise ValueError("compressions_m must be positive and increasing")
    for c in given or [0.004 * setup.obj.rest_width_m]:
        solve(0.5 * c)
    for target in [*targets.tolist(), 1.1 * targets[-1]]:
        for _ in range(60):
            last = points[-1]
            if last["force_n"] >= target * (1 - 1e-6):
                break
            exponent = 1.5
            if len(points) > 1 and points[-2]["force_n"] > 0:
                prev = points[-2]
                exponent = math.log(last["force_n"] / prev["force_n"]) / math.log(
                    last["compression_m"] / prev["compression_m"]
                )
                exponent = min(max(exponent, 1.0), 3.0)
            # Aim 2 % past the target, so that a step lands on its far side.
            ratio = min((1.02 * target / max(last["force_n"], 1e-12)) ** (1 / exponent), 3.0)
            solve(0.5 * last["compression_m"] * ratio)
        else:
            raise RuntimeError(f"{setup.obj.name}: approach never reached {target:g} N")
    # Far enough for the strain_force_n of STRAIN_REPORTED as well.
    while points[-1]["compression_m"] < 1.02 * STRAIN_REPORTED * setup.obj.rest_width_m:
        solve(0.5 * 1.25 * points[-1]["compression_m"])
    return {
        "object": setup.obj.name,
        "level": level,
        "tangential": tangential,
        "nodes": len(x),
        "dofs": ref.mesh.n_dofs,
        "symmetry": "x, y, z" if ref.symmetry_z else "x, y",
        "pad_half_size_m": list(setup.pad_half_size_m),
        "pad_centre_height_m": setup.pad_centre_height_m,
        "pad_thickness_m": setup.pad_thickness_m,
        "rest_width_m": setup.obj.rest_width_m,
        "points": points,
        "seconds": time.perf_counter() - t0,
    }


def interpolate_curve(curve: dict[str, Any], forces_n: ArrayLike) -> dict[str, Any]:
    """Compression, touch width and active width (mm) at ``forces_n`` (N), interpolated
    (monotone cubic in force) from :func:`squeeze_curve`'s points with (0 N, 0 mm) added."""
    pts = curve["points"]
    f = np.array([0.0] + [p["force_n"] for p in pts])
    keep = np.concatenate([[True], np.diff(f) > 0])  # strictly increasing force
    forces = np.asarray(forces_n, dtype=np.float64)
    if forces.max() > f.max() * (1 + 1e-9):
        raise ValueError(f"forces_n go beyond the solved range (max {f.max():.3g} N)")
    out: dict[str, Any] = {"force_n": forces.tolist()}
    for key, name in (
        ("compression_m", "compression_mm"),
        ("touch_width_m", "touch_width_mm"),
        ("active_width_m", "active_width_mm"),
        ("beside_pad_past_plane_m", "beside_pad_past_plane_mm"),
    ):
        first = 0.0 if key == "compression_m" else pts[0][key]
        v = np.array([first] + [p[key] for p in pts])
        out[name] = (1e3 * PchipInterpolator(f[keep], v[keep])(forces)).tolist()
    return out


def sink_force_n(curve: dict[str, Any]) -> float:
    """Force (N) at which the face beside the pad stands the pad's thickness past the pad
    plane (the pad has sunk that deep: the finger behind it would touch), interpolated; NaN
    if the solved curve stops short of it."""
    pts = curve["points"]
    past = np.array([0.0] + [p["beside_pad_past_plane_m"] for p in pts])
    f = np.array([0.0] + [p["force_n"] for p in pts])
    depth = curve["pad_thickness_m"]
    if not np.isfinite(past).all() or not past.max() >= depth or (np.diff(past) <= 0).any():
        return math.nan
    return float(PchipInterpolator(past, f)(depth))


def strain_force_n(curve: dict[str, Any], strain: float = STRAIN_REPORTED) -> float:
    """Force (N) at which compression / rest width reaches ``strain``, interpolated; NaN if
    the solved curve stops short of it."""
    pts = curve["points"]
    e = np.array([0.0] + [p["compression_m"] for p in pts]) / curve["rest_width_m"]
    f = np.array([0.0] + [p["force_n"] for p in pts])
    if strain > e.max():
        return math.nan
    return float(PchipInterpolator(e, f)(strain))


def reference_curves(
    object_name: str,
    forces_n: ArrayLike = (0.5, 1, 2, 3, 5, 8, 10, 15, 20),
    level: int = 2,
    tangential: Tangential = "stick",
) -> dict[str, Any]:
    """The reference for ``object_name`` at ``forces_n`` (N): compression, touch width and
    active-set width (mm) per force, the 5 % strain force (N), and the raw solved points."""
    curve = squeeze_curve(object_name, level, forces_n, tangential)
    out = interpolate_curve(curve, forces_n)
    out.update(
        object=object_name,
        level=level,
        tangential=tangential,
        force_at_5pct_strain_n=strain_force_n(curve),
        curve=curve,
    )
    return out

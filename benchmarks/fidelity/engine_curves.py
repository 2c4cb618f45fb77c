"""The engines' squeeze read the way the FEM reference is, for :mod:`.engines`.

:func:`measure` runs :func:`benchmarks.compliance.squeeze_curve` with a gel-depth sensor bound
to the loaded scene (as the env binds it) and reads, per requested mean pad force, the
compression from first contact and the contact widths on the pads' centre line;
:func:`load_reference` reads the reference (fidelity.json) at the same forces, and
:func:`compare` gives the ratios and log-log slopes.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from benchmarks.compliance import contact_gap, gap_at_force, squeeze_curve
from tactile_core import get_object, get_robot
from tactile_core.envs.observation import scene_geometry
from tactile_core.meshing import object_mesh
from tactile_core.physics.backend import BackendState, PhysicsBackend
from tactile_core.scene.urdf import robot_link_names, robot_visuals
from tactile_core.sensors.base import SceneGeometry, SensorContext, build_sensors
from tactile_core.sensors.gel_depth import GelDepthSensor, GelDepthSpec
from tactile_core.specs import ObjectSpec, ObjectStiffness, TactileSensorSpec

from .reference import ROBOT, contact_width_m, default_touch_tolerance_m, interpolate_curve
from .reference import tactile_profile as centre_line

CONTACT_FORCE_N = 0.2
"""Force on each pad that counts as first contact (as in benchmarks/compliance.py)."""
SLOPE_RANGE_N = (1.0, 8.0)
IMAGE_SIZE_PX = 128
"""Tactile image rows: each pad 128 x 64, 64 columns over the 20 mm pad width (0.31 mm/px)."""


def line_widths_m(image: ArrayLike, spec: TactileSensorSpec, tolerance_m: float) -> dict:
    """One pad's image (rows, cols): ``image`` width (within ``tolerance_m`` of the centre
    line's smallest gap; 0 if the line shows nothing), ``raw`` width (within it of the pad
    plane) and that smallest gap (``standoff``; the gel depth if nothing shows), all m."""
    pos, gap = centre_line(image, spec)
    limits = (-spec.pad_size_m[0] / 2, spec.pad_size_m[0] / 2)
    standoff = float(gap.min())
    seen = standoff < spec.gel_depth_m  # else every pixel reads 0: no patch at all
    image_w = contact_width_m(pos, gap - standoff, tolerance_m, limits) if seen else 0.0
    raw = contact_width_m(pos, gap, tolerance_m, limits)
    return {"image": image_w, "raw": raw, "standoff": standoff}


def indentation_widths_m(image: ArrayLike, spec: TactileSensorSpec) -> dict:
    """One pad's ``"indentation"`` image (rows, cols): the width of the indented patch on the
    centre line (m; pixels reading > 0, first to last, to the pixel), for ``image`` and
    ``raw`` alike (no standoff enters it: ``standoff`` is NaN)."""
    img = np.asarray(image, dtype=np.float64)
    rows, cols = img.shape
    centre = img[rows // 2] if rows % 2 else np.maximum(img[rows // 2 - 1], img[rows // 2])
    on = np.flatnonzero(centre > 0)
    width = 0.0 if len(on) == 0 else float(on[-1] - on[0] + 1) * spec.pad_size_m[0] / cols
    return {"image": width, "raw": width, "standoff": math.nan}


def centre_line_width_m(
    vertices: ArrayLike, faces: ArrayLike, start: ArrayLike, end: ArrayLike
) -> float:
    """How far apart (m) the first and last crossings of the line through ``start`` and
    ``end`` with the triangle surface (``vertices``, ``faces``) lie: the object's thickness
    along the pads' centre line. NaN if the line misses the surface."""
    v = np.asarray(vertices, dtype=np.float64)
    tri = v[np.asarray(faces, dtype=np.int64)]
    origin = np.asarray(start, dtype=np.float64)
    axis = np.asarray(end, dtype=np.float64) - origin
    axis /= np.linalg.norm(axis)
    # Moller-Trumbore on every triangle at once, for the infinite line (t of either sign).
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    h = np.cross(axis, e2)
    det = np.einsum("ij,ij->i", e1, h)
    ok = np.abs(det) > 1e-18
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = origin - tri[:, 0]
    u = inv * np.einsum("ij,ij->i", s, h)
    q = np.cross(s, e1)
    w = inv * (q @ axis)
    hit = ok & (u >= 0) & (w >= 0) & (u + w <= 1)
    if not hit.any():
        return math.nan
    t = inv[hit] * np.einsum("ij,ij->i", e2[hit], q[hit])
    return float(t.max() - t.min())


def object_width_m(geometry: SceneGeometry, state: BackendState) -> float:
    """The object's thickness (m) between the pads, along the line joining the two pad frames'
    origins, on the surface the sensors render for ``state``."""
    vertices, faces = geometry.object_surface(state)
    pads = state.pad_poses[:, :3, 3]
    return centre_line_width_m(vertices, faces, pads[0], pads[1])


def tactile_observer(
    obj: str | ObjectSpec,
    image_size_px: int,
    tolerance_m: float,
    tet_surface: bool = False,
    gel_model: str = "proximity",
) -> Callable[[PhysicsBackend], Callable[[BackendState], dict]]:
    """An ``observer`` for :func:`benchmarks.compliance.squeeze_curve`: binds a gel-depth
    sensor to the loaded scene as the env does, then gives both pads' widths per state. The
    pads see the object's sensing surface, or with ``tet_surface`` the tetrahedral mesh's
    boundary (``sensing_resolution_m=None``; the physics is the same either way)."""
    robot = get_robot(ROBOT)
    if isinstance(obj, str):
        obj = get_object(obj)
    if tet_surface:
        obj = replace(obj, sensing_resolution_m=None)
    context = SensorContext(image_size_px, robot=robot, link_names=robot_link_names(robot))
    gel = GelDepthSpec(image_size_px=image_size_px, gel_model=gel_model)  # type: ignore[arg-type]
    (sensor,) = build_sensors([gel], context)
    assert isinstance(sensor, GelDepthSensor)
    spec = sensor.pad_sensor.spec
    half = image_size_px // 2

    def read(image: NDArray) -> dict:
        if gel_model == "indentation":
            out = indentation_widths_m(image, spec)
        else:
            out = line_widths_m(image, spec, tolerance_m)
        mean = float(np.mean(image))
        # Spread of the pad image (std / mean): 0 for a uniform one (a flat face).
        out |= {"mean_value": mean, "spread": float(np.std(image)) / mean if mean > 0 else 0.0}
        return out

    def bind(backend: PhysicsBackend) -> Callable[[BackendState], dict]:
        visuals = robot_visuals(robot)
        geometry = scene_geometry(visuals, object_mesh(obj), obj, backend.link_names(), robot)
        sensor.bind(geometry)

        def observe(state: BackendState) -> dict:
            image = sensor.float_image(state)  # left pad | right pad
            pads = [read(image[:, k : k + half]) for k in (0, half)]
            out: dict[str, Any] = {key: [p[key] for p in pads] for key in pads[0]}
            return out | {"object_width_m": object_width_m(geometry, state)}

        return observe

    return bind


def loglog_slope(
    forces_n: ArrayLike, values: ArrayLike, range_n: tuple[float, float] = SLOPE_RANGE_N
) -> float:
    """Least-squares slope of log(value) against log(force) over the samples with force in
    ``range_n`` (N); NaN with fewer than two, or any of them not finite and > 0."""
    f, v = np.asarray(forces_n, dtype=np.float64), np.asarray(values, dtype=np.float64)
    keep = (f >= range_n[0]) & (f <= range_n[1])
    if keep.sum() < 2 or not (np.isfinite(v[keep]).all() and (v[keep] > 0).all()):
        return math.nan
    return float(np.polyfit(np.log(f[keep]), np.log(v[keep]), 1)[0])


def worst_ratio(forces_n: ArrayLike, ratios: ArrayLike, range_n: tuple[float, float]) -> float:
    """The ratio furthest from 1 (in log) over forces in ``range_n``; NaN if one of them is
    NaN (a force never reached) or none is in range."""
    f, r = np.asarray(forces_n, dtype=np.float64), np.asarray(ratios, dtype=np.float64)
    r = r[(f >= range_n[0]) & (f <= range_n[1])]
    if len(r) == 0 or not (np.isfinite(r).all() and (r > 0).all()):
        return math.nan
    return float(r[np.argmax(np.abs(np.log(r)))])


def from_contact_m(curve: dict[str, Any], forces_n: Sequence[float]) -> tuple[float, list]:
    """The contact gap gap(F_c) (both pads at F_c) and the squeeze from it, gap(F_c) -
    gap(F), at each force (m; NaN where the mean pad force never reached it), from a
    :func:`squeeze_curve`'s ``gaps``, ``forces`` (mean) and ``pad_forces``."""
    g_c = contact_gap(curve["gaps"], curve["forces"], CONTACT_FORCE_N, curve["pad_forces"])
    return g_c, [g_c - gap_at_force(curve["gaps"], curve["forces"], f) for f in forces_n]


def reference_at(curve: dict[str, Any], forces_n: Sequence[float]) -> dict[str, Any]:
    """The FEM reference at ``forces_n``: compression from first contact c(F) - c(F_c) and
    the two widths (mm)."""
    ref = interpolate_curve(curve, [CONTACT_FORCE_N, *forces_n])
    c = ref["compression_mm"]
    return {
        "from_contact_mm": [v - c[0] for v in c[1:]],
        "touch_width_mm": ref["touch_width_mm"][1:],
        "active_width_mm": ref["active_width_mm"][1:],
        "at_contact": {k: ref[k][0] for k in ("touch_width_mm", "active_width_mm")},
    }


def engine_at(curve: dict[str, Any], forces_n: Sequence[float]) -> dict[str, Any]:
    """An engine's squeeze (from :func:`squeeze_curve` with :func:`tactile_observer`) at
    ``forces_n``: compressions and widths (mm; NaN where never reached), the widths at the
    first step on which both pads carry F_c."""
    obs = curve["observations"]
    gaps, forces = curve["gaps"], curve["forces"]
    widths = ("image", "raw", "standoff")
    per_step = {k: [1e3 * float(np.mean(o[k])) for o in obs] for k in widths}
    values = {k: [float(np.mean(o[k])) for o in obs] for k in ("mean_value", "spread")}
    rest_mm = 1e3 * curve["rest_width_m"]
    g_c, squeeze = from_contact_m(curve, forces_n)
    widths_m = [o["object_width_m"] for o in obs]
    w_c, object_squeeze = from_contact_m(curve | {"gaps": widths_m}, forces_n)
    out: dict[str, Any] = {
        "contact_gap_mm": 1e3 * g_c,
        "from_contact_mm": [1e3 * d for d in squeeze],
        "compression_mm": [rest_mm - 1e3 * gap_at_force(gaps, forces, f) for f in forces_n],
        "object_from_contact_mm": [1e3 * d for d in object_squeeze],
        "object_width_at_contact_mm": 1e3 * w_c,
    }
    # gap_at_force reads any per-step series at the force's first crossing.
    for key, name in (("image", "image_width_mm"), ("raw", "raw_width_mm")):
        out[name] = [gap_at_force(per_step[key], forces, f) for f in forces_n]
    out["standoff_mm"] = [gap_at_force(per_step["standoff"], forces, f) for f in forces_n]
    for key, series in values.items():  # pad image mean and spread, mean of the two pads
        out[key] = [gap_at_force(series, forces, f) for f in forces_n]
    both = [i for i, p in enumerate(curve["pad_forces"]) if min(p) >= CONTACT_FORCE_N]
    first = both[0] if both else None
    out["first_contact"] = {
        "step": first,
        "force_n": None if first is None else forces[first],
        "image_width_mm": math.nan if first is None else per_step["image"][first],
        "standoff_mm": math.nan if first is None else per_step["standoff"][first],
    }
    out["max_force_n"] = max(forces) if forces else math.nan
    out["per_step_mm"] = per_step
    out["per_step_image"] = values
    return out


def measure(
    backend: str,
    obj: str | ObjectSpec,
    forces_n: Sequence[float],
    speed_mps: float,
    image_size_px: int = IMAGE_SIZE_PX,
    max_time_s: float = 30.0,
    tet_surface: bool = False,
    touch_tolerance_m: float | None = None,
    gel_model: str = "proximity",
    stiffness: ObjectStiffness = "reference",
) -> dict[str, Any]:
    """Squeeze ``obj`` on ``backend`` up to the largest force and read it off at each one
    (``tet_surface``: see :func:`tactile_observer`; widths within ``touch_tolerance_m``,
    default :func:`~.reference.default_touch_tolerance_m`; ``stiffness``: the
    ``SimulationSpec.stiffness`` setting)."""
    tol = default_touch_tolerance_m() if touch_tolerance_m is None else touch_tolerance_m
    observer = tactile_observer(obj, image_size_px, tol, tet_surface, gel_model)
    curve = squeeze_curve(
        backend,
        obj,
        speed_mps,
        max(forces_n),
        max_time_s=max_time_s,
        observer=observer,
        stiffness=stiffness,
    )
    return engine_at(curve, forces_n) | {
        "gaps": curve["gaps"],
        "forces": curve["forces"],
        "pad_forces": curve["pad_forces"],
        "step_ms": curve["step_ms"],
        "tactile_ms": curve["observe_ms"],
        "nodes": curve["nodes"],
        "rest_width_mm": 1e3 * curve["rest_width_m"],
        "modulus_factor": curve["modulus_factor"],
    }


def compare(ref: dict[str, Any], eng: dict[str, Any], forces_n: Sequence[float]) -> dict:
    """Ratios of an engine's squeeze from contact to the reference's at each force, the worst
    over 1 N .. the reference's 5 % strain force, and the width slopes over 1-8 N. Two
    squeezes: of the pad gap (``ratio``; it includes any change of the engine's contact
    standoff) and of the object itself, its thickness along the pads' centre line
    (``object_ratio``: what the reference's compression is, its pads stuck to the surface)."""

    def ratios(key: str) -> list[float]:
        pairs = zip(eng[key], ref["from_contact_mm"], strict=True)
        return [e / r if r > 0 else math.nan for e, r in pairs]

    strain_range = (1.0, ref["force_at_5pct_strain_n"])
    gap, body = ratios("from_contact_mm"), ratios("object_from_contact_mm")
    return {
        "ratio": gap,
        "worst_ratio": worst_ratio(forces_n, gap, strain_range),
        "object_ratio": body,
        "object_worst_ratio": worst_ratio(forces_n, body, strain_range),
        "worst_ratio_range_n": list(strain_range),
        "image_width_slope": loglog_slope(forces_n, eng["image_width_mm"]),
        "reached_all": bool(np.isfinite(eng["from_contact_mm"]).all()),
    }


def load_reference(path: Path, objects: Sequence[str], forces_n: Sequence[float]) -> dict:
    """The reference curves of ``objects`` from fidelity.json at ``path``, read at the forces;
    ValueError naming the command that makes what is missing."""
    make = f"python -m benchmarks.fidelity --objects {' '.join(objects)} --out {path.parent}"
    if not path.is_file():
        raise ValueError(f"no FEM reference at {path}; make it with `{make}`")
    results = json.loads(path.read_text())["results"]
    missing = [o for o in objects if o not in results]
    if missing:
        raise ValueError(
            f"--objects: no reference for {', '.join(missing)} in {path}; valid: "
            f"{', '.join(results)} (the FEM models catalogue boxes and round cylinders: "
            f"`{make}` adds them)"
        )
    out = {}
    for obj in objects:
        res = results[obj]
        try:
            ref = reference_at(res["curve"], forces_n)
        except ValueError as err:  # a force past the solved curve
            raise ValueError(f"--forces: the {obj} reference in {path}: {err}") from err
        ref["force_at_5pct_strain_n"] = res["force_at_5pct_strain_n"]
        ref["compression_mm"] = interpolate_curve(res["curve"], forces_n)["compression_mm"]
        for key in ("touch_width", "active_width"):
            ref[f"{key}_slope"] = loglog_slope(forces_n, ref[f"{key}_mm"])
        out[obj] = ref
    return out

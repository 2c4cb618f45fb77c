"""Fit the engines' modulus factors to the FEM: ``python -m benchmarks.fidelity.calibrate``.

For each backend and object with a reference (``fidelity.json`` of ``python -m
benchmarks.fidelity``), the engine squeezes the object (:func:`benchmarks.compliance.squeeze_curve`,
the floating 2F-85 closing at 2 mm/s per jaw) with its Young's modulus scaled by a trial factor
m, and the object's own compression from first contact (its thickness along the pads' centre
line, :func:`.engine_curves.object_width_m`; 0.2 N on each pad counts as contact) is read at
forces log-spaced over 1 N .. the reference's 5 % strain force, the range where the
small-strain reference holds. The next factor comes from the last run by the scaling law of
a linear body (E x r squeezes under F as E did under F / r), choosing r to minimise the worst
|log(engine / reference)|; the best measured factor wins. ``--write`` stores the factors in
each backend's table (:mod:`tactile_core.physics.calibration`), which the backend then applies to
every object meshed like the fitted one.

Usage (from the repository root)::

    python -m benchmarks.fidelity.calibrate --backends pybullet sapien mujoco --write
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from benchmarks.common import markdown_table, write_outputs
from benchmarks.compliance import available_backends, gap_at_force, squeeze_curve
from tactile_core import get_object, get_robot
from tactile_core.envs.observation import scene_geometry
from tactile_core.meshing import object_mesh
from tactile_core.physics.backend import BackendState, PhysicsBackend, backend_class
from tactile_core.physics.calibration import (
    MODULUS_FACTOR_RANGE,
    StiffnessEntry,
    entry_for,
    load_table,
    modulus_factor,
    write_table,
)
from tactile_core.scene.urdf import robot_visuals
from tactile_core.specs import ObjectSpec

from .engine_curves import CONTACT_FORCE_N, object_width_m
from .reference import ROBOT, interpolate_curve

REPO_ROOT = Path(__file__).resolve().parents[2]
REFERENCES = (
    REPO_ROOT / "benchmarks" / "results" / "fidelity" / "fidelity.json",
    REPO_ROOT / "benchmarks" / "results" / "fidelity" / "sizes" / "fidelity.json",
)
"""The base objects' reference, then the small and large ones' (``--level 1``)."""
SPEED_MPS = 0.002
FIT_POINTS = 8
"""Forces (log-spaced over the fit range) at which engine and reference are compared."""
WRITE_LIMIT = 1.25
"""``--write`` stores a factor only if its worst ratio is within this factor of 1: beyond, a
modulus cannot fix what is wrong (SAPIEN's pads sink between the large box's particles)."""
FIT_TOLERANCE = 1.05
"""Stop once every ratio over the fit range is within this factor of 1."""
_TRIAL_RATIOS = np.geomspace(0.4, 2.5, 801)
_LOG_LIMIT = math.log(WRITE_LIMIT)


def width_observer(obj: ObjectSpec) -> Callable[[PhysicsBackend], Callable[[BackendState], float]]:
    """An ``observer`` for :func:`squeeze_curve` reading the object's thickness (m) between
    the pads on its sensing surface."""
    robot = get_robot(ROBOT)

    def bind(backend: PhysicsBackend) -> Callable[[BackendState], float]:
        geometry = scene_geometry(
            robot_visuals(robot), object_mesh(obj), obj, backend.link_names(), robot
        )
        return lambda state: object_width_m(geometry, state)

    return bind


def scaled_modulus(spec: ObjectSpec, factor: float) -> ObjectSpec:
    """``spec`` with its Young's modulus times ``factor``."""
    e = spec.material.youngs_modulus_pa * factor
    return replace(spec, material=replace(spec.material, youngs_modulus_pa=e))


def squeeze_from_contact_m(
    run: dict[str, Any], forces_n: Sequence[float], force_scale: float = 1.0
) -> NDArray[np.float64]:
    """The object's compression from first contact (m) at ``forces_n`` in ``run`` (a
    :func:`squeeze_curve` with :func:`width_observer`), read at forces / ``force_scale``:
    with ``force_scale`` = r, what the run predicts for the modulus times r."""
    widths, forces = run["observations"], run["forces"]
    smaller = [min(p) for p in run["pad_forces"]]
    w_c = gap_at_force(widths, smaller, CONTACT_FORCE_N / force_scale)
    return np.array([w_c - gap_at_force(widths, forces, f / force_scale) for f in forces_n])


def worst_log_error(ratios: ArrayLike) -> float:
    """max |log ratio| (inf if any ratio is not finite and > 0)."""
    r = np.asarray(ratios, dtype=np.float64)
    if not (np.isfinite(r).all() and (r > 0).all()):
        return math.inf
    return float(np.abs(np.log(r)).max())


def best_scale(run: dict[str, Any], forces_n: ArrayLike, ref_m: ArrayLike) -> float:
    """The r (modulus x r) whose predicted squeeze from ``run`` best matches ``ref_m``."""
    errors = [
        worst_log_error(squeeze_from_contact_m(run, forces_n, r) / ref_m) for r in _TRIAL_RATIOS
    ]
    return float(_TRIAL_RATIOS[int(np.argmin(errors))])


def next_factor(
    trials: Sequence[dict[str, Any]], run: dict[str, Any], forces_n: ArrayLike, ref_m: ArrayLike
) -> float:
    """The factor to try next. After one run: the scaling law (:func:`best_scale`). After
    two: the engine's measured response, d log(ratio) / d log(factor) between the last two
    (SAPIEN's solver softens less than the springs do), shifting the last profile so that
    its worst ratios above and below 1 balance."""
    last = trials[-1]
    if len(trials) < 2:
        return float(last["modulus_factor"] * best_scale(run, forces_n, ref_m))
    prev = trials[-2]
    log_r = np.log(np.asarray(last["ratios"]))
    step = math.log(last["modulus_factor"] / prev["modulus_factor"])
    slope = float(np.mean(log_r - np.log(np.asarray(prev["ratios"])))) / step
    if not math.isfinite(slope) or slope > -0.05:  # no usable response: fall back
        return float(last["modulus_factor"] * best_scale(run, forces_n, ref_m))
    shift = -(log_r.max() + log_r.min()) / 2  # the log-ratio shift that balances the worst
    return float(last["modulus_factor"] * math.exp(shift / slope))


def fit_object(
    backend: str, spec: ObjectSpec, ref: dict[str, Any], iterations: int, start: float
) -> dict[str, Any]:
    """Fit one object's factor on one backend (see the module doc); the trials and the best."""
    f5 = ref["force_at_5pct_strain_n"]
    forces = np.geomspace(1.0, f5, FIT_POINTS)
    pts = interpolate_curve(ref["curve"], [CONTACT_FORCE_N, *forces])["compression_mm"]
    ref_m = 1e-3 * (np.asarray(pts[1:]) - pts[0])
    trials: list[dict[str, Any]] = []
    factor = start
    for _ in range(iterations):
        # The spec carries m; the run is stiffness="reference" (an engine may simulate that
        # setting with other physics than "engine": MuJoCo's Neo-Hookean material) with the
        # backend's table switched off, so that no factor applies on top of m.
        with _no_table(backend):
            run = squeeze_curve(
                backend,
                scaled_modulus(spec, factor),
                SPEED_MPS,
                max(2.5 * f5, 10.0),
                max_time_s=30.0,
                observer=width_observer(spec),
                stiffness="reference",
            )
        ratios = squeeze_from_contact_m(run, forces) / ref_m
        error = worst_log_error(ratios)
        trials.append({"modulus_factor": factor, "ratios": ratios.tolist(), "worst": error})
        print(
            f"[calibrate] {backend} {spec.name}: m = {factor:.3f}, ratios "
            + " ".join(f"{r:.2f}" for r in ratios),
            flush=True,
        )
        if error <= math.log(FIT_TOLERANCE) or not math.isfinite(error):
            break
        nxt = float(np.clip(next_factor(trials, run, forces, ref_m), *MODULUS_FACTOR_RANGE))
        if any(math.isclose(nxt, t["modulus_factor"], rel_tol=0.005) for t in trials):
            break
        factor = nxt
    best = min(trials, key=lambda t: t["worst"])
    return {
        "forces_n": forces.tolist(),
        "reference_mm": (1e3 * ref_m).tolist(),
        "force_at_5pct_strain_n": f5,
        "trials": trials,
        "modulus_factor": best["modulus_factor"],
        "worst_ratio": _worst(best["ratios"]),
    }


def _worst(ratios: Sequence[float]) -> float:
    r = np.asarray(ratios, dtype=np.float64)
    return float(r[np.argmax(np.abs(np.log(r)))]) if np.all(r > 0) else math.nan


@contextlib.contextmanager
def _no_table(backend: str) -> Iterator[None]:
    """The backend's stiffness table switched off (every object at its spec's modulus)."""
    cls = backend_class(backend)
    path = getattr(cls, "stiffness_calibration_path", None)
    cls.stiffness_calibration_path = None  # type: ignore[attr-defined]
    try:
        yield
    finally:
        cls.stiffness_calibration_path = path  # type: ignore[attr-defined]


def _table_path(backend: str) -> Path | None:
    path = getattr(backend_class(backend), "stiffness_calibration_path", None)
    return None if path is None else Path(path)


def report(data: dict[str, Any]) -> str:
    """The Markdown table: per backend and object the fitted factor and the ratios."""
    rows = []
    for backend, fits in data["fits"].items():
        for name, fit in fits.items():
            first = fit["trials"][0]
            rows.append(
                [
                    backend,
                    name,
                    f"{fit['force_at_5pct_strain_n']:.2f}",
                    f"{first['modulus_factor']:.3f}",
                    f"{_worst(first['ratios']):.2f}",
                    f"{fit['modulus_factor']:.3f}",
                    f"{fit['worst_ratio']:.2f}",
                    str(len(fit["trials"])),
                    "yes" if abs(math.log(fit["worst_ratio"])) <= _LOG_LIMIT else "no",
                ]
            )
    head = ["engine", "object", "5 % strain force (N)", "start factor", "worst ratio at start"]
    head += ["fitted factor", "worst ratio fitted", "runs", f"written (within {WRITE_LIMIT})"]
    return (
        "### Modulus factors fitted against the FEM reference\n\n"
        + markdown_table(head, rows)
        + "\n\nRatio: the object's own compression from first contact (its thickness along "
        "the pads' centre line, 0.2 N on each pad as contact) over the reference's, at "
        f"{FIT_POINTS} forces log-spaced over 1 N .. the 5 % strain force; worst: the one "
        f"furthest from 1. Run time {data['wall_s']:.0f} s wall."
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--backends", nargs="+", default=["pybullet", "sapien", "mujoco"])
    parser.add_argument("--objects", nargs="+", default=None, help="default: all referenced")
    parser.add_argument(
        "--reference",
        nargs="+",
        default=[str(p) for p in REFERENCES],
        help="fidelity.json files of `python -m benchmarks.fidelity` (later ones win)",
    )
    parser.add_argument("--iterations", type=int, default=4, help="squeezes per fit, >= 1")
    parser.add_argument(
        "--write", action="store_true", help="store the factors in the backends' tables"
    )
    parser.add_argument(
        "--contact-resolution",
        type=float,
        default=None,
        help="fit the objects meshed graded, ObjectSpec.contact_resolution_m (m) under the "
        "pads (the entries then apply to that mesh only); writes calibration_graded<mm>.*",
    )
    parser.add_argument("--out", default=str(REPO_ROOT / "benchmarks" / "results" / "fidelity"))
    args = parser.parse_args(argv)
    known = available_backends()
    bad = [b for b in args.backends if b not in known]
    if bad:
        parser.error(f"--backends: unknown {bad}; valid: {', '.join(known)}")
    if args.iterations < 1:
        parser.error(f"--iterations must be >= 1, got {args.iterations}")
    results: dict[str, Any] = {}
    for name in args.reference:
        path = Path(name)
        if not path.is_file():
            parser.error(f"--reference: no {path}; make it with `python -m benchmarks.fidelity`")
        results |= json.loads(path.read_text())["results"]
    objects = args.objects or list(results)
    missing = [o for o in objects if o not in results]
    if missing:
        parser.error(f"--objects: no reference for {missing}; valid: {list(results)}")
    try:
        specs = {name: _spec(name, args.contact_resolution) for name in objects}
    except ValueError as err:
        parser.error(f"--contact-resolution: {err}")
    command = "python -m benchmarks.fidelity.calibrate --write"
    if args.contact_resolution is not None:
        command += f" --contact-resolution {args.contact_resolution:g}"
    t0 = time.perf_counter()
    fits: dict[str, dict[str, Any]] = {}
    for backend in args.backends:
        fits[backend] = {}
        path = _table_path(backend)
        # A backend calibrated for the first time has no table yet.
        table = load_table(path) if path is not None and path.is_file() else ()
        for name, spec in specs.items():
            start = modulus_factor(spec, table)
            fits[backend][name] = fit_object(backend, spec, results[name], args.iterations, start)
        if args.write:
            _write(backend, table, specs, fits[backend], command)
    data = {"backends": args.backends, "objects": objects, "fits": fits}
    data["contact_resolution_m"] = args.contact_resolution
    data["wall_s"] = time.perf_counter() - t0
    out = Path(args.out)
    name = "calibration"
    if args.contact_resolution is not None:
        name += f"_graded{1e3 * args.contact_resolution:g}mm"
    write_outputs(out, name, data, report(data))
    print(report(data))
    return 0


def _spec(name: str, contact_resolution_m: float | None) -> ObjectSpec:
    spec = get_object(name)
    if contact_resolution_m is None:
        return spec
    return replace(spec, contact_resolution_m=contact_resolution_m)


def _write(
    backend: str,
    table: Sequence[StiffnessEntry],
    specs: dict[str, ObjectSpec],
    fits: dict,
    command: str,
) -> None:
    path = _table_path(backend)
    if path is None:
        raise ValueError(f"backend {backend!r} has no stiffness_calibration_path to write")
    kept = [e for e in table if not any(e.matches(s) for s in specs.values())]
    skipped = [n for n, f in fits.items() if not abs(math.log(f["worst_ratio"])) <= _LOG_LIMIT]
    for name in skipped:
        worst = fits[name]["worst_ratio"]
        print(f"[calibrate] {backend} {name}: not written (worst ratio {worst:.2f})")
    new = [
        entry_for(
            specs[name],
            fit["modulus_factor"],
            {
                "worst_ratio": fit["worst_ratio"],
                "force_range_n": [1.0, fit["force_at_5pct_strain_n"]],
                "command": command,
            },
        )
        for name, fit in fits.items()
        if name not in skipped
    ]
    write_table(path, backend, [*kept, *new])
    print(f"[calibrate] wrote {path}", flush=True)


if __name__ == "__main__":
    raise SystemExit(main())

"""The fTetWild pipeline: a closed surface filled with about ``node_budget`` nodes of
well-shaped tetrahedra, checked against :data:`~tactile_core.meshing.quality.QUALITY_LIMITS`."""

from __future__ import annotations

import functools
import importlib.util
import math
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import trimesh
from numpy.typing import NDArray

from .quality import QUALITY_LIMITS, QualityLimits, _problems, dihedral_angles_deg
from .tetmesh import TetMesh, _boundary_faces, _signed_volumes

DECIMATE_ABOVE_FACES = 2000
"""Denser input surfaces are first decimated to this many triangles (quadric error): the
envelope-bounded coarsening that follows costs time in proportion to the input size."""


ENVELOPE_PER_EDGE = 0.2
"""Largest fTetWild envelope (how far the boundary may stray from the input, m) as a fraction
of the target edge length: the chord error of an edge that follows a curved surface."""


ENVELOPE_MIN_PER_EDGE = 0.04
"""The envelope the search starts from (fraction of the edge length): enough for flat faces
and sharp edges, which then stay where they are."""


MAX_MESHER_RUNS = 12
"""fTetWild runs the node-count search may take; it stops at the first good mesh (usually the
first or second run). fTetWild is random: one CI run of the L-shaped test prism (budget 100)
found no mesh within 25% in 8 runs, against 0 failures in 50 repeats here, so the search keeps
going a little longer before it gives up."""


NODE_SEARCH_TOLERANCE = 0.12
"""The search stops at a node count this close to the budget (fraction): well inside
``QualityLimits.node_tolerance``, which fTetWild's run-to-run scatter could cross otherwise."""


OFFSET_ABOVE = 0.005
"""Boundary nodes are projected onto the input surface; the boundary is then offset along its
normals only if the volume or the area misses the input's by more than this fraction (curved
surfaces, whose chords cut inside), so flat faces and sharp edges stay exactly in place."""


def tetrahedralize_surface(
    surface: trimesh.Trimesh,
    node_budget: int,
    *,
    where: str = "surface",
    limits: QualityLimits = QUALITY_LIMITS,
) -> TetMesh:
    """Fill a closed surface (m, as :func:`object_surface` gives it) with about
    ``node_budget`` nodes of well-shaped tetrahedra, checked against ``limits``.


    Not cached and not reproducible (fTetWild is not): :func:`tetrahedralize` is both.
    ``ValueError`` naming ``where`` when the result fails a check.
    """
    work = surface
    if len(work.faces) > DECIMATE_ABOVE_FACES:
        work = _decimated(surface, DECIMATE_ABOVE_FACES)
    diag = float(np.linalg.norm(work.extents))

    def edge_driven_nodes(edge: float) -> float:
        # An equilateral surface triangulation of edge L has ~0.87 L^2 of area per vertex;
        # about a quarter more nodes lie inside at this scale.
        return 1.25 * surface.area / (0.866 * edge**2)

    # Start with a tight envelope (sharp edges and flat faces stay exact) and the edge length
    # that the budget asks for; widen the envelope only while the boundary stays denser than
    # that edge length needs (a curved surface held by the envelope), else change the edge.
    edge = math.sqrt(1.25 * surface.area / (0.866 * node_budget))
    envelope = ENVELOPE_MIN_PER_EDGE * edge
    best: tuple[tuple[bool, float], TetMesh, list[str]] | None = None
    for run in range(MAX_MESHER_RUNS):
        vertices, tets = _ftetwild(work, edge, envelope / diag)
        raw = _oriented(vertices, tets, where)
        if run == 0:  # the tightest envelope: the volume says whether the input is sound
            _check_raw_volume(raw, surface, node_budget, where, limits)
        mesh = _finished(raw, surface, node_budget, where, limits)
        problems = _problems(mesh, surface, node_budget, limits)
        nodes = len(mesh.vertices)
        rank = (bool(problems), abs(math.log(nodes / node_budget)))
        if best is None or rank < best[0]:
            best = (rank, mesh, problems)
        near = abs(nodes / node_budget - 1.0) <= NODE_SEARCH_TOLERANCE
        if near and not problems:
            break
        if near:
            continue  # the count is right but the mesh is not: fTetWild again, as it is random
        excess = nodes / edge_driven_nodes(edge)
        if nodes > node_budget and excess > 1.3 and envelope < ENVELOPE_PER_EDGE * edge:
            # On a curved surface the spacing the envelope allows grows as its square root,
            # so the node count falls about as 1 / envelope.
            envelope = min(envelope * min(excess, 4.0), ENVELOPE_PER_EDGE * edge)
        else:
            # Node count ~ L^-2 (surface-dominated); damped so the search does not oscillate.
            ratio = (nodes / node_budget) ** 0.4
            edge *= ratio
            envelope *= ratio
    assert best is not None
    _, mesh, problems = best
    if problems:
        raise ValueError(
            f"{where} gave an unusable tetrahedral mesh at node_budget={node_budget}: "
            + "; ".join(problems)
            + " (a surface that intersects itself, or parts too thin for the budget?)"
        )
    return mesh


def _finished(
    mesh: TetMesh, surface: trimesh.Trimesh, budget: int, where: str, limits: QualityLimits
) -> TetMesh:
    """fTetWild's mesh with its boundary on the input surface, offset where the input is
    curved (see :func:`_balanced_offset`), bottom-centred."""
    mesh = _on_surface(mesh, surface, limits)
    _check_raw_volume(mesh, surface, budget, where, limits)
    volume_error = mesh.volume() / surface.volume - 1.0
    area_error = mesh.surface_mesh().area / surface.area - 1.0
    if max(abs(volume_error), abs(area_error)) > OFFSET_ABOVE:
        mesh = _balanced_offset(mesh, surface)
    return _bottom_centred(mesh)


def _check_raw_volume(
    mesh: TetMesh, surface: trimesh.Trimesh, budget: int, where: str, limits: QualityLimits
) -> float:
    raw = mesh.volume() / surface.volume - 1.0
    if abs(raw) > limits.raw_volume_error:
        raise ValueError(
            f"{where} cannot be meshed at node_budget={budget}: the tetrahedra hold "
            f"{100 * raw:+.1f}% of its volume (limit +-{100 * limits.raw_volume_error:g}%): "
            "it intersects itself (overlapping parts count twice in its volume), or has parts "
            "thinner than the target edge length (raise node_budget)"
        )
    return raw


def _decimated(mesh: trimesh.Trimesh, faces: int) -> trimesh.Trimesh:
    import fast_simplification

    v, f = fast_simplification.simplify(
        np.asarray(mesh.vertices, dtype=np.float64),
        np.asarray(mesh.faces, dtype=np.int32),
        target_count=faces,
    )
    out = trimesh.Trimesh(v, f, process=True)
    # Decimation can, rarely, pinch the surface: keep the input then (slower, not wrong).
    return out if out.is_watertight and out.is_winding_consistent and out.volume > 0 else mesh


@functools.cache
def _ftetwild_module() -> ModuleType:
    """pytetwild's compiled fTetWild wrapper. Loaded on its own: ``import pytetwild`` also
    imports PyVista (for its accessor), which this library neither needs nor declares."""
    spec = importlib.util.find_spec("pytetwild")
    locations = None if spec is None else spec.submodule_search_locations
    folder = locations[0] if locations else None
    found = sorted(Path(folder).glob("PyfTetWildWrapper*")) if folder else []
    if not found:
        raise ImportError(
            "meshing a shape='mesh' object needs pytetwild (pip install 'pytetwild>=0.4.2')"
        )
    loader_spec = importlib.util.spec_from_file_location(
        "pytetwild.PyfTetWildWrapper", str(found[0])
    )
    assert loader_spec is not None and loader_spec.loader is not None
    module = importlib.util.module_from_spec(loader_spec)
    loader_spec.loader.exec_module(module)
    return module


def _ftetwild(
    surface: trimesh.Trimesh, edge_m: float, envelope_rel: float
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    empty = np.zeros((0, 3)), np.zeros((0, 4), dtype=np.int32), np.zeros(0)
    # fTetWild writes a debug surface into the working directory whatever its log level;
    # remove it afterwards unless a file of that name was there before.
    debug_file = Path(FTETWILD_DEBUG_FILE)
    existed = debug_file.exists()
    try:
        return _ftetwild_call(surface, edge_m, envelope_rel, empty)
    finally:
        if not existed:
            debug_file.unlink(missing_ok=True)


FTETWILD_DEBUG_FILE = "__tracked_surface.stl"


def _ftetwild_call(
    surface: trimesh.Trimesh, edge_m: float, envelope_rel: float, empty: tuple
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    vertices, tets = _ftetwild_module().tetrahedralize_mesh(
        np.ascontiguousarray(surface.vertices, dtype=np.float64),
        np.ascontiguousarray(surface.faces, dtype=np.uint32),
        True,  # optimize: without it the mesh is full of slivers
        False,  # skip_simplify
        -1.0,  # edge_length_r: unused when edge_length_abs is given
        float(edge_m),  # edge_length_abs (m)
        float(envelope_rel),  # epsilon: envelope relative to the bounding-box diagonal
        10.0,  # stop_energy (AMIPS), fTetWild's default
        True,  # coarsen: as few elements as the quality allows
        1,  # num_threads: one (the result is not reproducible either way)
        20,  # num_opt_iter
        6,  # loglevel (quietest)
        True,  # quiet
        False,  # vtk_ordering
        False,  # disable_filtering
        *empty,  # no background sizing field
    )
    return np.asarray(vertices, dtype=np.float64), np.asarray(tets, dtype=np.int64)


def _oriented(vertices: NDArray[np.float64], tets: NDArray[np.int64], where: str) -> TetMesh:
    if len(tets) == 0:
        raise ValueError(f"{where}: the mesher returned no tetrahedra")
    vol = _signed_volumes(vertices, tets)
    if (vol < 0).sum() > (vol > 0).sum():  # fTetWild's vertex order is the mirror of ours
        tets = tets[:, [0, 2, 1, 3]]
    used, inverse = np.unique(tets, return_inverse=True)
    vertices, tets = vertices[used], inverse.reshape(-1, 4)
    return TetMesh(vertices, tets, _boundary_faces(tets))


def _on_surface(mesh: TetMesh, surface: trimesh.Trimesh, limits: QualityLimits) -> TetMesh:
    """Project the boundary nodes onto the input surface (they lie within the envelope of it),
    unless that would make a tetrahedron inverted or a sliver."""
    boundary = mesh.surface_vertex_indices
    closest = trimesh.proximity.closest_point(surface, mesh.vertices[boundary])[0]
    v = mesh.vertices.copy()
    v[boundary] = closest
    moved = TetMesh(v, mesh.tets, mesh.surface_faces)
    if (moved.tet_volumes() <= 0).any():
        return mesh
    if dihedral_angles_deg(v, mesh.tets).min() < limits.min_dihedral_deg:
        return mesh
    return moved


def _vertex_normals(mesh: TetMesh, vertices: NDArray[np.float64]) -> NDArray[np.float64]:
    f = mesh.surface_faces
    a, b, c = (vertices[f[:, i]] for i in range(3))
    face_n = np.cross(b - a, c - a)  # area-weighted, outward
    normals = np.zeros_like(vertices)
    for i in range(3):
        np.add.at(normals, f[:, i], face_n)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)


def _balanced_offset(mesh: TetMesh, surface: trimesh.Trimesh) -> TetMesh:
    """Move the boundary nodes along their normals by one common distance d, chosen so that
    the volume and area errors come out equal and opposite. A coarse boundary on a curved
    surface (its chords cut inside) lacks volume and area; matching the volume alone would
    leave the area several percent too large (a polyhedron of the sphere's volume has more
    area than the sphere), matching both halves the worse of the two errors."""
    normals = _vertex_normals(mesh, mesh.vertices)

    def errors(d: float) -> tuple[float, float]:
        v = mesh.vertices + d * normals
        return mesh.volume(v) / surface.volume - 1.0, mesh.surface_mesh(v).area / surface.area - 1.0

    d = 0.0
    for _ in range(3):  # secant steps on the two (nearly linear) errors
        ev, ea = errors(d)
        step = 1e-3 * float(np.sqrt(surface.area))
        dv, da = ((e1 - e0) / step for e1, e0 in zip(errors(d + step), (ev, ea), strict=True))
        if dv <= 0:
            break
        # max(|ev + dv x|, |ea + da x|) is least where ev + dv x = -(ea + da x)
        x = -(ev + ea) / (dv + da) if dv + da > 0 else -ev / dv
        d += x
        if abs(x) < 1e-9:
            break
    v = mesh.vertices + d * normals
    return TetMesh(v, mesh.tets, mesh.surface_faces)


def _bottom_centred(mesh: TetMesh) -> TetMesh:
    v = mesh.vertices
    lo, hi = v.min(axis=0), v.max(axis=0)
    v = v - [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]]
    return TetMesh(v, mesh.tets, mesh.surface_faces)


def timed_tetrahedralize_surface(
    surface: trimesh.Trimesh, node_budget: int, **kwargs: Any
) -> tuple[TetMesh, float]:
    """:func:`tetrahedralize_surface` and its wall time (s), for benchmarks."""
    start = time.perf_counter()
    mesh = tetrahedralize_surface(surface, node_budget, **kwargs)
    return mesh, time.perf_counter() - start

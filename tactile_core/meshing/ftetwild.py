"""The fTetWild pipeline: a closed surface filled with about ``node_budget`` nodes of
well-shaped tetrahedra, checked against :data:`~tactile_core.meshing.quality.QUALITY_LIMITS`."""

from __future__ import annotations

import functools
import importlib.util
import math
import os
import pickle
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from numpy.typing import NDArray

from tactile_core.meshing._ftetwild_worker import GETVAL_SYMBOL, jump_slot_offset
from tactile_core.meshing.quality import (
    QUALITY_LIMITS,
    QualityLimits,
    _problems,
    dihedral_angles_deg,
)
from tactile_core.meshing.tetmesh import TetMesh, _boundary_faces, _signed_volumes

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
"""fTetWild runs the node-count search may take at one budget; it stops at the first good mesh
(usually the first or second run). A run whose node count is right but whose mesh fails a
check is repeated with the next seed (each run's seed is its index, so the search is the same
in every process). Before seeding, one CI run of the L-shaped test prism (budget 100) found no
mesh within 25% in 8 runs, against 0 failures in 50 repeats here, hence the margin."""


NODE_SEARCH_TOLERANCE = 0.12
"""The search stops at a node count this close to the budget (fraction): well inside
``QualityLimits.node_tolerance``, which fTetWild's seed-to-seed scatter could cross otherwise."""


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

    fTetWild runs in a fresh worker process with its random source seeded
    (:class:`FTetWildProcess`), so the same surface and budget give the same mesh in every
    process (where :func:`mesher_is_seeded`). Not cached: :func:`tetrahedralize` is.
    ``ValueError`` naming ``where`` when the result fails a check.
    """
    work = surface
    if len(work.faces) > DECIMATE_ABOVE_FACES:
        work = _decimated(surface, DECIMATE_ABOVE_FACES)

    # Start with a tight envelope (sharp edges and flat faces stay exact) and the edge length
    # that the budget asks for; widen the envelope only while the boundary stays denser than
    # that edge length needs (a curved surface held by the envelope), else change the edge.
    edge = math.sqrt(1.25 * surface.area / (0.866 * node_budget))
    envelope = ENVELOPE_MIN_PER_EDGE * edge
    with FTetWildProcess() as mesher:
        best = _search(mesher, work, surface, node_budget, edge, envelope, where, limits)
    _, mesh, problems = best
    if problems:
        raise ValueError(
            f"{where} gave an unusable tetrahedral mesh at node_budget={node_budget}: "
            + "; ".join(problems)
            + " (a surface that intersects itself, or parts too thin for the budget?)"
        )
    return mesh


def _search(
    mesher: FTetWildProcess,
    work: trimesh.Trimesh,
    surface: trimesh.Trimesh,
    node_budget: int,
    edge: float,
    envelope: float,
    where: str,
    limits: QualityLimits,
) -> tuple[tuple[bool, float], TetMesh, list[str]]:
    """The node-count search of :func:`tetrahedralize_surface`: the best mesh it found, with
    its rank and what keeps it from ``limits`` (empty: nothing)."""
    diag = float(np.linalg.norm(work.extents))

    def edge_driven_nodes(edge: float) -> float:
        # An equilateral surface triangulation of edge L has ~0.87 L^2 of area per vertex;
        # about a quarter more nodes lie inside at this scale.
        return 1.25 * surface.area / (0.866 * edge**2)

    best: tuple[tuple[bool, float], TetMesh, list[str]] | None = None
    for run in range(MAX_MESHER_RUNS):
        try:
            vertices, tets = mesher(work, edge, envelope / diag, seed=run)
        except MesherError as err:
            raise ValueError(
                f"{where} cannot be meshed at node_budget={node_budget}: {err}"
            ) from None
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
            continue  # the count is right but the mesh is not: fTetWild again, another seed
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
    return best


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
        raise RawVolumeError(
            f"{where} cannot be meshed at node_budget={budget}: the tetrahedra hold "
            f"{100 * raw:+.1f}% of its volume (limit +-{100 * limits.raw_volume_error:g}%): "
            "it intersects itself (overlapping parts count twice in its volume), or has parts "
            "thinner than the target edge length (raise node_budget)",
            raw,
        )
    return raw


class RawVolumeError(ValueError):
    """fTetWild's tetrahedra miss the surface's volume by more than the limit; ``raw`` is the
    signed relative error."""

    def __init__(self, message: str, raw: float) -> None:
        super().__init__(message)
        self.raw = raw


STALLED_VOLUME_GAIN = 0.25
"""The budget search stops early when a larger budget recovers less than this fraction of the
volume the last one missed: parts too thin for a coarse mesh come back at a finer one, the
doubly counted volume of a surface that intersects itself never does."""


NODE_BUDGET_GROWTH = 1.5
"""Factor between the budgets :func:`tetrahedralize_within_budgets` tries."""


def node_budget_steps(node_budget: int, largest: int) -> tuple[int, ...]:
    """The budgets tried from ``node_budget`` up to ``largest``: each
    :data:`NODE_BUDGET_GROWTH` times the last, ``largest`` the last one."""
    steps = [int(node_budget)]
    while steps[-1] < largest:
        steps.append(min(largest, round(steps[-1] * NODE_BUDGET_GROWTH)))
    return tuple(steps)


def tetrahedralize_within_budgets(
    surface: trimesh.Trimesh,
    node_budget: int,
    largest_budget: int,
    *,
    where: str = "surface",
    limits: QualityLimits = QUALITY_LIMITS,
) -> tuple[TetMesh, int]:
    """:func:`tetrahedralize_surface` at ``node_budget``, then at larger budgets step by step
    (:func:`node_budget_steps`) up to ``largest_budget`` while the mesh fails its checks
    (parts too thin for a coarse mesh pass at a finer one). Returns the mesh and the budget
    that gave it. ``ValueError`` naming ``where``, the budgets tried and the last reason when
    none passes, or as soon as a larger budget recovers too little of the missing volume
    (:data:`STALLED_VOLUME_GAIN`: a surface that intersects itself)."""
    tried: list[int] = []
    last: ValueError | None = None
    for budget in node_budget_steps(node_budget, largest_budget):
        try:
            return tetrahedralize_surface(surface, budget, where=where, limits=limits), budget
        except ValueError as err:
            stalled = (
                isinstance(err, RawVolumeError)
                and isinstance(last, RawVolumeError)
                and abs(err.raw) > (1.0 - STALLED_VOLUME_GAIN) * abs(last.raw)
            )
            tried.append(budget)
            if stalled:
                assert isinstance(err, RawVolumeError) and isinstance(last, RawVolumeError)
                raise ValueError(
                    f"{where} cannot be meshed: its tetrahedra miss {100 * last.raw:+.1f}% of "
                    f"its volume at node_budget={tried[-2]} and still {100 * err.raw:+.1f}% at "
                    f"{budget}, so no budget mends it: the surface intersects itself "
                    "(overlapping parts count twice in its volume). Repair the file: a union "
                    "of its overlapping parts"
                ) from None
            last = err
    assert last is not None
    raise ValueError(
        f"{where} cannot be meshed at any node_budget from {tried[0]} to {tried[-1]} (tried "
        f"{', '.join(map(str, tried))}); at node_budget={tried[-1]}: {last}. No budget in "
        f"range works: repair the surface (close self-intersections, thicken parts thinner "
        f"than {_edge_m(surface, tried[-1]) * 1e3:.1f} mm) or give a larger size_m"
    ) from None


def _edge_m(surface: trimesh.Trimesh, node_budget: int) -> float:
    # The target edge length a budget asks for (see tetrahedralize_surface).
    return math.sqrt(1.25 * surface.area / (0.866 * node_budget))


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
def ftetwild_library() -> Path:
    """The file of pytetwild's compiled fTetWild wrapper. Found, not imported: ``import
    pytetwild`` also imports PyVista (for its accessor), which this library neither needs nor
    declares, and the wrapper runs in a worker process of its own (:class:`FTetWildProcess`)."""
    spec = importlib.util.find_spec("pytetwild")
    locations = None if spec is None else spec.submodule_search_locations
    folder = locations[0] if locations else None
    found = sorted(Path(folder).glob("PyfTetWildWrapper*")) if folder else []
    if not found:
        raise ImportError(
            "meshing a shape='mesh' object needs pytetwild (pip install 'pytetwild>=0.4.2')"
        )
    return found[0]


@functools.cache
def mesher_is_seeded() -> bool:
    """Whether :class:`FTetWildProcess` can seed fTetWild's random source on this platform
    (Linux, an ELF wrapper that imports ``std::random_device``): then the same surface and
    settings give the same mesh in every process. Part of the cache key."""
    if not sys.platform.startswith("linux"):
        return False
    return jump_slot_offset(str(ftetwild_library()), GETVAL_SYMBOL) is not None


class MesherError(RuntimeError):
    """fTetWild failed or its worker process stopped (the message says how)."""


WORKER_SCRIPT = Path(__file__).resolve().parent / "_ftetwild_worker.py"


class FTetWildProcess:
    """A fresh worker process running fTetWild with its random source seeded
    (:mod:`tactile_core.meshing._ftetwild_worker`), for one mesh search: each call
    ``(surface, edge_m, envelope_rel, seed=...) -> (vertices, tets)``. Fresh for every
    search, so its answers depend on the requests alone. fTetWild's debug surface is written into a
    temporary folder, never the user's working directory. Use as a context manager."""

    def __init__(self) -> None:
        self._folder = tempfile.TemporaryDirectory(prefix="tactile-ftetwild-")
        self._log = open(Path(self._folder.name) / "stderr.txt", "w+b")
        env = {**os.environ, "PYTHONHASHSEED": "0", "OMP_NUM_THREADS": "1"}
        self._process = subprocess.Popen(
            [sys.executable, str(WORKER_SCRIPT), str(ftetwild_library())],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._log,
            cwd=self._folder.name,
            env=env,
        )
        _, self.seeded = self._answer()
        if not self.seeded:
            _warn_unseeded()

    def _answer(self) -> tuple[Any, ...]:
        assert self._process.stdout is not None
        try:
            answer = pickle.load(self._process.stdout)
        except (EOFError, pickle.UnpicklingError):
            code = self._process.wait()
            self._log.seek(0)
            tail = self._log.read().decode(errors="replace").strip().splitlines()[-3:]
            raise MesherError(
                f"the fTetWild worker stopped (exit code {code})"
                + (f": {' / '.join(tail)}" if tail else "")
            ) from None
        if answer[0] == "error":
            raise MesherError(f"fTetWild failed: {answer[1]}")
        return tuple(answer)

    def __call__(
        self, surface: trimesh.Trimesh, edge_m: float, envelope_rel: float, *, seed: int = 0
    ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """fTetWild's (vertices, tets) for ``surface`` at target edge length ``edge_m`` and
        envelope ``envelope_rel`` (of the bounding-box diagonal), its random source seeded
        with ``seed``; :class:`MesherError` when it fails."""
        assert self._process.stdin is not None
        request = (
            np.asarray(surface.vertices, dtype=np.float64),
            np.asarray(surface.faces, dtype=np.int64),
            float(edge_m),
            float(envelope_rel),
            int(seed),
        )
        try:
            pickle.dump(request, self._process.stdin, protocol=pickle.HIGHEST_PROTOCOL)
            self._process.stdin.flush()
        except (BrokenPipeError, OSError):
            pass  # the worker is gone: _answer reports how it ended
        _, vertices, tets = self._answer()
        return vertices, tets

    def close(self) -> None:
        if self._process.stdin is not None:
            self._process.stdin.close()
        try:
            self._process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait()
        if self._process.stdout is not None:
            self._process.stdout.close()
        self._log.close()
        self._folder.cleanup()

    def __enter__(self) -> FTetWildProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_WARNED_UNSEEDED = False


def _warn_unseeded() -> None:
    global _WARNED_UNSEEDED
    if not _WARNED_UNSEEDED:
        warnings.warn(
            "fTetWild's random source cannot be seeded on this platform: a user surface may "
            "be meshed differently in another process (the mesh cache keeps one mesh per "
            "machine)",
            RuntimeWarning,
            stacklevel=3,
        )
        _WARNED_UNSEEDED = True


FTETWILD_DEBUG_FILE = "__tracked_surface.stl"
"""The debug surface fTetWild writes into its working directory (a temporary folder here)."""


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
